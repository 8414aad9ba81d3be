import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { CharacterView } from '../stage/CharacterView.js';
import { mostLikely } from '../transfer/mostLikely.js';
import { KeyPoseButtons } from './KeyPoseButtons.js';
import { RigSliders } from './RigSliders.js';

/** Side in pixels of the picture "Save picture" makes: sharper than the panel, small enough to share. */
const PICTURE_SIZE = 1024;

const SAVE = 'Save picture';

/**
 * One character in the viewer: its canvas with an orbit camera, a slider per control, a button per key
 * pose, a reset button and a button that saves a picture of what the panel shows. Every way loading can fail ends in a message in the panel, never a blank
 * canvas.
 *
 * The panel's element carries `data-state` (`loading`, `ready` or `error`) for styling and for tests.
 */
export class CharacterPanel {
  /**
   * @param {{key: string, title: string, subtitle?: string, classes?: string[],
   *   onRigChange?: function(CharacterPanel): void}} options - `key` identifies the panel
   *   (`data-character`), `title` and `subtitle` head it, `classes` orders the key pose groups;
   *   `onRigChange` is called when the user moves a slider and when an animation reaches its pose.
   */
  constructor({ key, title, subtitle = '', classes = [], onRigChange = () => {} }) {
    /**
     * The panel's root element.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('section');
    this.element.className = 'character-panel';
    this.element.dataset.character = key;
    this.element.setAttribute('aria-label', title);

    const header = document.createElement('header');
    const heading = document.createElement('h2');
    heading.textContent = title;
    this.#subtitle = document.createElement('p');
    this.#subtitle.className = 'subtitle';
    this.#subtitle.textContent = subtitle;
    header.append(heading, this.#subtitle);

    this.#viewport = document.createElement('div');
    this.#viewport.className = 'viewport';
    this.#message = document.createElement('p');
    this.#message.className = 'message';
    this.#message.setAttribute('role', 'status');
    this.#viewport.append(this.#message);

    this.#reading = document.createElement('p');
    this.#reading.className = 'reading';
    this.#reading.setAttribute('aria-live', 'polite');
    this.#reading.hidden = true;

    this.#controls = document.createElement('div');
    this.#controls.className = 'panel-controls';
    this.#saveButton = document.createElement('button');
    this.#saveButton.type = 'button';
    this.#saveButton.className = 'save-picture';
    this.#saveButton.textContent = SAVE;
    this.#saveButton.title = `A ${PICTURE_SIZE}x${PICTURE_SIZE} PNG of the character as shown`;
    this.#saveButton.hidden = true;
    this.#key = key;
    this.element.append(header, this.#viewport, this.#reading, this.#saveButton, this.#controls);

    this.#onRigChange = onRigChange;
    this.#view = new CharacterView(this.#viewport, {
      // A key pose or reset moves the rig; the sliders follow it frame by frame.
      onFrame: (wasAnimating) => {
        if (!wasAnimating) return;
        this.#sliders.update(this.model.getRig());
        if (!this.animator.isAnimating) this.#onRigChange(this);
      },
    });

    this.#classes = classes;
    this.#setState('loading', `Loading ${title}…`);
  }

  #viewport;
  #saveButton;
  #key;
  #message;
  #reading;
  #subtitle;
  #onRigChange;
  #controls;
  #classes;
  #view;
  #connected = false;
  #orbit = null;
  #sliders = null;
  #poses = null;

  /**
   * The line under the panel's title: what the character is, and what drives it.
   *
   * @type {string}
   */
  get subtitle() {
    return this.#subtitle.textContent;
  }

  set subtitle(text) {
    this.#subtitle.textContent = text;
  }

  /**
   * The character, once loaded.
   *
   * @type {?import('../stage/CharacterModel.js').CharacterModel}
   */
  get model() {
    return this.#view.model;
  }

  /**
   * The stage drawing the character, once loaded.
   *
   * @type {?import('../stage/CharacterStage.js').CharacterStage}
   */
  get stage() {
    return this.#view.stage;
  }

  /**
   * Animates key poses and reset, once loaded.
   *
   * @type {?import('../stage/RigAnimator.js').RigAnimator}
   */
  get animator() {
    return this.#view.animator;
  }

  /**
   * What the panel shows: `loading`, `ready` (the character) or `error` (a message).
   *
   * @type {string}
   */
  get state() {
    return this.element.dataset.state;
  }

  /**
   * Puts the panel on the page and starts listening (resize, orbit, sliders, buttons).
   *
   * @param {HTMLElement} container - Where the panel goes.
   */
  connect(container) {
    container.append(this.element);
    this.#connected = true;
    this.#view.connect();
    this.#listen();
  }

  /**
   * Stops listening and takes the panel off the page; {@link CharacterPanel#connect} puts it back.
   */
  disconnect() {
    this.#connected = false;
    this.#view.disconnect();
    this.#unlisten();
    this.element.remove();
  }

  /**
   * Loads a character and shows it; on failure shows why.
   *
   * @param {string|ArrayBuffer|import('../stage/CharacterModel.js').CharacterModel} source - URL of the glTF
   *   file, the contents of a .glb, or a character already loaded.
   * @returns {Promise<boolean>} Whether the character is on screen.
   */
  async load(source) {
    let model;
    try {
      model = await this.#view.load(source);
      // The view has just swapped characters (in the same task): the old one's controls go with it.
      if (model) {
        this.#releaseControls();
        this.showReading(null);
        this.#showControls(model);
      }
    } catch (error) {
      this.showError(error.message);
      return false;
    }
    return model !== null;
  }

  /**
   * Replaces whatever the panel shows with a message.
   *
   * @param {string} message - What went wrong, and what to do about it where known.
   */
  showError(message) {
    this.#releaseControls();
    this.#view.release();
    this.showReading(null);
    this.#setState('error', message);
    this.#message.setAttribute('role', 'alert');
  }

  /**
   * Moves one parameter, stopping any animation.
   *
   * @param {string} name - The parameter.
   * @param {number} value - Its value in [0, 1].
   */
  setParameter(name, value) {
    this.animator.stop();
    this.model.setRig({ ...this.model.getRig(), [name]: value });
    this.#sliders.update(this.model.getRig());
    this.requestRender();
    this.#onRigChange(this);
  }

  /**
   * Shows how the rig on screen reads (the SCNN's most likely expression and its probability), or nothing.
   *
   * @param {?{expression: Object<string, number>}} perception - A reading, or null to hide it.
   */
  showReading(perception) {
    this.#reading.hidden = perception === null;
    if (perception === null) return;
    const [name, probability] = mostLikely(perception.expression);
    this.#reading.dataset.expression = name;
    this.#reading.dataset.probability = String(probability);
    this.#reading.textContent = `Reads as ${name} (${Math.round(probability * 100)}%)`;
  }

  /**
   * Animates to a rig.
   *
   * @param {Object<string, number>} rig - The target rig; missing parameters are 0.
   * @param {{duration?: number}} [options] - Seconds the animation takes (default: the animator's).
   * @returns {Promise<boolean>} Resolves `true` when reached, `false` when interrupted.
   */
  animateTo(rig, options) {
    return this.#view.animateTo(rig, options);
  }

  /**
   * Animates back to the rest pose and puts the camera back to the character's view.
   *
   * @returns {Promise<boolean>} Resolves like {@link CharacterPanel#animateTo}.
   */
  reset() {
    this.stage.setView(this.model.view);
    this.#orbit.target.copy(this.stage.target);
    this.#orbit.update();
    return this.animateTo({});
  }

  /**
   * Draws a frame soon (once per animation frame however often it is asked).
   */
  requestRender() {
    this.#view.requestRender();
  }

  /**
   * A picture of the character as the panel shows it (rig and camera), square.
   *
   * @param {number} [size] - Side in pixels (default 1024).
   * @returns {Promise<Blob>} A PNG.
   * @throws {Error} `CharacterView: ...` before the character has loaded.
   */
  snapshot(size = PICTURE_SIZE) {
    return this.#view.snapshot(size);
  }

  #handleSave = async () => {
    let picture;
    try {
      picture = await this.snapshot();
    } catch (error) {
      this.#saveButton.textContent = `Could not save the picture: ${error.message}`;
      return;
    }
    this.#saveButton.textContent = SAVE;
    const link = document.createElement('a');
    link.href = URL.createObjectURL(picture);
    link.download = `exprgen-${this.#key}.png`;
    link.click();
    // The download has its own copy once it starts.
    setTimeout(() => URL.revokeObjectURL(link.href), 60_000);
  };

  /**
   * Frees the character, the WebGL context and the listeners, and removes the panel from the page.
   */
  dispose() {
    this.disconnect();
    this.#releaseControls();
    this.#view.dispose();
  }

  #handleOrbit = () => this.requestRender();

  /** The orbit camera, sliders and key pose buttons of the character the view shows. */
  #showControls(model) {
    const { stage } = this;
    this.#orbit = new OrbitControls(stage.camera);
    this.#orbit.target.copy(stage.target);
    this.#orbit.minDistance = model.view.distance * 0.3;
    this.#orbit.maxDistance = model.view.distance * 3;
    this.#orbit.update();

    this.#sliders = new RigSliders(model.parameters, (name, value) => this.setParameter(name, value));
    this.#poses = new KeyPoseButtons(model.keyPoses, this.#classes, {
      onPose: (pose) => this.animateTo(pose.rig),
      onReset: () => this.reset(),
    });
    this.#controls.append(this.#poses.element, this.#sliders.element);
    this.#saveButton.hidden = false;
    if (this.#connected) this.#listen();
    this.#setState('ready', '');
    this.#message.setAttribute('role', 'status');
  }

  #listen() {
    if (!this.#orbit) return;
    this.#orbit.connect(this.stage.renderer.domElement);
    this.#orbit.addEventListener('change', this.#handleOrbit);
    this.#sliders.connect();
    this.#poses.connect();
    this.#saveButton.addEventListener('click', this.#handleSave);
  }

  #unlisten() {
    if (!this.#orbit) return;
    this.#orbit.removeEventListener('change', this.#handleOrbit);
    this.#orbit.disconnect();
    this.#sliders.disconnect();
    this.#poses.disconnect();
    this.#saveButton.removeEventListener('click', this.#handleSave);
  }

  #releaseControls() {
    if (!this.#orbit) return;
    this.#unlisten();
    this.#orbit.dispose();
    this.#sliders.dispose();
    this.#poses.dispose();
    this.#saveButton.hidden = true;
    this.#orbit = this.#sliders = this.#poses = null;
  }

  #setState(state, message) {
    this.element.dataset.state = state;
    this.#message.textContent = message;
    this.#message.hidden = message === '';
  }
}
