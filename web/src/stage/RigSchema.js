/**
 * The rule every rig obeys (docs/character-format.md): a JSON object of parameter name to a number in
 * [0, 1]; a parameter that is missing is 0 (rest). One schema serves the model, the manifest's key poses
 * and the render page, so they cannot disagree about what a valid rig is.
 */
export class RigSchema {
  /**
   * @param {string[]} parameterNames - The character's parameters, in rig order.
   */
  constructor(parameterNames) {
    /**
     * The parameter names, in rig order.
     *
     * @type {string[]}
     */
    this.parameterNames = [...parameterNames];
    this.#known = new Set(this.parameterNames);
  }

  #known;

  /**
   * Checks a rig and fills in the missing parameters with 0.
   *
   * @param {Object<string, number>} rig - Parameter name to value.
   * @param {string} owner - Prefix for error messages: the module (and place) that asked.
   * @returns {Object<string, number>} Every parameter, in rig order.
   * @throws {Error} `owner: ...` naming the first problem: not an object, unknown parameter, not a finite
   *   number, outside [0, 1].
   */
  normalize(rig, owner) {
    if (rig === null || typeof rig !== 'object' || Array.isArray(rig)) {
      throw new TypeError(`${owner}: a rig must be an object of parameter name to value, got ${describe(rig)}`);
    }
    for (const [name, value] of Object.entries(rig)) {
      if (!this.#known.has(name)) {
        throw new RangeError(
          `${owner}: unknown parameter "${name}"; known parameters: ${this.parameterNames.join(', ')}`,
        );
      }
      if (typeof value !== 'number' || !Number.isFinite(value)) {
        throw new TypeError(`${owner}: parameter "${name}" must be a number in [0, 1], got ${describe(value)}`);
      }
      if (value < 0 || value > 1) {
        throw new RangeError(`${owner}: parameter "${name}" is ${value}, outside [0, 1]`);
      }
    }
    const full = {};
    for (const name of this.parameterNames) full[name] = rig[name] ?? 0;
    return full;
  }

  /**
   * The rest rig: every parameter at 0.
   *
   * @returns {Object<string, number>}
   */
  rest() {
    return this.normalize({}, 'RigSchema');
  }
}

function describe(value) {
  if (value === null) return 'null';
  if (Array.isArray(value)) return 'an array';
  if (typeof value === 'string') return JSON.stringify(value);
  if (typeof value === 'object') return 'an object';
  return String(value);
}
