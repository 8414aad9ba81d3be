import mapping from '../../../core/exprgen_core/arkit.json';

/** ARKit's 52 blendshape names, in Apple's spelling. */
const SHAPES = Object.keys(mapping.shapes);

/** Lower-cased name to Apple's spelling. */
const BY_LOWER_CASE = new Map(SHAPES.map((shape) => [shape.toLowerCase(), shape]));

/**
 * The side suffixes files use for "Left" and "Right" besides Apple's own: `eyeBlink_L`, `eyeBlink_R`,
 * `eyeBlink_Left`, `eyeBlink.L`.
 */
const SIDE_SUFFIX = /[_.\-\s]?(l|r|left|right)$/i;

/**
 * A character whose morph targets carry ARKit's blendshape names (Ready Player Me heads, most face-capture
 * rigs), driven from the primary character's rig through the one mapping of `core/exprgen_core/arkit.json`:
 * both rigs are FACS action units, so each ARKit shape takes the primary's controls of its unit.
 *
 * ```js
 * const arkit = ArkitRig.bind(model.parameters.map((parameter) => parameter.name));
 * if (arkit) model.setRig(arkit.rigFromPrimary(primaryRig));
 * ```
 *
 * Names are recognised in the spellings files use: `eyeBlinkLeft`, `EyeBlinkLeft`, `eyeBlink_L`, `eyeBlink.L`,
 * and with a mesh prefix (`blendShape1.eyeBlinkLeft`, `Head:eyeBlinkLeft`). Morph targets with other names are left
 * as they are.
 */
export class ArkitRig {
  /**
   * ARKit's 52 blendshape names.
   *
   * @type {string[]}
   */
  static SHAPES = SHAPES;

  /**
   * The primary character whose controls the mapping reads.
   *
   * @type {string}
   */
  static PRIMARY = mapping.primary;

  /**
   * The ARKit shape a morph target name spells, or null.
   *
   * @param {string} name - A morph target name, e.g. `blendShape1.eyeBlink_L`.
   * @returns {?string} Apple's spelling, e.g. `eyeBlinkLeft`.
   */
  static shapeOf(name) {
    const parts = String(name).split(/[.:|]/).filter(Boolean);
    let bare = parts.pop() ?? '';
    if (/^(l|r|left|right)$/i.test(bare) && parts.length) bare = `${parts.pop()}_${bare}`;  // Blender's `.L`
    const exact = BY_LOWER_CASE.get(bare.toLowerCase());
    if (exact) return exact;
    const side = bare.match(SIDE_SUFFIX);
    if (!side) return null;
    const word = side[1].toLowerCase().startsWith('l') ? 'Left' : 'Right';
    return BY_LOWER_CASE.get(`${bare.slice(0, side.index)}${word}`.toLowerCase()) ?? null;
  }

  /**
   * Binds a rig's parameters (its morph target names) to ARKit's shapes.
   *
   * @param {string[]} parameterNames - The character's parameters, e.g. `CharacterModel#parameters` names.
   * @returns {?ArkitRig} Null when no parameter is an ARKit shape the primary's controls drive.
   */
  static bind(parameterNames) {
    const bindings = new Map();
    for (const name of parameterNames) {
      const shape = ArkitRig.shapeOf(name);
      if (shape) bindings.set(name, shape);
    }
    const driven = [...bindings.values()].some((shape) => Object.keys(mapping.shapes[shape].from).length > 0);
    return driven ? new ArkitRig(bindings) : null;
  }

  /**
   * @param {Map<string, string>} bindings - The character's parameter name to the ARKit shape it is.
   */
  constructor(bindings) {
    /**
     * The character's parameter name to the ARKit shape it is, for every parameter that is one.
     *
     * @type {Map<string, string>}
     */
    this.bindings = bindings;
  }

  /**
   * The primary character whose rig this binding reads (ArkitRig.PRIMARY).
   *
   * @type {string}
   */
  get primary() {
    return mapping.primary;
  }

  /**
   * The distinct ARKit shapes the character has.
   *
   * @type {string[]}
   */
  get shapes() {
    return [...new Set(this.bindings.values())];
  }

  /**
   * The distinct ARKit shapes the character has that the primary's controls drive (the others stay at 0).
   *
   * @type {string[]}
   */
  get drivenShapes() {
    return this.shapes.filter((shape) => Object.keys(mapping.shapes[shape].from).length > 0);
  }

  /**
   * The character's rig for a rig of the primary: each bound parameter set to its shape's weight.
   *
   * @param {Object<string, number>} primaryRig - The primary's control name to value in [0, 1] (missing: 0).
   * @returns {Object<string, number>} The character's parameter name to weight in [0, 1], for every bound
   *   parameter.
   * @throws {Error} `ArkitRig: ...` for a value that is not a finite number.
   */
  rigFromPrimary(primaryRig) {
    const rig = {};
    for (const [name, shape] of this.bindings) {
      let weight = 0;
      for (const [control, factor] of Object.entries(mapping.shapes[shape].from)) {
        const value = primaryRig[control] ?? 0;
        if (!Number.isFinite(value)) {
          throw new Error(`ArkitRig: the primary's "${control}" is ${value}, not a finite number`);
        }
        weight += factor * value;
      }
      rig[name] = Math.min(1, Math.max(0, weight));
    }
    return rig;
  }
}
