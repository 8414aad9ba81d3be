/**
 * The most likely class of an expression and its probability (the first of a tie, in class order). A module
 * of its own, so that the page's displays import no onnxruntime (the networks run in a worker).
 *
 * @param {Object<string, number>} expression - Class to probability, as ExpressionTransfer's transfer() and
 *   perceive() give it.
 * @returns {[string, number]}
 */
export function mostLikely(expression) {
  return Object.entries(expression).reduce((best, entry) => (entry[1] > best[1] ? entry : best));
}
