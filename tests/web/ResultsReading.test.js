import { describe, expect, test } from 'vitest';
import { ResultsReading } from '../../web/src/results/ResultsReading.js';

const CLASSES = ['joy', 'anger'];
const cell = (correct, total) => ({ correct, total, accuracy: total ? correct / total : null });
const results = (by = 'known') => ({
  classes: CLASSES,
  grouping: { by },
  accuracy: {
    human: { joy: cell(9, 10), anger: cell(6, 10) },
    character: { exprgen: { joy: cell(5, 5), anger: cell(3, 5) }, geometric: { joy: cell(2, 5), anger: cell(0, 5) } },
  },
  confusion: { counts: { exprgen: [[4, 1], [0, 5]], geometric: [[1, 4], [0, 0]] } },
  closeness: {
    exprgen: { joy: { n: 5, mean: 4.6, ci_low: 4.1, ci_high: 5.1 }, anger: { n: 5, mean: 3.0, ci_low: 2, ci_high: 4 } },
    geometric: { joy: { n: 5, mean: 2.0, ci_low: 1.5, ci_high: 2.5 }, anger: { n: 1, mean: 3, ci_low: null, ci_high: null } },
  },
  alpha: { human_label: 0.85, character_label: 0.7, closeness: null },
});

describe('ResultsReading', () => {
  test('accuracy sums each series over the classes, and says what the majority grouping measures', () => {
    expect(ResultsReading.accuracy(results())).toBe("Raters named the stimulus's class for the person in 75% of 20 "
      + "answers; for ExprGen's characters in 80% of 10 answers, for the geometric baseline's characters in 20% of "
      + '10 answers.');
    expect(ResultsReading.accuracy(results('majority'))).toMatch(/how far raters agree with one another/);
  });

  test('confusion reads the diagonal of each method', () => {
    expect(ResultsReading.confusion(results())).toBe('The diagonal: the person and the character seen as the same '
      + "expression, ExprGen's in 90% of 10 assignments; the geometric baseline's in 20% of 5 assignments.");
  });

  test('closeness weighs the means by their answers and names the classes whose intervals part', () => {
    expect(ResultsReading.closeness(results())).toBe('Mean closeness on the 1-to-5 scale: ExprGen 3.80 (n = 10), '
      + "the geometric baseline 2.17 (n = 6). The two methods' 95% intervals do not overlap for joy.");
    const overlapping = results();
    overlapping.closeness.geometric.joy = { n: 5, mean: 4, ci_low: 3, ci_high: 4.5 };
    expect(ResultsReading.closeness(overlapping)).toMatch(/overlap for every class/);
  });

  test("alpha reads each value on Krippendorff's scale", () => {
    expect(ResultsReading.alpha(results())).toBe("Alpha of the person's expression: 0.850, reliable; of the "
      + "character's expression: 0.700, enough for tentative conclusions; of closeness: undefined (Krippendorff: "
      + '0.800 or more to rely on, 0.667 for tentative conclusions).');
  });
});
