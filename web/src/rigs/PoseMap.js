/**
 * A map from the primary character's rig to the rig of a character of the user's own, made in the page from
 * a few poses: the paper's C-MLP maps the primary's rig to a secondary's from pairs of images of one
 * expression; here the pairs are the primary's strongest key pose of each class and the user's pose of it.
 *
 * ```js
 * const map = PoseMap.fit({ primary: manifest.character('mira'), parameters: ['Angry', 'Surprised', 'Sad'],
 *   poses: { anger: { Angry: 1 }, surprise: { Surprised: 1 } } });
 * model.setRig(map.rigFromPrimary(primaryRig));
 * const saved = JSON.stringify(map);   // and PoseMap.fromJSON(JSON.parse(saved), { primary, parameters })
 * ```
 *
 * A rig of the primary is read as a mix of its expressions: the non-negative weights of its strongest key
 * pose of each class that come nearest to the rig (least squares). The character's rig is the same mix of
 * the user's poses (a class the user did not pose adds nothing: rest), clipped to [0, 1]. A face half as
 * surprised as the primary's strongest surprise gives half the user's surprise pose; a blend of two classes,
 * a blend of the two poses. A linear map fitted to the 21 key poses instead either shrank the poses
 * themselves (ridge penalty 0.01: the strongest surprise gave 0.90 of its pose) or, with less penalty, left
 * the weights of whatever the key poses do not span to chance.
 */
export class PoseMap {
  /**
   * The `format` of a saved map.
   *
   * @type {string}
   */
  static FORMAT = 'exprgen-pose-map/1';

  /**
   * Fits the map from the user's poses.
   *
   * @param {{primary: Object, parameters: string[], poses: Object<string, Object<string, number>>,
   *   moves?: Object<string, {controls: Object<string, number>, rig: Object<string, number>}>}} options -
   *   `primary`: the primary's manifest entry (its `name`, `parameters` and `keyPoses`); `parameters`: the
   *   user's character's parameter names; `poses`: class to the user's rig for it (at least one pose or
   *   move); `moves`: moves of the primary's beside its expressions (a blink, an open jaw), each the primary's
   *   controls at full and the character's rig for it, read in the same mix, so that a blink is the
   *   character's blink rather than a little sadness (VrmRig; not saved by `toJSON`).
   * @returns {PoseMap}
   * @throws {Error} `PoseMap: ...` for no pose, a class the primary has no key pose of, an unknown parameter
   *   or a value outside [0, 1].
   */
  static fit({ primary, parameters, poses, moves = {} }) {
    const classes = [...new Set(primary.keyPoses.map((pose) => pose.class))];
    const entries = Object.entries(poses ?? {});
    if (entries.length === 0 && Object.keys(moves).length === 0) throw new Error('PoseMap: pose the character for at least one expression first');
    const known = new Set(parameters);
    for (const [name, rig] of entries) {
      if (!classes.includes(name)) {
        throw new Error(`PoseMap: "${name}" is not an expression of ${primary.name}'s; expressions: `
          + classes.join(', '));
      }
      if (rig === null || typeof rig !== 'object' || Array.isArray(rig)) {
        throw new Error(`PoseMap: the pose for ${name} must be an object of parameter name to value`);
      }
      for (const [parameter, value] of Object.entries(rig)) {
        if (!known.has(parameter)) {
          throw new Error(`PoseMap: the pose for ${name} names "${parameter}", which this character does not have; `
            + `its parameters: ${parameters.join(', ')}`);
        }
        if (typeof value !== 'number' || !(value >= 0 && value <= 1)) {
          throw new Error(`PoseMap: the pose for ${name} gives "${parameter}" ${JSON.stringify(value)}, not a `
            + 'number in [0, 1]');
        }
      }
    }
    const controls = primary.parameters.map((parameter) => parameter.name);
    const atoms = classes.map((name) => {
      const [strongest] = primary.keyPoses.filter((pose) => pose.class === name)
        .sort((a, b) => b.intensity - a.intensity);
      return controls.map((control) => strongest.rig[control] ?? 0);
    });
    const outputs = classes.map((name) => parameters.map((parameter) => poses[name]?.[parameter] ?? 0));
    for (const { controls: moved, rig } of Object.values(moves)) {
      atoms.push(controls.map((control) => moved[control] ?? 0));
      outputs.push(parameters.map((parameter) => rig[parameter] ?? 0));
    }
    return new PoseMap(primary.name, controls, [...parameters], structuredClone(Object.fromEntries(entries)),
      atoms, outputs);
  }

  /**
   * A saved map (`toJSON`'s object), fitted again for this character.
   *
   * @param {Object} json - What `JSON.parse` made of a saved map.
   * @param {{primary: Object, parameters: string[]}} character - The primary's manifest entry and the
   *   character's parameter names, which the map must have been made for.
   * @returns {PoseMap}
   * @throws {Error} `PoseMap: ...` for something that is not a saved map, a map of another primary or
   *   another rig (naming the parameters that differ), or a bad pose.
   */
  static fromJSON(json, { primary, parameters }) {
    if (json === null || typeof json !== 'object' || json.format !== PoseMap.FORMAT) {
      throw new Error(`PoseMap: this is not a saved pose map (its "format" is not "${PoseMap.FORMAT}")`);
    }
    if (json.primary !== primary.name) {
      throw new Error(`PoseMap: this map reads ${JSON.stringify(json.primary)}'s rig, not ${primary.name}'s`);
    }
    const saved = Array.isArray(json.parameters) ? json.parameters : [];
    const missing = parameters.filter((name) => !saved.includes(name));
    const extra = saved.filter((name) => !parameters.includes(name));
    if (missing.length || extra.length) {
      const parts = [extra.length && `it has ${extra.join(', ')}`, missing.length && `it lacks ${missing.join(', ')}`];
      throw new Error(`PoseMap: this map is for another rig (${parts.filter(Boolean).join('; ')})`);
    }
    return PoseMap.fit({ primary, parameters, poses: json.poses });
  }

  /**
   * @param {string} primary - The primary's name.
   * @param {string[]} controls - The primary's parameter names, in its rig order.
   * @param {string[]} parameters - The character's parameter names.
   * @param {Object<string, Object<string, number>>} poses - The poses the map was made from.
   * @param {number[][]} atoms - (classes x controls) the primary's strongest key pose of each class, then
   *   its moves.
   * @param {number[][]} outputs - (classes x parameters) the user's pose of each class (rest where none),
   *   then the character's rig of each move.
   */
  constructor(primary, controls, parameters, poses, atoms, outputs) {
    /**
     * The primary character whose rig the map reads.
     *
     * @type {string}
     */
    this.primary = primary;

    /**
     * The character's parameter names.
     *
     * @type {string[]}
     */
    this.parameters = parameters;

    /**
     * Class to the user's pose for it.
     *
     * @type {Object<string, Object<string, number>>}
     */
    this.poses = poses;

    this.#controls = controls;
    this.#atoms = atoms;
    this.#outputs = outputs;
  }

  #controls;
  #atoms;
  #outputs;

  /**
   * The classes the user posed.
   *
   * @type {string[]}
   */
  get classes() {
    return Object.keys(this.poses);
  }

  /**
   * The character's rig for a rig of the primary.
   *
   * @param {Object<string, number>} primaryRig - The primary's control name to value (missing: 0).
   * @returns {Object<string, number>} Every parameter of the character, in [0, 1].
   */
  rigFromPrimary(primaryRig) {
    const x = this.#controls.map((control) => primaryRig[control] ?? 0);
    const mix = nonNegativeMix(this.#atoms, x);
    return Object.fromEntries(this.parameters.map((parameter, column) => {
      const value = mix.reduce((sum, weight, row) => sum + weight * this.#outputs[row][column], 0);
      return [parameter, Math.min(1, Math.max(0, value))];
    }));
  }

  /**
   * What a saved map holds: its poses (the map is made from them again on load).
   *
   * @returns {{format: string, primary: string, parameters: string[], poses: Object}}
   */
  toJSON() {
    return { format: PoseMap.FORMAT, primary: this.primary, parameters: this.parameters, poses: this.poses };
  }
}

/** Sweeps of coordinate descent: the mix of seven poses settles within a few dozen. */
const SWEEPS = 200;

/**
 * The non-negative weights w of the (K x D) atoms that minimise |x - w A|^2, by coordinate descent (each
 * weight in turn set to its best non-negative value given the others: the problem is convex, so it
 * converges; the atoms are few and short).
 */
function nonNegativeMix(atoms, x) {
  const norms = atoms.map((atom) => atom.reduce((sum, value) => sum + value * value, 0));
  const weights = atoms.map(() => 0);
  const residual = [...x];
  for (let sweep = 0; sweep < SWEEPS; sweep += 1) {
    for (let k = 0; k < atoms.length; k += 1) {
      if (norms[k] === 0) continue;
      const atom = atoms[k];
      const step = atom.reduce((sum, value, d) => sum + value * residual[d], 0) / norms[k];
      const next = Math.max(0, weights[k] + step);
      const change = next - weights[k];
      if (change === 0) continue;
      for (let d = 0; d < atom.length; d += 1) residual[d] -= change * atom[d];
      weights[k] = next;
    }
  }
  return weights;
}
