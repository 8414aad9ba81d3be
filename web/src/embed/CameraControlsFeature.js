import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

/**
 * `camera-controls` (a boolean attribute, property `cameraControls`) for `<exprgen-character>`: drag to
 * orbit the character, scroll or pinch to zoom, within the distances the viewer allows. Off by default, so
 * that a page scrolls over the widget.
 *
 * @param {typeof import('./CharacterElement.js').CharacterElement} Base
 */
export const CameraControlsFeature = (Base) => class extends Base {
  /** @returns {string[]} */
  static get observedAttributes() {
    return [...super.observedAttributes, 'camera-controls'];
  }

  /** @type {boolean} */
  get cameraControls() {
    return this.hasAttribute('camera-controls');
  }

  set cameraControls(value) {
    this.toggleAttribute('camera-controls', Boolean(value));
  }

  #orbit = null;

  #handleChange = () => this.requestRender();

  /**
   * @param {string} name
   * @param {?string} previous
   * @param {?string} value
   */
  attributeChangedCallback(name, previous, value) {
    if (name === 'camera-controls') {
      if (this.model) this.#update();
      return;
    }
    super.attributeChangedCallback(name, previous, value);
  }

  /** @param {import('../stage/CharacterModel.js').CharacterModel} model */
  onModelLoad(model) {
    super.onModelLoad(model);
    this.#update();
  }

  onModelUnload() {
    this.#removeOrbit();
    super.onModelUnload();
  }

  #update() {
    if (this.cameraControls && !this.#orbit) {
      const { stage, model } = this;
      this.#orbit = new OrbitControls(stage.camera);
      this.#orbit.target.copy(stage.target);
      this.#orbit.minDistance = model.view.distance * 0.3;
      this.#orbit.maxDistance = model.view.distance * 3;
      this.#orbit.update();
      this.#orbit.connect(stage.renderer.domElement);
      this.#orbit.addEventListener('change', this.#handleChange);
    } else if (!this.cameraControls && this.#orbit) {
      this.#removeOrbit();
      this.stage.setView(this.model.view);
      this.requestRender();
    }
  }

  #removeOrbit() {
    if (!this.#orbit) return;
    this.#orbit.removeEventListener('change', this.#handleChange);
    this.#orbit.disconnect();
    this.#orbit.dispose();
    this.#orbit = null;
  }
};
