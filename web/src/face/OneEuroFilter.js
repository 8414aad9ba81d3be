/**
 * @typedef {Object} OneEuroOptions
 * @property {number} [minCutoff=1] - Cutoff frequency in Hz while the value holds still: lower removes more
 *   jitter and lags more.
 * @property {number} [beta=0] - How much the cutoff rises with the value's speed (Hz per unit a second):
 *   higher follows fast moves with less lag.
 * @property {number} [derivativeCutoff=1] - Cutoff in Hz of the speed estimate itself.
 */

const DEFAULTS = { minCutoff: 1, beta: 0, derivativeCutoff: 1 };

/**
 * The 1€ filter (Casiez, Roussel and Vogel, CHI 2012): a low-pass filter whose cutoff rises with the signal's
 * speed, so a still value stops jittering while a moving one keeps up. Samples may come at any rate, at times
 * that only go forward (camera frames are read as fast as the networks go, not on a clock).
 *
 * ```js
 * const filter = new OneEuroFilter({ minCutoff: 1, beta: 1 });
 * const smooth = filter.filter(value, performance.now() / 1000);
 * ```
 */
export class OneEuroFilter {
  /**
   * @param {OneEuroOptions} [options]
   * @throws {Error} `OneEuroFilter: ...` for an unknown option, or a cutoff that is not positive.
   */
  constructor(options = {}) {
    const unknown = Object.keys(options).filter((key) => !(key in DEFAULTS));
    if (unknown.length > 0) throw new Error(`OneEuroFilter: unknown option ${unknown.join(', ')}`);
    const settings = { ...DEFAULTS, ...options };
    if (!(settings.minCutoff > 0) || !(settings.derivativeCutoff > 0) || !(settings.beta >= 0)) {
      throw new Error('OneEuroFilter: minCutoff and derivativeCutoff must be above 0, beta at least 0');
    }
    /** The options in force. @type {Required<OneEuroOptions>} */
    this.options = settings;
  }

  #time = null;
  #value = 0;
  #speed = 0;

  /**
   * The filtered value of a new sample.
   *
   * @param {number} value
   * @param {number} seconds - The sample's time; a sample not after the last one returns the last output.
   * @returns {number}
   */
  filter(value, seconds) {
    if (this.#time === null) {
      this.#time = seconds;
      this.#value = value;
      this.#speed = 0;
      return value;
    }
    const elapsed = seconds - this.#time;
    if (!(elapsed > 0)) return this.#value;
    const { minCutoff, beta, derivativeCutoff } = this.options;
    const speed = (value - this.#value) / elapsed;
    this.#speed += smoothing(derivativeCutoff, elapsed) * (speed - this.#speed);
    const cutoff = minCutoff + beta * Math.abs(this.#speed);
    this.#value += smoothing(cutoff, elapsed) * (value - this.#value);
    this.#time = seconds;
    return this.#value;
  }

  /** Forgets the past: the next sample passes through as it is. */
  reset() {
    this.#time = null;
  }
}

/** The exponential smoothing factor of a first-order low-pass at `cutoff` Hz over `elapsed` seconds. */
function smoothing(cutoff, elapsed) {
  const timeConstant = 1 / (2 * Math.PI * cutoff);
  return 1 / (1 + timeConstant / elapsed);
}
