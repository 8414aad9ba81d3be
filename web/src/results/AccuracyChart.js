import * as Plot from '@observablehq/plot';

/** Recognition accuracy per class, humans and each method's characters side by side (the paper's Table 2). */
export class AccuracyChart {
  /**
   * The series the results charts show, in drawing order: the person's photo (`human`), then each method's
   * character. The method keys are those of the API's results.
   *
   * @type {ReadonlyArray<{key: string, label: string, color: string}>}
   */
  static SERIES = Object.freeze([
    { key: 'human', label: 'Human', color: '#7a869a' },
    { key: 'exprgen', label: 'ExprGen', color: '#2f6fde' },
    { key: 'geometric', label: 'Geometric', color: '#e0803a' },
  ]);

  /**
   * @param {{classes: string[], accuracy: {human: Object, character: Object}}} results - From the API.
   * @returns {HTMLElement} A `<figure>` with the legend, the chart and its caption.
   */
  static draw({ classes, accuracy }) {
    const bars = classes.flatMap((name) => AccuracyChart.SERIES.map((series) => {
      const cell = series.key === 'human' ? accuracy.human[name] : accuracy.character[series.key]?.[name];
      if (!cell) throw new Error(`AccuracyChart: no accuracy for ${series.key}, ${name}`);
      return { name, series: series.label, percent: cell.accuracy === null ? null : cell.accuracy * 100, ...cell };
    })).filter((bar) => bar.percent !== null); // a class nobody answered has no bar, rather than a zero one
    const describe = (bar) => `${bar.series}, ${bar.name}: ${bar.correct}/${bar.total}`;
    const labels = AccuracyChart.SERIES.map((series) => series.label);
    return Plot.plot({
      className: 'results-chart',
      figure: true,
      ariaLabel: 'Recognition accuracy per expression',
      caption: 'Share of answers naming the intended expression: of the person (Human), and of each method\'s '
        + 'character.',
      width: 720,
      height: 300,
      marginLeft: 48,
      fx: { domain: classes, label: null },
      x: { domain: labels, axis: null },
      y: { domain: [0, 100], ticks: [0, 50, 100], grid: true, label: 'Recognized (%)' },
      color: { domain: labels, range: AccuracyChart.SERIES.map((series) => series.color), legend: true },
      marks: [
        Plot.barY(bars, { fx: 'name', x: 'series', y: 'percent', fill: 'series', title: describe,
          ariaLabel: describe, ariaDescription: 'recognition accuracy bars' }),
      ],
    });
  }
}
