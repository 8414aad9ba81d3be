/**
 * What the character shows, by attribute, for `<exprgen-character>` (mixed onto CharacterElement):
 * - `expression`: a class (`joy`): the character's strongest key pose of that class.
 * - `pose`: a key pose by name (`joy-2`; the character's format lists them).
 * - `rig`: a rig as JSON (`{"jawOpen": 0.4}`); missing parameters are 0.
 * The most specific one set wins (rig, then pose, then expression); none set is the rest pose. The first
 * pose is shown at once, later changes animate. An invalid value gets a notice over the character and an
 * `error` event, and the character keeps what it showed.
 *
 * @param {typeof import('./CharacterElement.js').CharacterElement} Base
 */
export const ExpressionFeature = (Base) => class extends Base {
  /** @returns {string[]} */
  static get observedAttributes() {
    return [...super.observedAttributes, 'expression', 'pose', 'rig'];
  }

  /** @type {string} */
  get expression() {
    return this.getAttribute('expression') ?? '';
  }

  set expression(value) {
    this.setAttribute('expression', value);
  }

  /** @type {string} */
  get pose() {
    return this.getAttribute('pose') ?? '';
  }

  set pose(value) {
    this.setAttribute('pose', value);
  }

  /**
   * The `rig` attribute, parsed; null when unset or not a JSON object.
   *
   * @type {?Object<string, number>}
   */
  get rig() {
    try {
      const rig = JSON.parse(this.getAttribute('rig'));
      return rig !== null && typeof rig === 'object' && !Array.isArray(rig) ? rig : null;
    } catch {
      return null;
    }
  }

  set rig(value) {
    this.setAttribute('rig', JSON.stringify(value));
  }

  /**
   * @param {string} name
   * @param {?string} previous
   * @param {?string} value
   */
  attributeChangedCallback(name, previous, value) {
    if (['expression', 'pose', 'rig'].includes(name)) {
      if (previous !== value && this.model) this.#showTarget(true);
      return;
    }
    super.attributeChangedCallback(name, previous, value);
  }

  /** @param {import('../stage/CharacterModel.js').CharacterModel} model */
  onModelLoad(model) {
    super.onModelLoad(model);
    this.#showTarget(false);
  }

  /** Shows the rig the attributes ask for, or a notice saying why not. */
  #showTarget(animate) {
    let target;
    try {
      target = this.#target();
      this.model.schema.normalize(target, 'CharacterModel');
    } catch (error) {
      this.showNotice(error.message);
      return;
    }
    this.showNotice('');
    if (animate) {
      this.animateTo(target);
    } else {
      this.animator.stop();
      this.model.setRig(target);
      this.requestRender();
    }
  }

  #target() {
    const { model } = this;
    const known = (values) => [...new Set(values)].join(', ') || 'none';
    if (this.hasAttribute('rig')) {
      const { rig } = this;
      if (rig === null) {
        const given = this.getAttribute('rig');
        throw new Error(`exprgen-character: rig must be a JSON object of parameter values, not ${given}`);
      }
      return rig;
    }
    if (this.pose) {
      const pose = model.keyPoses.find((candidate) => candidate.name === this.pose);
      if (!pose) {
        throw new Error(`exprgen-character: ${model.name} has no key pose "${this.pose}"; its key poses: `
          + `${known(model.keyPoses.map((candidate) => candidate.name))}`);
      }
      return pose.rig;
    }
    if (this.expression) {
      const poses = model.keyPoses.filter((candidate) => candidate.class === this.expression);
      if (poses.length === 0) {
        throw new Error(`exprgen-character: ${model.name} has no key pose of the expression "${this.expression}"; `
          + `its expressions: ${known(model.keyPoses.map((candidate) => candidate.class))}`);
      }
      return poses.reduce((best, pose) => (pose.intensity > best.intensity ? pose : best)).rig;
    }
    return {};
  }
};
