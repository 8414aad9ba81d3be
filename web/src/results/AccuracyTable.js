import { AccuracyChart } from './AccuracyChart.js';

/** Recognition accuracy per class as the paper's Table 2: a row per class, a column per series. */
export class AccuracyTable {
  /**
   * @param {{classes: string[], accuracy: {human: Object, character: Object}}} results - From the API.
   * @returns {HTMLTableElement} Each cell "share (correct/total)", or "–" where nobody answered.
   */
  static draw({ classes, accuracy }) {
    const table = document.createElement('table');
    table.className = 'results-table';
    const row = (cells, tag) => {
      const tr = document.createElement('tr');
      tr.append(...cells.map((text) => Object.assign(document.createElement(tag), { textContent: text })));
      return tr;
    };
    table.createTHead().append(row(['', ...AccuracyChart.SERIES.map((series) => series.label)], 'th'));
    const body = table.createTBody();
    for (const name of classes) {
      const cells = AccuracyChart.SERIES.map((series) => {
        const cell = series.key === 'human' ? accuracy.human[name] : accuracy.character[series.key][name];
        return cell.accuracy === null ? '–'
          : `${Math.round(cell.accuracy * 100)}% (${cell.correct}/${cell.total})`;
      });
      const tr = row([name, ...cells], 'td');
      tr.firstChild.replaceWith(Object.assign(document.createElement('th'), { scope: 'row', textContent: name }));
      body.append(tr);
    }
    return table;
  }
}
