import { SvgChart } from './SvgChart.js';

const SERIES = [
  { key: 'human', label: 'Human', color: '#7a869a' },
  { key: 'exprgen', label: 'ExprGen', color: '#2f6fde' },
  { key: 'geometric', label: 'Geometric', color: '#e0803a' },
];

/** Recognition accuracy per class, humans and each method's characters side by side (the paper's Table 2). */
export class AccuracyChart {
  /**
   * @param {{classes: string[], accuracy: {human: Object, character: Object}}} results - From the API.
   * @returns {SVGSVGElement}
   */
  static draw({ classes, accuracy }) {
    const width = 720;
    const height = 300;
    const left = 40;
    const bottom = 250;
    const chart = new SvgChart(width, height, 'Recognition accuracy per expression');
    const groupWidth = (width - left) / classes.length;
    const barWidth = (groupWidth - 12) / SERIES.length;
    for (const tick of [0, 0.5, 1]) {
      const y = bottom - tick * 220;
      chart.add('line', { x1: left, x2: width, y1: y, y2: y, class: 'grid' });
      chart.add('text', { x: left - 6, y: y + 4, 'text-anchor': 'end' }, `${tick * 100}%`);
    }
    classes.forEach((name, index) => {
      const x0 = left + index * groupWidth + 6;
      SERIES.forEach((series, s) => {
        const cell = series.key === 'human' ? accuracy.human[name] : accuracy.character[series.key][name];
        if (cell.accuracy === null) return;
        const barHeight = cell.accuracy * 220;
        const bar = chart.add('rect', { x: x0 + s * barWidth, y: bottom - barHeight, width: barWidth - 2,
          height: barHeight, fill: series.color, 'data-series': series.key, 'data-class': name });
        chart.add('title', {}, `${series.label}, ${name}: ${cell.correct}/${cell.total}`, bar);
      });
      chart.add('text', { x: x0 + (groupWidth - 12) / 2, y: bottom + 18, 'text-anchor': 'middle' }, name);
    });
    SERIES.forEach((series, s) => {
      chart.add('rect', { x: left + s * 110, y: 280, width: 12, height: 12, fill: series.color });
      chart.add('text', { x: left + s * 110 + 18, y: 291 }, series.label);
    });
    return chart.element;
  }
}
