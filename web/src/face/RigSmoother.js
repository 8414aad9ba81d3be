import { OneEuroFilter } from './OneEuroFilter.js';

/**
 * The rigs of a live face, smoothed over time: one 1€ filter per character and parameter, so that a face
 * holding an expression holds the characters still (a camera's noise and the networks' frame-to-frame
 * flicker removed) while a change of expression still comes through within a frame or two. Values stay in
 * [0, 1]: each output is a blend of inputs.
 *
 * ```js
 * const smoother = new RigSmoother();
 * const rigs = smoother.smooth(reading.rigs, performance.now() / 1000);
 * ```
 */
export class RigSmoother {
  /**
   * What the camera's frames are smoothed with (benchmarks/rig_smoothing.mjs measures the choice).
   *
   * @type {Required<import('./OneEuroFilter.js').OneEuroOptions>}
   */
  static DEFAULTS = Object.freeze({ minCutoff: 1, beta: 2, derivativeCutoff: 1 });

  /**
   * @param {import('./OneEuroFilter.js').OneEuroOptions} [options] - Default: RigSmoother.DEFAULTS.
   */
  constructor(options = RigSmoother.DEFAULTS) {
    // A filter checks the options now, rather than at the first frame.
    this.#options = new OneEuroFilter(options).options;
  }

  #options;
  #filters = new Map();

  /**
   * The smoothed rigs of a new frame.
   *
   * @param {Object<string, Object<string, number>>} rigs - Character to rig.
   * @param {number} seconds - The frame's time, after the last frame's.
   * @returns {Object<string, Object<string, number>>} The same characters and parameters, smoothed.
   */
  smooth(rigs, seconds) {
    return Object.fromEntries(Object.entries(rigs).map(([character, rig]) => [character, Object.fromEntries(
      Object.entries(rig).map(([parameter, value]) => [parameter, this.#filter(`${character}\u0000${parameter}`)
        .filter(value, seconds)]),
    )]));
  }

  /** Forgets the past (a new camera session): the next frame passes through as it is. */
  reset() {
    this.#filters.clear();
  }

  #filter(key) {
    let filter = this.#filters.get(key);
    if (!filter) {
      filter = new OneEuroFilter(this.#options);
      this.#filters.set(key, filter);
    }
    return filter;
  }
}
