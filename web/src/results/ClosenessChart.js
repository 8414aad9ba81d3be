import { SvgChart } from './SvgChart.js';

const METHODS = [
  { key: 'exprgen', label: 'ExprGen', color: '#2f6fde' },
  { key: 'geometric', label: 'Geometric', color: '#e0803a' },
];

/** Mean closeness (1-5) per class and method, with 95% confidence intervals (Fig. 8). */
export class ClosenessChart {
  /**
   * @param {{classes: string[], closeness: Object}} results - From the API.
   * @returns {SVGSVGElement}
   */
  static draw({ classes, closeness }) {
    const width = 720;
    const left = 40;
    const bottom = 250;
    const scale = (score) => bottom - ((score - 1) / 4) * 220;
    const chart = new SvgChart(width, 300, 'Mean closeness per expression and method');
    for (let score = 1; score <= 5; score += 1) {
      chart.add('line', { x1: left, x2: width, y1: scale(score), y2: scale(score), class: 'grid' });
      chart.add('text', { x: left - 6, y: scale(score) + 4, 'text-anchor': 'end' }, String(score));
    }
    const groupWidth = (width - left) / classes.length;
    classes.forEach((name, index) => {
      METHODS.forEach((method, m) => {
        const stats = closeness[method.key]?.[name];
        if (!stats) return;
        const x = left + index * groupWidth + groupWidth * (m + 1) / (METHODS.length + 1);
        if (stats.ci_low !== null) {
          const clamp = (value) => Math.min(5, Math.max(1, value));
          chart.add('line', { x1: x, x2: x, y1: scale(clamp(stats.ci_low)), y2: scale(clamp(stats.ci_high)),
            stroke: method.color, 'stroke-width': 2 });
        }
        const dot = chart.add('circle', { cx: x, cy: scale(stats.mean), r: 5, fill: method.color,
          'data-method': method.key, 'data-class': name });
        chart.add('title', {}, `${method.label}, ${name}: ${stats.mean.toFixed(2)} (n = ${stats.n})`, dot);
      });
      chart.add('text', { x: left + index * groupWidth + groupWidth / 2, y: bottom + 18, 'text-anchor': 'middle' },
        name);
    });
    METHODS.forEach((method, m) => {
      chart.add('circle', { cx: left + m * 110 + 6, cy: 286, r: 6, fill: method.color });
      chart.add('text', { x: left + m * 110 + 18, y: 291 }, method.label);
    });
    return chart.element;
  }
}
