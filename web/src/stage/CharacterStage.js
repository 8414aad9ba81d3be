import {
  Color,
  DataTexture,
  DirectionalLight,
  HemisphereLight,
  LinearFilter,
  NeutralToneMapping,
  PerspectiveCamera,
  RGBAFormat,
  SRGBColorSpace,
  Scene,
  Vector2,
  Vector3,
  WebGLRenderer,
} from 'three';
import { FxaaFilter } from './FxaaFilter.js';
import { MorphBaker } from './MorphBaker.js';

/** Backdrop, top to bottom (sRGB): a mid-tone that reads on a white page and on a dark one. */
const BACKDROP_TOP = '#9aa5b1';
const BACKDROP_BOTTOM = '#5f6874';
const BACKDROP_STEPS = 64;

/** Renderer names of WebGL drawn on the CPU. */
const SOFTWARE_RENDERERS = /SwiftShader|llvmpipe|softpipe|Software|Basic Render|WARP/i;

/**
 * The one definition of how a character looks: renderer settings, backdrop, lights and the camera built
 * from the character's `view`. The viewer and the headless renderer both draw through this class, so a
 * network trained on rendered images sees what users see.
 */
export class CharacterStage {
  /**
   * @param {HTMLCanvasElement} canvas - The canvas to draw into; the stage owns its WebGL context.
   * @param {{antialias?: boolean}} [options] - `antialias` (default true, the viewer's look): smooth edges
   *   by {@link FxaaFilter}, one pass over the finished image, rather than multisampling, which software
   *   WebGL (the headless renderer's) pays for about three times over. Off gives jagged edges; only the
   *   renderer offers that, for data sets that need every frame per second.
   * @throws {Error} `CharacterStage: ...` when the browser cannot create a WebGL 2 context.
   */
  constructor(canvas, { antialias = true } = {}) {
    let renderer;
    try {
      // No preserveDrawingBuffer: the renderer reads pixels back in the same task as it draws.
      renderer = new WebGLRenderer({ canvas, antialias: false, alpha: false, powerPreference: 'high-performance' });
    } catch (error) {
      throw new Error(`CharacterStage: this browser cannot draw 3D (WebGL 2): ${error.message}`, { cause: error });
    }
    const gl = renderer.getContext();
    // Chromium's and Firefox's names for their software rasterizers (SwiftShader, Mesa's llvmpipe, Windows'
    // WARP), as the unmasked renderer string gives them, else as the masked one does.
    const debug = gl.getExtension('WEBGL_debug_renderer_info');
    const rendererName = String(gl.getParameter(debug ? debug.UNMASKED_RENDERER_WEBGL : gl.RENDERER));

    /**
     * Whether the browser draws WebGL on the CPU (no GPU acceleration): each pixel is then the CPU's work,
     * shared with everything else the page does.
     *
     * @type {boolean}
     */
    this.software = SOFTWARE_RENDERERS.test(rendererName);
    renderer.outputColorSpace = SRGBColorSpace;
    renderer.toneMapping = NeutralToneMapping;
    renderer.toneMappingExposure = 1;

    /**
     * The WebGL renderer.
     *
     * @type {WebGLRenderer}
     */
    this.renderer = renderer;

    /**
     * The scene: backdrop, lights and at most one character.
     *
     * @type {Scene}
     */
    this.scene = new Scene();
    this.#backdrop = createBackdrop();
    this.scene.background = this.#backdrop;
    this.#addLights();

    /**
     * The camera, placed by {@link CharacterStage#setView}.
     *
     * @type {PerspectiveCamera}
     */
    this.camera = new PerspectiveCamera(30, 1, 0.1, 100);

    this.#fxaa = antialias ? new FxaaFilter() : null;

    /**
     * The point the camera looks at (the view's target); orbit controls turn around it.
     *
     * @type {Vector3}
     */
    this.target = new Vector3();

    /**
     * The character on stage, or null.
     *
     * @type {?CharacterModel}
     */
    this.model = null;
  }

  #backdrop;
  #fxaa;
  #viewFov = 30;
  #bakers = [];

  /**
   * Puts a character on stage (replacing the previous one, which is not disposed) and frames it with its
   * view. While on stage, its morph targets are applied by {@link MorphBaker}s.
   *
   * @param {CharacterModel} model - The character.
   */
  setModel(model) {
    this.#removeModel();
    this.model = model;
    this.#bakers = model.morphMeshes.map((mesh) => new MorphBaker(mesh));
    this.scene.add(model.root);
    this.setView(model.view);
  }

  /**
   * Places the camera as the character format says: vertical field of view `fov` degrees, at
   * `target + (0, 0, distance)`, looking at `target`.
   *
   * @param {{target: number[], distance: number, fov: number}} view - The view.
   */
  setView({ target, distance, fov }) {
    this.target.fromArray(target);
    this.camera.position.set(target[0], target[1], target[2] + distance);
    this.camera.near = distance / 50;
    this.camera.far = distance * 20;
    this.camera.lookAt(this.target);
    this.#viewFov = fov;
    this.#updateProjection();
  }

  /**
   * Resizes the drawing buffer.
   *
   * @param {number} width - CSS pixels.
   * @param {number} height - CSS pixels.
   * @param {number} [pixelRatio=1] - Device pixels per CSS pixel.
   */
  setSize(width, height, pixelRatio = 1) {
    this.renderer.setPixelRatio(pixelRatio);
    this.renderer.setSize(width, height, false);
    this.#updateProjection();
  }

  /**
   * Draws the scene.
   */
  render() {
    for (const baker of this.#bakers) baker.update();
    this.renderer.render(this.scene, this.camera);
    this.#fxaa?.apply(this.renderer);
  }

  /**
   * Copies the pixels of the last frame; call it in the same task as {@link CharacterStage#render}, before
   * the browser presents (and clears) the drawing buffer.
   *
   * @param {Uint8Array} into - Receives RGBA rows, bottom row first, `width * height * 4` bytes.
   * @param {number} [offset=0] - Byte offset in `into`.
   */
  readPixels(into, offset = 0) {
    const gl = this.renderer.getContext();
    const { drawingBufferWidth: width, drawingBufferHeight: height } = gl;
    gl.readPixels(0, 0, width, height, gl.RGBA, gl.UNSIGNED_BYTE, into, offset);
  }

  /**
   * Frees the WebGL context and the stage's own resources. The character on stage is not disposed.
   */
  dispose() {
    this.#removeModel();
    this.#backdrop.dispose();
    this.#fxaa?.dispose();
    this.renderer.dispose();
    // Browsers cap live WebGL contexts (about 16); give this one back now rather than at garbage collection.
    this.renderer.forceContextLoss();
  }

  #removeModel() {
    if (!this.model) return;
    for (const baker of this.#bakers) baker.dispose();
    this.#bakers = [];
    this.scene.remove(this.model.root);
    this.model = null;
  }

  #addLights() {
    // Sky/ground fill so no side of the face goes black, a warm key from the upper left, a cool fill from
    // the right and a rim from behind that separates the silhouette from the backdrop.
    const fill = new HemisphereLight('#f4f6ff', '#5b5048', 1.1);
    const key = new DirectionalLight('#fff3e6', 2.2);
    key.position.set(-3, 4, 5);
    const side = new DirectionalLight('#dfe8ff', 0.7);
    side.position.set(5, 1, 3);
    const rim = new DirectionalLight('#ffffff', 1.2);
    rim.position.set(1, 3, -6);
    this.scene.add(fill, key, side, rim);
  }

  #updateProjection() {
    const { width, height } = this.renderer.getDrawingBufferSize(new Vector2());
    const aspect = width > 0 && height > 0 ? width / height : 1;
    this.camera.aspect = aspect;
    // The view is made for a square image; a portrait canvas widens the vertical field of view so the
    // square's width still fits.
    const halfFov = (this.#viewFov / 2) * (Math.PI / 180);
    this.camera.fov = aspect >= 1 ? this.#viewFov : (2 * Math.atan(Math.tan(halfFov) / aspect) * 180) / Math.PI;
    this.camera.updateProjectionMatrix();
  }
}

function createBackdrop() {
  // Mixed in sRGB, as the texture stores them; Color keeps linear values, so ask for sRGB explicitly.
  const top = new Color(BACKDROP_TOP).getRGB({}, SRGBColorSpace);
  const bottom = new Color(BACKDROP_BOTTOM).getRGB({}, SRGBColorSpace);
  const data = new Uint8Array(BACKDROP_STEPS * 4);
  for (let row = 0; row < BACKDROP_STEPS; row += 1) {
    // Row 0 is the bottom of the texture.
    const t = row / (BACKDROP_STEPS - 1);
    const mix = (channel) => Math.round((bottom[channel] + (top[channel] - bottom[channel]) * t) * 255);
    data.set([mix('r'), mix('g'), mix('b'), 255], row * 4);
  }
  const texture = new DataTexture(data, 1, BACKDROP_STEPS, RGBAFormat);
  texture.colorSpace = SRGBColorSpace;
  texture.magFilter = LinearFilter;
  texture.minFilter = LinearFilter;
  texture.needsUpdate = true;
  return texture;
}
