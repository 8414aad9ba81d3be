/** Region given to a VRM's parameters: its expressions, not its morph targets. */
const VRM_REGION = 'VRM expressions';

/**
 * The rig of a VRM avatar: its expressions (VRM 1.0 names, e.g. `happy`, `blink`, `aa`, and its custom ones),
 * set through `@pixiv/three-vrm`'s expression manager, which applies each expression's morph target and
 * material binds and the avatar's own override rules (an emotion that blocks the blink or the mouth).
 */
export class VrmExpressions {
  /**
   * @param {import('@pixiv/three-vrm').VRM} vrm - What three-vrm's loader plugin gave (`gltf.userData.vrm`).
   * @throws {Error} `CharacterModel: ...` when the avatar has no expressions.
   */
  constructor(vrm) {
    const manager = vrm.expressionManager;
    const names = (manager?.expressions ?? []).map((expression) => expression.expressionName);
    if (names.length === 0) {
      throw new Error('CharacterModel: the VRM has no expressions (VRMC_vrm.expressions, or VRM 0.x '
        + 'blendShapeMaster), so there is nothing to rig');
    }

    /**
     * The avatar as three-vrm reads it.
     *
     * @type {import('@pixiv/three-vrm').VRM}
     */
    this.vrm = vrm;

    /**
     * The rig parameters, one per expression, in the file's order: `{name, region}`.
     *
     * @type {Array<{name: string, region: string}>}
     */
    this.parameters = names.map((name) => ({ name, region: VRM_REGION }));

    /**
     * Whether the file is VRM 0.x (three-vrm turned it to face +Z, as 1.0 files do).
     *
     * @type {boolean}
     */
    this.isVrm0 = vrm.meta?.metaVersion === '0';
  }

  /**
   * Sets every expression's weight and applies them (morph targets, materials, override rules).
   *
   * @param {Object<string, number>} rig - Every expression's weight in [0, 1].
   */
  set(rig) {
    const manager = this.vrm.expressionManager;
    for (const [name, value] of Object.entries(rig)) manager.setValue(name, value);
    manager.update();
  }

  /**
   * The morph target weights a rig gives, as three-vrm applies it (binds and override rules), without
   * changing what the avatar shows: for writing a take into the file as a glTF animation of morph targets.
   *
   * @param {Object<string, number>} rig - Every expression's weight in [0, 1].
   * @param {Mesh[]} meshes - The meshes with morph targets.
   * @returns {Object<string, number>} Morph target name to weight, for every target of `meshes` (the first
   *   mesh that has a name gives its weight).
   */
  morphWeights(rig, meshes) {
    const shown = this.get();
    this.set(rig);
    const weights = {};
    for (const mesh of meshes) {
      for (const [name, index] of Object.entries(mesh.morphTargetDictionary)) {
        weights[name] ??= mesh.morphTargetInfluences[index];
      }
    }
    this.set(shown);
    return weights;
  }

  /**
   * The weights the expressions are set to (before override rules).
   *
   * @returns {Object<string, number>} Every expression, in the file's order.
   */
  get() {
    const manager = this.vrm.expressionManager;
    return Object.fromEntries(this.parameters.map(({ name }) => [name, manager.getValue(name) ?? 0]));
  }
}
