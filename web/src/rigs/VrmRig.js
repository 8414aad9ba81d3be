import mapping from '../../../core/exprgen_core/vrm.json';
import { PoseMap } from './PoseMap.js';

/**
 * A VRM avatar (VRoid, VTubing tools; VRM 1.0 or 0.x, loaded through `@pixiv/three-vrm`), driven from the
 * primary character's rig through the one mapping of `core/exprgen_core/vrm.json`: the primary's rig is read
 * as a mix of its strongest key pose of each class (PoseMap), each class's weight goes to the avatar's
 * expression of it (`happy` for joy, `angry`, `sad`, `surprised`; disgust and fear to custom expressions of
 * those names, else to a blend of presets), and the primary's own moves, read in the same mix, drive the
 * avatar's blink and mouth (`blinkLeft`/`blinkRight` or `blink` from her lids, `aa` from her jaw, `ou` from
 * her pucker).
 *
 * Reading the primary's rig, not the HCNN's probabilities, gives the avatar the rig's own strength and blend
 * (a faint face a faint `happy`, the same narrow blend between classes as every other character).
 *
 * ```js
 * const vrm = VrmRig.bind(model.parameters.map((parameter) => parameter.name), manifest.character('mira'));
 * if (vrm) model.setRig(vrm.rigFromPrimary(primaryRig));
 * ```
 */
export class VrmRig {
  /**
   * The primary character whose rig the mapping reads.
   *
   * @type {string}
   */
  static PRIMARY = mapping.primary;

  /**
   * Binds a VRM avatar's expressions to the primary's rig.
   *
   * @param {string[]} expressionNames - The avatar's expressions (`CharacterModel#parameters` names of a VRM).
   * @param {Object} primary - The primary's manifest entry (`name`, `parameters`, `keyPoses`).
   * @returns {?VrmRig} Null when the avatar has none of the expressions the mapping drives.
   * @throws {Error} `VrmRig: ...` when `primary` is not the character the mapping reads.
   */
  static bind(expressionNames, primary) {
    if (primary?.name !== mapping.primary) {
      throw new Error(`VrmRig: the mapping reads ${mapping.primary}'s rig, not ${primary?.name ?? 'nothing'}'s`);
    }
    const names = new Set(expressionNames);
    const has = (alternative) => Object.keys(alternative).every((name) => names.has(name));
    const poses = {};
    for (const [name, alternatives] of Object.entries(mapping.classes)) {
      const shown = alternatives.find(has);
      if (shown) poses[name] = shown;
    }
    const ownMoves = Object.assign({}, ...mapping['own moves'].map((alternatives) => alternatives.find(has)));
    if (Object.keys(poses).length === 0 && Object.keys(ownMoves).length === 0) return null;
    const moves = Object.fromEntries(Object.entries(ownMoves)
      .map(([name, controls]) => [name, { controls, rig: { [name]: 1 } }]));
    return new VrmRig(PoseMap.fit({ primary, parameters: [...names], poses, moves }), Object.keys(ownMoves));
  }

  /**
   * @param {PoseMap} map - The avatar's expressions for the primary's key poses and own moves.
   * @param {string[]} ownMoves - The avatar's expressions that the primary's own moves drive.
   */
  constructor(map, ownMoves) {
    /**
     * The avatar's expressions that follow the primary's blink and mouth.
     *
     * @type {string[]}
     */
    this.ownMoves = ownMoves;
    this.#map = map;
  }

  #map;

  /**
   * The primary character whose rig this binding reads (VrmRig.PRIMARY).
   *
   * @type {string}
   */
  get primary() {
    return mapping.primary;
  }

  /**
   * The expression classes the avatar shows (neutral is its rest).
   *
   * @type {string[]}
   */
  get classes() {
    return this.#map.classes;
  }

  /**
   * The avatar's expression weights for a rig of the primary.
   *
   * @param {Object<string, number>} primaryRig - The primary's control name to value in [0, 1] (missing: 0).
   * @returns {Object<string, number>} Every expression of the avatar to a weight in [0, 1].
   * @throws {Error} `VrmRig: ...` for a value that is not a finite number.
   */
  rigFromPrimary(primaryRig) {
    for (const [control, value] of Object.entries(primaryRig)) {
      if (!Number.isFinite(value)) {
        throw new Error(`VrmRig: the primary's "${control}" is ${value}, not a finite number`);
      }
    }
    return this.#map.rigFromPrimary(primaryRig);
  }
}
