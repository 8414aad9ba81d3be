/**
 * @typedef {Object} TakeJson
 * @property {string} format - `exprgen-take`.
 * @property {number} version - 1.
 * @property {number} duration - Seconds from the first frame to the last.
 * @property {number[]} times - Each frame's time in seconds, the first at 0.
 * @property {{classes: string[], values: number[][]}} expressions - Each frame's class probabilities, in
 *   class order.
 * @property {Object<string, {parameters: string[], values: number[][]}>} characters - Character to its rig
 *   at each frame, values in parameter order.
 */

/**
 * A take: a performance recorded from the camera, the rig every character was given at each frame read, with
 * the frame's time and the face's expression. Becomes JSON (every character, for an engine's own importer or
 * a study's analysis) or, one character at a time, an animation of its morph targets for addMorphAnimation().
 *
 * ```js
 * const take = new Take({ mira: ['browInnerUp_L', ...] }, ['anger', ...]);
 * take.add(performance.now() / 1000, detail.expression, detail.rigs);
 * const glb = addMorphAnimation(await (await fetch(miraUrl)).arrayBuffer(), take.animation('mira', 'take 1'));
 * ```
 */
export class Take {
  /**
   * @param {Object<string, string[]>} characters - Each character the take records, with its parameter names
   *   in rig order.
   * @param {string[]} classes - The expression classes, in the manifest's order.
   */
  constructor(characters, classes) {
    this.#characters = Object.fromEntries(Object.entries(characters).map(([name, parameters]) => [name,
      { parameters: [...parameters], values: [] }]));
    this.#classes = [...classes];
  }

  #characters;
  #classes;
  #start = null;
  #times = [];
  #expressions = [];

  /**
   * How many frames the take holds.
   *
   * @type {number}
   */
  get frameCount() {
    return this.#times.length;
  }

  /**
   * Seconds from the first frame to the last (0 for fewer than two frames).
   *
   * @type {number}
   */
  get duration() {
    return this.#times.at(-1) ?? 0;
  }

  /**
   * The characters the take records.
   *
   * @type {string[]}
   */
  get characters() {
    return Object.keys(this.#characters);
  }

  /**
   * Adds a frame.
   *
   * @param {number} seconds - When the frame was read, on any clock that only goes forward (the first frame
   *   becomes time 0).
   * @param {Object<string, number>} expression - Class to probability.
   * @param {Object<string, Object<string, number>>} rigs - Character to rig; every character of the take.
   * @throws {Error} `Take: ...` for a frame not after the last one, or a rig missing for a character.
   */
  add(seconds, expression, rigs) {
    const time = this.#start === null ? 0 : seconds - this.#start;
    if (this.#times.length > 0 && !(time > this.#times.at(-1))) {
      throw new Error(`Take: a frame at ${seconds} s is not after the last one`);
    }
    const missing = this.characters.filter((name) => !rigs[name]);
    if (missing.length > 0) throw new Error(`Take: the frame has no rig for ${missing.join(', ')}`);
    this.#start ??= seconds;
    this.#times.push(time);
    this.#expressions.push(this.#classes.map((name) => expression[name] ?? 0));
    for (const [name, { parameters, values }] of Object.entries(this.#characters)) {
      values.push(parameters.map((parameter) => rigs[name][parameter] ?? 0));
    }
  }

  /**
   * One character's part of the take, for addMorphAnimation(): each parameter's values drive the morph
   * target of the same name, as CharacterModel.setRig() does.
   *
   * @param {string} character
   * @param {string} name - The animation's name.
   * @returns {import('./addMorphAnimation.js').MorphAnimation}
   * @throws {Error} `Take: ...` for a character the take does not record.
   */
  animation(character, name) {
    const part = this.#characters[character];
    if (!part) throw new Error(`Take: no character "${character}" in the take; it has ${this.characters.join(', ')}`);
    const weights = Object.fromEntries(part.parameters.map((parameter, p) => [parameter,
      Float32Array.from(part.values, (frame) => frame[p])]));
    return { name, times: Float32Array.from(this.#times), weights };
  }

  /** @returns {TakeJson} */
  toJSON() {
    return {
      format: 'exprgen-take',
      version: 1,
      duration: this.duration,
      times: [...this.#times],
      expressions: { classes: [...this.#classes], values: this.#expressions.map((frame) => [...frame]) },
      characters: Object.fromEntries(Object.entries(this.#characters).map(([name, { parameters, values }]) => [
        name, { parameters: [...parameters], values: values.map((frame) => [...frame]) }])),
    };
  }
}
