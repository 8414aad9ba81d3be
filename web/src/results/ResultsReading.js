/**
 * One or two sentences under each figure of the results page saying what it shows, from the API's results
 * (`GET /api/studies/{id}/results`). Pure functions of the results, so the page and the tests read the same.
 */
export class ResultsReading {
  /** The methods' keys and names, in the API's order. */
  static METHODS = Object.freeze([['exprgen', 'ExprGen'], ['geometric', 'the geometric baseline']]);

  /**
   * @param {{accuracy: {human: Object, character: Object}, grouping: {by: string}}} results
   * @returns {string}
   */
  static accuracy({ accuracy, grouping }) {
    const overall = (cells) => {
      const [correct, total] = Object.values(cells).reduce(([c, t], cell) => [c + cell.correct, t + cell.total],
        [0, 0]);
      return total ? `${percent(correct / total)} of ${total} answers` : 'no answers';
    };
    const methods = ResultsReading.METHODS.map(([key, name]) => `${name}'s characters in ${overall(accuracy.character[key])}`);
    const reading = `Raters named the stimulus's class for the person in ${overall(accuracy.human)}; for `
      + `${methods.join(', for ')}.`;
    return grouping.by === 'majority'
      ? `${reading} Classed by the raters' majority, the person's figure measures how far raters agree with one `
        + 'another, not how well they recognize a known expression.'
      : reading;
  }

  /**
   * @param {{confusion: {counts: Object<string, number[][]>}}} results
   * @returns {string}
   */
  static confusion({ confusion }) {
    const parts = ResultsReading.METHODS.map(([key, name]) => {
      const counts = confusion.counts[key];
      const total = counts.flat().reduce((sum, n) => sum + n, 0);
      const same = counts.reduce((sum, row, i) => sum + row[i], 0);
      return total ? `${name}'s in ${percent(same / total)} of ${total} assignments` : `${name}'s in none yet`;
    });
    return `The diagonal: the person and the character seen as the same expression, ${parts.join('; ')}.`;
  }

  /**
   * @param {{classes: string[], closeness: Object}} results
   * @returns {string}
   */
  static closeness({ classes, closeness }) {
    const means = ResultsReading.METHODS.map(([key, name]) => {
      const cells = Object.values(closeness[key]);
      const n = cells.reduce((sum, cell) => sum + cell.n, 0);
      return n ? `${name} ${(cells.reduce((sum, cell) => sum + cell.mean * cell.n, 0) / n).toFixed(2)} (n = ${n})`
        : `${name} none yet`;
    });
    const [a, b] = ResultsReading.METHODS.map(([key]) => closeness[key]);
    const apart = classes.filter((name) => a[name]?.ci_low != null && b[name]?.ci_low != null
      && (a[name].ci_low > b[name].ci_high || b[name].ci_low > a[name].ci_high));
    return `Mean closeness on the 1-to-5 scale: ${means.join(', ')}. `
      + (apart.length ? `The two methods' 95% intervals do not overlap for ${apart.join(', ')}.`
        : 'Their 95% intervals overlap for every class (or are not yet defined): no class tells them apart yet.');
  }

  /**
   * Krippendorff's own reading of alpha: at least 0.800 to rely on the data, 0.667 for tentative conclusions.
   *
   * @param {{alpha: Object<string, number|null>}} results
   * @returns {string}
   */
  static alpha({ alpha }) {
    const names = { human_label: "the person's expression", character_label: "the character's expression",
      closeness: 'closeness' };
    const level = (value) => (value >= 0.8 ? 'reliable' : value >= 0.667 ? 'enough for tentative conclusions'
      : 'too low to rely on');
    const parts = Object.entries(alpha).map(([key, value]) => (value === null ? `${names[key]}: undefined`
      : `${names[key]}: ${value.toFixed(3)}, ${level(value)}`));
    return `Alpha of ${parts.join('; of ')} (Krippendorff: 0.800 or more to rely on, 0.667 for tentative `
      + 'conclusions).';
  }
}

function percent(share) {
  return `${Math.round(share * 100)}%`;
}
