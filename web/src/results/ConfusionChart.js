import { SvgChart } from './SvgChart.js';

/** The confusion between the expression seen on the person and on the character, per method (Fig. 6). */
export class ConfusionChart {
  /**
   * @param {string[]} classes - Row and column labels.
   * @param {number[][]} counts - counts[human][character].
   * @param {string} method - For the title.
   * @returns {SVGSVGElement}
   */
  static draw(classes, counts, method) {
    const cell = 40;
    const left = 80;
    const top = 30;
    const size = classes.length * cell;
    const chart = new SvgChart(left + size + 10, top + size + 60, `Confusion matrix, ${method}`);
    chart.add('text', { x: left + size / 2, y: 16, 'text-anchor': 'middle' }, `${method}: person (rows) by character`);
    counts.forEach((row, r) => {
      const total = row.reduce((sum, n) => sum + n, 0);
      row.forEach((n, c) => {
        const share = total ? n / total : 0;
        const rect = chart.add('rect', { x: left + c * cell, y: top + r * cell, width: cell - 1, height: cell - 1,
          fill: `rgba(47, 111, 222, ${share.toFixed(3)})`, class: 'cell', 'data-count': n });
        chart.add('title', {}, `person ${classes[r]}, character ${classes[c]}: ${n}`, rect);
        if (n) chart.add('text', { x: left + c * cell + cell / 2, y: top + r * cell + cell / 2 + 4,
          'text-anchor': 'middle' }, String(n));
      });
      chart.add('text', { x: left - 6, y: top + r * cell + cell / 2 + 4, 'text-anchor': 'end' }, classes[r]);
    });
    classes.forEach((name, c) => {
      chart.add('text', { x: left + c * cell + cell / 2, y: top + size + 16, 'text-anchor': 'middle',
        class: 'small' }, name.slice(0, 4));
    });
    return chart.element;
  }
}
