import * as Plot from '@observablehq/plot';
import { AccuracyChart } from './AccuracyChart.js';

const METHODS = AccuracyChart.SERIES.filter((series) => series.key !== 'human');
const SCORES = [1, 2, 3, 4, 5];

/** Mean closeness (1-5) per class and method, with 95% confidence intervals (Fig. 8). */
export class ClosenessChart {
  /**
   * @param {{classes: string[], closeness: Object}} results - From the API; a class a method has no
   *   closeness answers for is missing from `closeness[method]`.
   * @returns {HTMLElement} A `<figure>` with the legend, the chart and its caption.
   */
  static draw({ classes, closeness }) {
    // The interval of a small sample can reach past the scale; the scores cannot.
    const clamp = (value) => Math.min(SCORES.at(-1), Math.max(SCORES[0], value));
    const points = classes.flatMap((name) => METHODS.filter((method) => closeness[method.key]?.[name])
      .map((method) => ({ name, method: method.label, ...closeness[method.key][name] })));
    const intervals = points.filter((point) => point.ci_low !== null)
      .map((point) => ({ ...point, low: clamp(point.ci_low), high: clamp(point.ci_high) }));
    const describeMean = (point) => `${point.method}, ${point.name}: ${point.mean.toFixed(2)} (n = ${point.n})`;
    const describeInterval = (point) => `${point.method}, ${point.name}: 95% CI `
      + `${point.ci_low.toFixed(2)} to ${point.ci_high.toFixed(2)}`;
    const labels = METHODS.map((method) => method.label);
    return Plot.plot({
      className: 'results-chart',
      figure: true,
      ariaLabel: 'Mean closeness per expression and method',
      caption: 'Mean closeness of the character\'s expression to the person\'s (1 to 5), with 95% confidence '
        + 'intervals.',
      width: 720,
      height: 300,
      fx: { domain: classes, label: null },
      x: { domain: labels, axis: null, inset: 20 },
      y: { domain: [SCORES[0], SCORES.at(-1)], ticks: SCORES, tickFormat: 'd', grid: true, label: 'Closeness' },
      color: { domain: labels, range: METHODS.map((method) => method.color), legend: true },
      marks: [
        Plot.ruleX(intervals, { fx: 'name', x: 'method', y1: 'low', y2: 'high', stroke: 'method', strokeWidth: 2,
          title: describeInterval, ariaLabel: describeInterval, ariaDescription: '95% confidence intervals' }),
        Plot.dot(points, { fx: 'name', x: 'method', y: 'mean', fill: 'method', r: 5, title: describeMean,
          ariaLabel: describeMean, ariaDescription: 'mean closeness' }),
      ],
    });
  }
}
