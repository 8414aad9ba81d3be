import { Manifest } from '../Manifest.js';
import { CharacterView } from '../stage/CharacterView.js';

/** The models folder of the server that serves this script: the widget lives at /embed/, models at /models/. */
const DEFAULT_MANIFEST_URL = new URL('../models/manifest.json', import.meta.url).href;

const STYLE = `
:host { display: inline-block; position: relative; width: 300px; height: 300px; overflow: hidden;
  background: #7b8591; contain: strict; }
:host([hidden]) { display: none; }
.viewport { position: absolute; inset: 0; }
canvas { display: block; width: 100%; height: 100%; }
.message { position: absolute; inset: 0; margin: 0; display: flex; align-items: center; justify-content: center;
  padding: 1rem; text-align: center; font: 500 0.9rem/1.4 system-ui, sans-serif; color: #fff;
  overflow-wrap: anywhere; }
:host([data-state='error']) .message { background: #fdecea; color: #b3261e; }
.notice { position: absolute; left: 0; right: 0; bottom: 0; margin: 0; padding: 0.3rem 0.5rem;
  font: 0.8rem/1.3 system-ui, sans-serif; background: rgb(0 0 0 / 0.6); color: #fff; }
[hidden] { display: none; }
`;

/**
 * `<exprgen-character>`'s base: one character from an ExprGen server's manifest (or any glTF with morph
 * targets), drawn on the same stage as the viewer's, in a shadow root. Features (ExpressionFeature.js,
 * CameraControlsFeature.js) add attributes on top through {@link CharacterElement#onModelLoad} and
 * {@link CharacterElement#onModelUnload}.
 *
 * Attributes (each mirrored by a property of the camelCase name):
 * - `character`: a character's name in the manifest (`mira`).
 * - `manifest`: the manifest's URL; default the models of the server this script came from.
 * - `src`: a .glb's or a .vrm's URL, shown instead of a manifest character.
 *
 * Events (CustomEvents, not bubbling):
 * - `load`: `{character, parameters}` once a character is on screen.
 * - `error`: `{message}` when a character cannot be shown, or an attribute is invalid.
 *
 * The element carries `data-state`: `empty`, `loading`, `ready` or `error`. A character that cannot be
 * loaded in place of the one on screen (a `src` that is not a character, a broken VRM) leaves that one on
 * screen, with the reason as a notice.
 */
export class CharacterElement extends HTMLElement {
  /** @returns {string[]} */
  static get observedAttributes() {
    return ['character', 'manifest', 'src'];
  }

  constructor() {
    super();
    const root = this.attachShadow({ mode: 'open' });
    const style = document.createElement('style');
    style.textContent = STYLE;
    const viewport = document.createElement('div');
    viewport.className = 'viewport';
    this.#message = document.createElement('p');
    this.#message.className = 'message';
    this.#message.setAttribute('part', 'message');
    this.#notice = document.createElement('p');
    this.#notice.className = 'notice';
    this.#notice.setAttribute('role', 'status');
    this.#notice.hidden = true;
    viewport.append(this.#message, this.#notice);
    root.append(style, viewport);
    this.#view = new CharacterView(viewport);

    /**
     * Settles when the current load has ended, on screen or with an error.
     *
     * @type {Promise<boolean>}
     */
    this.loaded = Promise.resolve(false);
  }

  #message;
  #notice;
  #view;
  #reloadQueued = false;
  #request = 0;
  #shown = false;

  /**
   * The character on screen, or null.
   *
   * @type {?import('../stage/CharacterModel.js').CharacterModel}
   */
  get model() {
    return this.#view.model;
  }

  /**
   * The stage drawing the character, or null.
   *
   * @type {?import('../stage/CharacterStage.js').CharacterStage}
   */
  get stage() {
    return this.#view.stage;
  }

  /**
   * Animates the character's rig, or null.
   *
   * @type {?import('../stage/RigAnimator.js').RigAnimator}
   */
  get animator() {
    return this.#view.animator;
  }

  /** @type {string} */
  get character() {
    return this.getAttribute('character') ?? '';
  }

  set character(value) {
    this.setAttribute('character', value);
  }

  /** @type {string} */
  get manifest() {
    return this.getAttribute('manifest') ?? DEFAULT_MANIFEST_URL;
  }

  set manifest(value) {
    this.setAttribute('manifest', value);
  }

  /** @type {string} */
  get src() {
    return this.getAttribute('src') ?? '';
  }

  set src(value) {
    this.setAttribute('src', value);
  }

  /**
   * What the element shows: `empty`, `loading`, `ready` or `error`.
   *
   * @type {string}
   */
  get state() {
    return this.dataset.state;
  }

  /** Starts loading and watching the element's size. */
  connectedCallback() {
    // Not in the constructor: an element made by document.createElement may not gain attributes there.
    this.#setState('empty', '');
    this.#view.connect();
    this.#queueReload();
  }

  /** Frees the character and its WebGL context: a page may hold only about 16 contexts at once. */
  disconnectedCallback() {
    this.#release();
    this.#view.dispose();
    this.#setState('empty', '');
  }

  /**
   * @param {string} name
   * @param {?string} previous
   * @param {?string} value
   */
  attributeChangedCallback(name, previous, value) {
    if (previous !== value && this.isConnected) this.#queueReload();
  }

  /**
   * Animates to a rig.
   *
   * @param {Object<string, number>} rig - Parameter name to value in [0, 1]; missing parameters are 0.
   * @param {{duration?: number}} [options] - Seconds the animation takes (default 0.6).
   * @returns {Promise<boolean>} Resolves `true` when reached, `false` when interrupted.
   * @throws {Error} `exprgen-character: ...` before a character has loaded; `CharacterModel: ...` for an
   *   unknown parameter or a value outside [0, 1].
   */
  animateTo(rig, options) {
    if (!this.animator) throw new Error('exprgen-character: no character has loaded yet; await element.loaded');
    return this.#view.animateTo(rig, options);
  }

  /**
   * The rig on screen, every parameter, or null before a character has loaded.
   *
   * @returns {?Object<string, number>}
   */
  getRig() {
    return this.model?.getRig() ?? null;
  }

  /**
   * A picture of the character as the element shows it (rig and camera), square.
   *
   * @param {number} [size=1024] - Side in pixels (64..4096).
   * @returns {Promise<Blob>} A PNG.
   * @throws {Error} `CharacterView: ...` before a character has loaded, or for a bad size.
   */
  snapshot(size) {
    return this.#view.snapshot(size);
  }

  /** Draws a frame soon (once per animation frame however often it is asked). */
  requestRender() {
    this.#view.requestRender();
  }

  /**
   * For features: called once a character is on stage (before `load` is dispatched).
   *
   * @param {import('../stage/CharacterModel.js').CharacterModel} _model
   */
  onModelLoad(_model) {}

  /** For features: called before the character is taken off the stage. */
  onModelUnload() {}

  /**
   * For features: a message over the character that does not take it away (an invalid attribute, say);
   * dispatched as `error` too, unless it only says what is going on. An empty message hides it.
   *
   * @param {string} message
   * @param {{isError?: boolean}} [options] - `isError` (default true): dispatch the message as `error`.
   */
  showNotice(message, { isError = true } = {}) {
    this.#notice.textContent = message;
    this.#notice.hidden = message === '';
    if (message && isError) this.#dispatch('error', { message });
  }

  /** Attribute changes arrive one by one; reload once for all of those in the same task. */
  #queueReload() {
    if (this.#reloadQueued) return;
    this.#reloadQueued = true;
    queueMicrotask(() => {
      this.#reloadQueued = false;
      if (this.isConnected) this.loaded = this.#load();
    });
  }

  async #load() {
    const { src, character } = this;
    if (!src && !character) {
      this.#release();
      this.#view.release();
      this.#fail('exprgen-character: set the `character` attribute to a character\'s name (or `src` to a .glb or '
        + '.vrm URL)');
      return false;
    }
    this.#setState('loading', `Loading ${character || src}…`);
    const request = ++this.#request;
    let model;
    try {
      const url = src ? new URL(src, document.baseURI).href : await this.#characterUrl(character);
      if (request !== this.#request) return false;
      model = await this.#view.load(url);
    } catch (error) {
      if (request !== this.#request) return false;
      if (this.#shown) {
        // The character on screen stays, with the reason the new one did not come.
        this.#setState('ready', '');
        this.showNotice(`${error.message.replace(/\.$/, '')}. ${this.model.name} stays on screen.`);
      } else {
        this.#release();
        this.#view.release();
        this.#fail(error.message);
      }
      return false;
    }
    if (model === null || request !== this.#request) return false;
    // The view has just swapped characters (in the same task): the features let go of the old one.
    this.#release();
    this.#setState('ready', '');
    this.#shown = true;
    this.onModelLoad(model);
    this.#dispatch('load', { character: model.name, parameters: model.schema.parameterNames });
    return true;
  }

  async #characterUrl(name) {
    const manifest = await Manifest.load(this.manifest);
    return manifest.fileUrl(manifest.character(name));
  }

  /** The features let go of the character on screen (the view frees it). */
  #release() {
    this.showNotice('');
    if (!this.#shown) return;
    this.#shown = false;
    this.onModelUnload();
  }

  #fail(message) {
    this.#setState('error', message);
    this.#dispatch('error', { message });
  }

  #setState(state, message) {
    this.dataset.state = state;
    this.#message.textContent = message;
    this.#message.hidden = message === '';
    this.#message.setAttribute('role', state === 'error' ? 'alert' : 'status');
  }

  #dispatch(type, detail) {
    this.dispatchEvent(new CustomEvent(type, { detail }));
  }
}
