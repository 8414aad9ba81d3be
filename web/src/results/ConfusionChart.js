import * as Plot from '@observablehq/plot';
import { AccuracyChart } from './AccuracyChart.js';

// One colour for both methods, so that their matrices compare at a glance.
const CELL_COLOR = '#2f6fde';

/** The confusion between the expression seen on the person and on the character, per method (Fig. 6). */
export class ConfusionChart {
  /**
   * @param {string[]} classes - Row and column labels.
   * @param {number[][]} counts - counts[human][character].
   * @param {string} method - The method's key, e.g. `exprgen`.
   * @returns {HTMLElement} A `<figure>` with the chart and its caption.
   */
  static draw(classes, counts, method) {
    const series = AccuracyChart.SERIES.find((candidate) => candidate.key === method && candidate.key !== 'human');
    if (!series) throw new Error(`ConfusionChart: unknown method ${method}`);
    if (counts.length !== classes.length || counts.some((row) => row.length !== classes.length)) {
      throw new Error(`ConfusionChart: the ${method} counts are not ${classes.length} by ${classes.length}`);
    }
    const cells = counts.flatMap((row, r) => {
      const total = row.reduce((sum, n) => sum + n, 0);
      return row.map((n, c) => ({ person: classes[r], character: classes[c], n, share: total ? n / total : 0 }));
    });
    const describe = (cell) => `person ${cell.person}, character ${cell.character}: ${cell.n}`;
    return Plot.plot({
      className: 'results-chart',
      figure: true,
      ariaLabel: `Confusion matrix, ${series.label}`,
      caption: `${series.label}: the person's expression (rows) by the character's (columns).`,
      width: 360,
      height: 360,
      marginLeft: 64,
      marginBottom: 56,
      x: { domain: classes, label: 'character', tickRotate: -40 },
      y: { domain: classes, label: 'person' },
      // The share of its row, as the opacity of the cells' colour: rows with few answers weigh the same.
      opacity: { domain: [0, 1], range: [0, 1] },
      marks: [
        Plot.cell(cells, { x: 'character', y: 'person', fill: CELL_COLOR, fillOpacity: 'share', title: describe,
          ariaLabel: describe, ariaDescription: 'answer counts' }),
        Plot.text(cells.filter((cell) => cell.n > 0), { x: 'character', y: 'person', text: 'n', title: describe,
          ariaLabel: describe, ariaDescription: 'non-zero answer counts' }),
      ],
    });
  }
}
