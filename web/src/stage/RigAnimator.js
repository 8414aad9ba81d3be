/**
 * Moves a character smoothly from the rig it shows to a target rig over a duration, with easing.
 *
 * The animator owns no clock: whoever draws frames calls {@link RigAnimator#update} with the time that
 * passed, so the viewer drives it from its render loop and tests drive it with explicit steps.
 */
export class RigAnimator {
  /**
   * Ease in and out (cubic): slow start, slow end, symmetric.
   *
   * @param {number} t - Progress in [0, 1].
   * @returns {number} Eased progress in [0, 1].
   */
  static easeInOutCubic(t) {
    return t < 0.5 ? 4 * t * t * t : 1 - (-2 * t + 2) ** 3 / 2;
  }

  /**
   * @param {CharacterModel} model - The model to animate; its rig is read at the start of each animation.
   * @param {{duration?: number, easing?: function(number): number}} [options] - Defaults for
   *   {@link RigAnimator#animateTo}: duration in seconds (0.6) and easing (ease in-out cubic).
   */
  constructor(model, { duration = 0.6, easing = RigAnimator.easeInOutCubic } = {}) {
    /**
     * The animated model.
     *
     * @type {CharacterModel}
     */
    this.model = model;

    /**
     * Default duration of an animation, in seconds.
     *
     * @type {number}
     */
    this.duration = duration;

    /**
     * Default easing of an animation.
     *
     * @type {function(number): number}
     */
    this.easing = easing;
  }

  #from = null;
  #to = null;
  #elapsed = 0;
  #animationDuration = 0;
  #animationEasing = null;
  #settle = null;

  /**
   * Whether an animation is running.
   *
   * @type {boolean}
   */
  get isAnimating() {
    return this.#to !== null;
  }

  /**
   * Starts moving from the model's current rig to `target`. A running animation is stopped first (its
   * promise resolves `false`); the new one starts from wherever the model is.
   *
   * @param {Object<string, number>} target - The rig to reach; missing parameters are 0.
   * @param {{duration?: number, easing?: function(number): number}} [options] - Overrides the defaults.
   * @returns {Promise<boolean>} Resolves `true` when the target is reached, `false` if stopped before.
   * @throws {Error} `CharacterModel: ...` when `target` is not a valid rig for the model.
   */
  animateTo(target, { duration = this.duration, easing = this.easing } = {}) {
    const to = this.model.schema.normalize(target, 'CharacterModel');
    if (!(duration >= 0)) throw new RangeError(`RigAnimator: duration must be >= 0 seconds, got ${duration}`);
    this.stop();
    this.#from = this.model.getRig();
    this.#to = to;
    this.#elapsed = 0;
    this.#animationDuration = duration;
    this.#animationEasing = easing;
    const finished = new Promise((resolve) => {
      this.#settle = resolve;
    });
    if (duration === 0) this.update(0);
    return finished;
  }

  /**
   * Advances the running animation and applies the in-between rig to the model.
   *
   * @param {number} dt - Seconds since the previous update.
   * @returns {boolean} Whether the animation is still running afterwards.
   */
  update(dt) {
    if (this.#to === null) return false;
    this.#elapsed += Math.max(0, dt);
    const progress = this.#animationDuration === 0 ? 1 : Math.min(1, this.#elapsed / this.#animationDuration);
    const eased = this.#animationEasing(progress);
    const rig = {};
    for (const [name, end] of Object.entries(this.#to)) {
      const start = this.#from[name];
      // Clamped: an easing may overshoot, and the model refuses values outside [0, 1].
      rig[name] = progress === 1 ? end : Math.min(1, Math.max(0, start + (end - start) * eased));
    }
    this.model.setRig(rig);
    if (progress === 1) this.#finish(true);
    return this.isAnimating;
  }

  /**
   * Stops the running animation where it is; its promise resolves `false`.
   */
  stop() {
    if (this.#to !== null) this.#finish(false);
  }

  /**
   * Stops any running animation; the animator holds no other resources.
   */
  dispose() {
    this.stop();
  }

  #finish(reached) {
    const settle = this.#settle;
    this.#from = null;
    this.#to = null;
    this.#settle = null;
    settle(reached);
  }
}
