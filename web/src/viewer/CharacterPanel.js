import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { CharacterModel } from '../stage/CharacterModel.js';
import { CharacterStage } from '../stage/CharacterStage.js';
import { RigAnimator } from '../stage/RigAnimator.js';
import { KeyPoseButtons } from './KeyPoseButtons.js';
import { RigSliders } from './RigSliders.js';

/** Device pixels per CSS pixel at most: software WebGL pays for every pixel. */
const MAX_PIXEL_RATIO = 2;

/**
 * One character in the viewer: its canvas with an orbit camera, a slider per control, a button per key
 * pose and a reset button. Every way loading can fail ends in a message in the panel, never a blank
 * canvas.
 *
 * The panel's element carries `data-state` (`loading`, `ready` or `error`) for styling and for tests.
 */
export class CharacterPanel {
  /**
   * @param {{key: string, title: string, subtitle?: string, classes?: string[]}} options - `key` identifies
   *   the panel (`data-character`), `title` and `subtitle` head it, `classes` orders the key pose groups.
   */
  constructor({ key, title, subtitle = '', classes = [] }) {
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
    const note = document.createElement('p');
    note.className = 'subtitle';
    note.textContent = subtitle;
    header.append(heading, note);

    this.#viewport = document.createElement('div');
    this.#viewport.className = 'viewport';
    this.#message = document.createElement('p');
    this.#message.className = 'message';
    this.#message.setAttribute('role', 'status');
    this.#viewport.append(this.#message);

    this.#controls = document.createElement('div');
    this.#controls.className = 'panel-controls';
    this.element.append(header, this.#viewport, this.#controls);

    /**
     * The character, once loaded.
     *
     * @type {?CharacterModel}
     */
    this.model = null;

    /**
     * The stage drawing the character, once loaded.
     *
     * @type {?CharacterStage}
     */
    this.stage = null;

    /**
     * Animates key poses and reset, once loaded.
     *
     * @type {?RigAnimator}
     */
    this.animator = null;

    this.#classes = classes;
    this.#setState('loading', `Loading ${title}…`);
  }

  #viewport;
  #message;
  #controls;
  #classes;
  #orbit = null;
  #sliders = null;
  #poses = null;
  #resizeObserver = null;
  #frameRequest = 0;
  #lastFrameTime = null;
  #loadToken = 0;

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
    this.#resizeObserver = new ResizeObserver(this.#handleResize);
    this.#resizeObserver.observe(this.#viewport);
    this.#listen();
  }

  /**
   * Stops listening and takes the panel off the page; {@link CharacterPanel#connect} puts it back.
   */
  disconnect() {
    this.#resizeObserver?.disconnect();
    this.#resizeObserver = null;
    this.#unlisten();
    cancelAnimationFrame(this.#frameRequest);
    this.#frameRequest = 0;
    this.element.remove();
  }

  /**
   * Loads a character and shows it; on failure shows why.
   *
   * @param {string|ArrayBuffer} source - URL of the glTF file, or the contents of a .glb.
   * @returns {Promise<boolean>} Whether the character is on screen.
   */
  async load(source) {
    const token = ++this.#loadToken;
    let model;
    try {
      model = await CharacterModel.load(source);
    } catch (error) {
      if (token === this.#loadToken) this.showError(error.message);
      return false;
    }
    if (token !== this.#loadToken) {
      model.dispose();
      return false;
    }
    try {
      this.#show(model);
    } catch (error) {
      this.showError(error.message);
      model.dispose();
      return false;
    }
    return true;
  }

  /**
   * Replaces whatever the panel shows with a message.
   *
   * @param {string} message - What went wrong, and what to do about it where known.
   */
  showError(message) {
    this.#release();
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
  }

  /**
   * Animates to a rig.
   *
   * @param {Object<string, number>} rig - The target rig; missing parameters are 0.
   * @param {{duration?: number}} [options] - Seconds the animation takes (default: the animator's).
   * @returns {Promise<boolean>} Resolves `true` when reached, `false` when interrupted.
   */
  animateTo(rig, options) {
    const finished = this.animator.animateTo(rig, options);
    this.requestRender();
    return finished;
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
    if (this.#frameRequest === 0 && this.stage) this.#frameRequest = requestAnimationFrame(this.#frame);
  }

  /**
   * Frees the character, the WebGL context and the listeners, and removes the panel from the page.
   */
  dispose() {
    this.#loadToken += 1;
    this.disconnect();
    this.#release();
  }

  #frame = (time) => {
    this.#frameRequest = 0;
    const dt = this.#lastFrameTime === null ? 0 : (time - this.#lastFrameTime) / 1000;
    const wasAnimating = this.animator.isAnimating;
    const animating = this.animator.update(dt);
    if (wasAnimating) this.#sliders.update(this.model.getRig());
    this.stage.render();
    this.#lastFrameTime = animating ? time : null;
    if (animating) this.requestRender();
  };

  #handleResize = () => {
    if (!this.stage) return;
    const { clientWidth, clientHeight } = this.#viewport;
    if (clientWidth === 0 || clientHeight === 0) return;
    this.stage.setSize(clientWidth, clientHeight, Math.min(window.devicePixelRatio, MAX_PIXEL_RATIO));
    this.requestRender();
  };

  #handleOrbit = () => this.requestRender();

  #show(model) {
    this.#release();
    const canvas = document.createElement('canvas');
    canvas.setAttribute('aria-label', 'Character view; drag to orbit, scroll or pinch to zoom');
    const stage = new CharacterStage(canvas);
    this.model = model;
    this.stage = stage;
    stage.setModel(model);
    this.animator = new RigAnimator(model);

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
    this.#viewport.prepend(canvas);
    this.#controls.append(this.#poses.element, this.#sliders.element);
    if (this.#resizeObserver) this.#listen();
    this.#setState('ready', '');
    this.#message.setAttribute('role', 'status');
    this.#handleResize();
  }

  #listen() {
    if (!this.stage) return;
    this.#orbit.connect(this.stage.renderer.domElement);
    this.#orbit.addEventListener('change', this.#handleOrbit);
    this.#sliders.connect();
    this.#poses.connect();
  }

  #unlisten() {
    if (!this.stage) return;
    this.#orbit.removeEventListener('change', this.#handleOrbit);
    this.#orbit.disconnect();
    this.#sliders.disconnect();
    this.#poses.disconnect();
  }

  #release() {
    cancelAnimationFrame(this.#frameRequest);
    this.#frameRequest = 0;
    this.#lastFrameTime = null;
    if (!this.stage) return;
    this.#unlisten();
    this.#orbit.dispose();
    this.#sliders.dispose();
    this.#poses.dispose();
    this.animator.dispose();
    this.stage.renderer.domElement.remove();
    this.stage.dispose();
    this.model.dispose();
    this.#orbit = this.#sliders = this.#poses = this.animator = this.stage = this.model = null;
  }

  #setState(state, message) {
    this.element.dataset.state = state;
    this.#message.textContent = message;
    this.#message.hidden = message === '';
  }
}
