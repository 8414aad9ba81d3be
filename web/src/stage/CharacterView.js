import { Vector2 } from 'three';

import { CharacterModel } from './CharacterModel.js';
import { CharacterStage } from './CharacterStage.js';
import { RigAnimator } from './RigAnimator.js';

/** Device pixels per CSS pixel at most: software WebGL pays for every pixel. */
const MAX_PIXEL_RATIO = 2;

/**
 * The share of the pixel ratio a moving character is drawn at where WebGL is software (CharacterStage#software):
 * a quarter of the pixels, so that characters following the camera leave the CPU to the face networks; the
 * frame it comes to rest on is drawn whole. 0.7 (half the pixels) was barely faster than 1 (docs/face-pipeline.md).
 */
const MOVING_PIXEL_SCALE = 0.5;

/**
 * One character drawn live into an element: loading (a later load supersedes an earlier one still under
 * way), its canvas sized to the element, the stage, the rig animator and the frame loop, which draws only
 * while something changes. Without GPU acceleration, frames in motion are drawn at a lower resolution
 * (MOVING_PIXEL_SCALE) and the still frame at the full one. The viewer's panels and the embeddable widget
 * both show characters through it.
 *
 * ```js
 * const view = new CharacterView(viewport);
 * view.connect();
 * await view.load('/models/characters/mira.glb');
 * view.animateTo(rig);
 * view.dispose();
 * ```
 */
export class CharacterView {
  /**
   * @param {HTMLElement} viewport - The element the canvas fills (prepended into it) and whose size it takes.
   * @param {{onFrame?: function(boolean): void}} [options] - `onFrame(wasAnimating)` runs in each frame after
   *   the animator's step and before the drawing (a panel updates its sliders there).
   */
  constructor(viewport, { onFrame = () => {} } = {}) {
    /**
     * The character on screen, or null.
     *
     * @type {?CharacterModel}
     */
    this.model = null;

    /**
     * The stage drawing it, or null.
     *
     * @type {?CharacterStage}
     */
    this.stage = null;

    /**
     * Animates its rig, or null.
     *
     * @type {?RigAnimator}
     */
    this.animator = null;

    this.#viewport = viewport;
    this.#onFrame = onFrame;
  }

  #viewport;
  #onFrame;
  #loadToken = 0;
  #resizeObserver = null;
  #frameRequest = 0;
  #lastFrameTime = null;
  #cssSize = null;
  #moving = false;

  /**
   * Starts following the viewport's size.
   */
  connect() {
    if (this.#resizeObserver) return;
    this.#resizeObserver = new ResizeObserver(this.#handleResize);
    this.#resizeObserver.observe(this.#viewport);
  }

  /**
   * Stops following the viewport's size and drawing; the character stays loaded.
   */
  disconnect() {
    this.#resizeObserver?.disconnect();
    this.#resizeObserver = null;
    this.#cancelFrame();
  }

  /**
   * Loads a character and shows it in place of the one on screen.
   *
   * @param {string|ArrayBuffer|CharacterModel} source - URL of a .glb/.gltf/.vrm, the contents of one, or a
   *   character already loaded (the view takes it over).
   * @returns {Promise<?CharacterModel>} The character on screen; null when a later load (or release())
   *   superseded this one.
   * @throws {Error} `CharacterModel: ...` when it cannot be loaded (what was on screen stays),
   *   `CharacterStage: ...` when it cannot be drawn.
   */
  async load(source) {
    const token = ++this.#loadToken;
    const model = source instanceof CharacterModel ? source : await CharacterModel.load(source);
    if (token !== this.#loadToken) {
      model.dispose();
      return null;
    }
    this.#release();
    let stage;
    const canvas = document.createElement('canvas');
    try {
      stage = new CharacterStage(canvas);
    } catch (error) {
      model.dispose();
      throw error;
    }
    stage.setModel(model);
    this.model = model;
    this.stage = stage;
    this.animator = new RigAnimator(model);
    this.#viewport.prepend(canvas);
    this.#handleResize();
    return model;
  }

  /**
   * Animates to a rig.
   *
   * @param {Object<string, number>} rig - The target rig; missing parameters are 0.
   * @param {{duration?: number}} [options] - Seconds the animation takes (default: the animator's).
   * @returns {Promise<boolean>} Resolves `true` when reached, `false` when interrupted.
   * @throws {Error} `CharacterModel: ...` for a rig the character does not have.
   */
  animateTo(rig, options) {
    const finished = this.animator.animateTo(rig, options);
    this.requestRender();
    return finished;
  }

  /**
   * Draws a frame soon (once per animation frame however often it is asked).
   */
  requestRender() {
    if (this.#frameRequest === 0 && this.stage) this.#frameRequest = requestAnimationFrame(this.#frame);
  }

  /**
   * A picture of what the view shows (the rig and the camera as they are), square and larger than the
   * screen's: drawn once at `size` on the view's own canvas, copied, and the canvas put back in the same
   * task, so the page never shows the resized frame.
   *
   * @param {number} [size=1024] - Width and height in pixels (64..4096).
   * @returns {Promise<Blob>} A PNG.
   * @throws {Error} `CharacterView: ...` with no character on screen, for a bad size, or when the browser
   *   cannot encode the picture.
   */
  async snapshot(size = 1024) {
    if (!this.stage) throw new Error('CharacterView: no character on screen to take a picture of');
    if (!Number.isInteger(size) || size < 64 || size > 4096) {
      throw new Error(`CharacterView: a picture's size is a whole number of pixels in 64..4096, not ${size}`);
    }
    const { stage } = this;
    const { renderer } = stage;
    const pixelRatio = renderer.getPixelRatio();
    const shown = renderer.getSize(new Vector2());
    stage.setSize(size, size, 1);
    stage.render();
    // toBlob copies the canvas now: the drawing buffer is still this frame's within the task.
    const encoded = new Promise((resolve) => renderer.domElement.toBlob(resolve, 'image/png'));
    stage.setSize(shown.x, shown.y, pixelRatio);
    stage.render();
    const blob = await encoded;
    if (!blob) throw new Error('CharacterView: the browser could not encode the picture');
    return blob;
  }

  /**
   * Frees the character, its canvas and WebGL context, and cancels a load under way.
   */
  release() {
    this.#loadToken += 1;
    this.#release();
  }

  /**
   * Like {@link CharacterView#disconnect} and {@link CharacterView#release} together.
   */
  dispose() {
    this.disconnect();
    this.release();
  }

  #frame = (time) => {
    this.#frameRequest = 0;
    const dt = this.#lastFrameTime === null ? 0 : (time - this.#lastFrameTime) / 1000;
    const wasAnimating = this.animator.isAnimating;
    const animating = this.animator.update(dt);
    this.#onFrame(wasAnimating);
    const moving = animating && this.stage.software;
    if (moving !== this.#moving) {
      this.#moving = moving;
      this.#applySize();
    }
    this.stage.render();
    this.#lastFrameTime = animating ? time : null;
    if (animating) this.requestRender();
  };

  #handleResize = () => {
    if (!this.stage) return;
    const { clientWidth, clientHeight } = this.#viewport;
    if (clientWidth === 0 || clientHeight === 0) return;
    this.#cssSize = [clientWidth, clientHeight];
    this.#applySize();
    this.requestRender();
  };

  #applySize() {
    if (!this.#cssSize) return;
    const ratio = Math.min(window.devicePixelRatio, MAX_PIXEL_RATIO) * (this.#moving ? MOVING_PIXEL_SCALE : 1);
    this.stage.setSize(...this.#cssSize, ratio);
  }

  #cancelFrame() {
    cancelAnimationFrame(this.#frameRequest);
    this.#frameRequest = 0;
    this.#lastFrameTime = null;
  }

  #release() {
    this.#cancelFrame();
    if (!this.stage) return;
    this.animator.dispose();
    this.stage.renderer.domElement.remove();
    this.stage.dispose();
    this.model.dispose();
    this.model = this.stage = this.animator = null;
    this.#moving = false;
  }
}
