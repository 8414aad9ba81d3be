import { FaceFollower } from '../face/FaceFollower.js';
import { FrameLoop } from '../face/FrameLoop.js';
import { Manifest } from '../Manifest.js';
import { ArkitRig } from '../rigs/ArkitRig.js';
import { PoseMap } from '../rigs/PoseMap.js';
import { VrmRig } from '../rigs/VrmRig.js';

const STYLE = `
.face-inputs { position: absolute; top: 0.4rem; right: 0.4rem; display: flex; gap: 0.3rem; }
.face-inputs > * { padding: 0.25rem 0.6rem; border: 0; border-radius: 1rem; font: 500 0.8rem/1.3 system-ui,
  sans-serif; background: rgb(0 0 0 / 0.6); color: #fff; cursor: pointer; }
.face-inputs > :focus-within, .face-inputs > :focus-visible { outline: 2px solid #fff; }
.face-inputs [aria-busy='true'] { opacity: 0.7; cursor: progress; }
.face-inputs input { position: absolute; width: 1px; height: 1px; opacity: 0; }
`;

const PICK = 'Your face';
const READING = 'Reading…';
const CAMERA_START = 'Camera';
const CAMERA_STOP = 'Stop camera';
const KEEPS = 'The character keeps its expression.';

/**
 * @typedef {Object} FaceTransferDetail
 * @property {Object<string, number>} expression - Class to probability: the HCNN's reading of the face.
 * @property {{box: number[], score: number, count: number}} face - The largest face: its box in the picture's
 *   pixels, the detector's score and how many faces the picture has.
 * @property {Object<string, number>} rig - The rig the character animates to; for the camera, smoothed over its
 *   frames (RigSmoother).
 * @property {string} source - `photo` or `camera`.
 */

/**
 * Faces for `<exprgen-character>` (mixed onto CharacterElement): the character takes the expression of the
 * largest face in a picture or, live, in the visitor's camera, read in the visitor's browser
 * (onnxruntime-web), so neither picture nor video leaves the device.
 * - `photo`: a picture's URL (the page's own, or served with CORS); the character follows it once loaded and
 *   at each new value.
 * - `photo-input` (boolean, property `photoInput`): a "Your face" button over the character that opens a
 *   picture of the visitor's; a picture dropped on the character is read too.
 * - `camera-input` (boolean, property `cameraInput`): a "Camera" button that starts and stops the camera.
 * - `expressiveness` (a number from 0 to 2, default 1): how strongly the character shows the face's
 *   expression; a value out of range is refused at the next picture, with its notice.
 * - `pose-map` (property `poseMap`): with `src`, the URL of a pose map saved in the viewer (PoseMap) for that
 *   glTF's rig, which faces then drive through the primary's rig. A glTF whose morph targets carry ARKit's
 *   blendshape names needs none (ArkitRig), nor does a VRM avatar (`src="avatar.vrm"`, VRM 1.0 or 0.x: its
 *   expression presets, VrmRig).
 * - `showPhoto(source)`, `startCamera()`, `stopCamera()`: the same from the page's code.
 *
 * Each picture or camera frame read dispatches `transfer` (a CustomEvent whose `detail` is a
 * {@link FaceTransferDetail}). A picture without a face, one that cannot be read, a camera that cannot be
 * used, or a character the networks do not drive (a `src` glTF with neither ARKit's names, VRM's presets nor
 * a `pose-map`, or a map that is not for it) gets a notice and an `error` event, and the character keeps its
 * expression; a frame without a face gets a notice only. The networks load at the first
 * picture or frame (about 20 MB: WebAssembly and models), once per page.
 *
 * @param {typeof import('./CharacterElement.js').CharacterElement} Base
 */
export const FaceFeature = (Base) => class extends Base {
  /** @returns {string[]} */
  static get observedAttributes() {
    return [...super.observedAttributes, 'photo', 'photo-input', 'camera-input', 'expressiveness', 'pose-map'];
  }

  constructor() {
    super();
    const style = document.createElement('style');
    style.textContent = STYLE;
    this.#picker = document.createElement('label');
    this.#picker.className = 'photo-input';
    this.#picker.setAttribute('part', 'photo-input');
    this.#pickerText = document.createElement('span');
    this.#pickerText.textContent = PICK;
    this.#input = document.createElement('input');
    this.#input.type = 'file';
    this.#input.accept = 'image/*';
    this.#picker.append(this.#pickerText, this.#input);
    this.#cameraButton = document.createElement('button');
    this.#cameraButton.type = 'button';
    this.#cameraButton.className = 'camera-input';
    this.#cameraButton.setAttribute('part', 'camera-input');
    this.#cameraButton.textContent = CAMERA_START;
    const inputs = document.createElement('div');
    inputs.className = 'face-inputs';
    inputs.append(this.#picker, this.#cameraButton);
    this.#picker.hidden = true;
    this.#cameraButton.hidden = true;
    this.shadowRoot.append(style, inputs);
  }

  #picker;
  #pickerText;
  #input;
  #cameraButton;
  #follower = new FaceFollower({ networks: () => this.#networks(), expressiveness: (photos) => this.#expressivenessFor(photos) });
  /** Counts the calls that show busy buttons: only the latest call's end clears them. */
  #calls = 0;
  #listening = false;
  /** The `src` character's ARKit binding, when its morph targets have ARKit's names. */
  #arkit = null;
  /** The `pose-map` being loaded for the character on screen: `{url, model, map}` (map: a promise). */
  #poseMapLoad = null;
  /** What drives the `src` character from the primary's rig at the latest picture or camera start. */
  #driver = null;

  /** @type {string} */
  get photo() {
    return this.getAttribute('photo') ?? '';
  }

  set photo(value) {
    this.setAttribute('photo', value);
  }

  /** @type {boolean} */
  get photoInput() {
    return this.hasAttribute('photo-input');
  }

  set photoInput(value) {
    this.toggleAttribute('photo-input', Boolean(value));
  }

  /**
   * How strongly the character shows the face's expression: 1 (the default) the trained strength, 0.5 half
   * as strong, 2 twice (clipped to the rig's range). Read at each picture or frame.
   *
   * @type {number}
   */
  get expressiveness() {
    const value = this.getAttribute('expressiveness');
    return value === null || value.trim() === '' ? 1 : Number(value);
  }

  set expressiveness(value) {
    this.setAttribute('expressiveness', String(value));
  }

  /** @type {string} */
  get poseMap() {
    return this.getAttribute('pose-map') ?? '';
  }

  set poseMap(value) {
    this.setAttribute('pose-map', value);
  }

  /** @type {boolean} */
  get cameraInput() {
    return this.hasAttribute('camera-input');
  }

  set cameraInput(value) {
    this.toggleAttribute('camera-input', Boolean(value));
  }

  /**
   * Whether the camera runs.
   *
   * @type {boolean}
   */
  get cameraActive() {
    return this.#follower.live === 'camera';
  }

  /**
   * The character takes the expression of the largest face in a picture; stops the camera, and a later
   * picture supersedes one still being read.
   *
   * @param {string|Blob|HTMLImageElement|HTMLVideoElement|HTMLCanvasElement|ImageBitmap} source - A URL
   *   (resolved against the page's), a file, or something drawable.
   * @returns {Promise<?FaceTransferDetail>} What the character shows; null when the picture has no face
   *   (the notice says so) or a later picture superseded it.
   * @throws {Error} `exprgen-character: ...` when the picture cannot be read, the networks cannot be loaded,
   *   or the character is not one the networks drive; the notice shows the same message.
   */
  async showPhoto(source) {
    this.stopCamera();
    const call = ++this.#calls;
    const name = typeof source === 'string' ? source : source?.name || 'the picture';
    this.#setBusy(true);
    try {
      const driver = await this.#driverOf(this.#drivenModel());
      if (call !== this.#calls) return null;
      this.#driver = driver;
      const reading = await this.#follower.detect(typeof source === 'string' ? fetchPicture(source) : source);
      if (reading === null) return null;
      if (!reading.face) {
        this.showNotice(`No face found in ${name}. Use a photo of a face seen from the front and well lit; ${
          KEEPS.toLowerCase()}`);
        return null;
      }
      return this.#follow(reading);
    } catch (error) {
      throw this.#fail(error, `could not read ${name}`);
    } finally {
      if (call === this.#calls) this.#setBusy(false);
    }
  }

  /**
   * Starts the camera: its frames are read one after another (a frame arriving while one is read is
   * skipped), the character following each, until stopCamera(), showPhoto(), a change of character, or the
   * element leaving the page.
   *
   * @returns {Promise<boolean>} Whether the camera runs (false: a later call superseded this one).
   * @throws {Error} `exprgen-character: ...` when the camera cannot be used (saying what to do), the networks
   *   cannot be loaded, or the character is not one the networks drive; the notice shows the same message.
   */
  async startCamera() {
    this.stopCamera();
    const call = ++this.#calls;
    this.#cameraButton.setAttribute('aria-busy', 'true');
    let runs;
    try {
      const driver = await this.#driverOf(this.#drivenModel());
      if (call !== this.#calls) return false;
      this.#driver = driver;
      runs = await this.#follower.startCamera();
    } catch (error) {
      throw this.#fail(error, 'could not use the camera');
    } finally {
      if (call === this.#calls) this.#cameraButton.removeAttribute('aria-busy');
    }
    if (!runs) return false;
    this.#cameraButton.textContent = CAMERA_STOP;
    this.showNotice('Looking for a face…', { isError: false });
    return true;
  }

  /** Stops the camera, if it runs (its light goes off); the character keeps the last expression. */
  stopCamera() {
    if (this.#follower.live !== 'camera') return;
    this.#follower.stop();
    this.#calls += 1;
    this.#cameraButton.textContent = CAMERA_START;
    this.showNotice('');
  }

  /** Listens to the buttons and to drops while on the page. */
  connectedCallback() {
    super.connectedCallback();
    this.#listen(true);
  }

  disconnectedCallback() {
    this.#listen(false);
    this.stopCamera();
    this.#follower.stop();
    this.#calls += 1;
    this.#setBusy(false);
    super.disconnectedCallback();
  }

  /**
   * @param {string} name
   * @param {?string} previous
   * @param {?string} value
   */
  attributeChangedCallback(name, previous, value) {
    if (name === 'photo') {
      if (previous !== value && this.model && value) this.#showPhotoAttribute();
      return;
    }
    if (name === 'pose-map') {
      this.#poseMapLoad = null;
      if (previous !== value && this.model && this.photo) this.#showPhotoAttribute();
      return;
    }
    if (name === 'expressiveness') {
      // Shown from the next picture or frame on; a picture already shown is read again at the new strength.
      if (previous !== value && this.model && this.photo) this.#showPhotoAttribute();
      return;
    }
    if (name === 'photo-input' || name === 'camera-input') {
      this.#picker.hidden = !this.photoInput;
      this.#cameraButton.hidden = !this.cameraInput;
      if (!this.cameraInput) this.stopCamera();
      return;
    }
    super.attributeChangedCallback(name, previous, value);
  }

  /** @param {import('../stage/CharacterModel.js').CharacterModel} model */
  onModelLoad(model) {
    this.#arkit = this.src && !model.vrm ? ArkitRig.bind(model.parameters.map((parameter) => parameter.name)) : null;
    super.onModelLoad(model);
    if (this.photo) this.#showPhotoAttribute();
  }

  onModelUnload() {
    this.#poseMapLoad = null;
    this.#driver = null;
    this.stopCamera();
    this.#follower.stop();  // a picture still being read was for the character that goes
    super.onModelUnload();
  }

  /** The character on screen. */
  #drivenModel() {
    const { model } = this;
    if (!model) throw new Error('exprgen-character: no character has loaded yet; await element.loaded');
    return model;
  }

  /**
   * What turns the primary's rig into the rig of a `src` character (its `pose-map`, else its ARKit names);
   * null for a manifest character, which the networks drive themselves.
   */
  async #driverOf(model) {
    if (!this.src) return null;
    if (this.poseMap) return this.#poseMapOf(model);
    if (model.vrm) {
      const { primary } = await Manifest.load(this.manifest);
      const vrm = primary?.name === VrmRig.PRIMARY
        ? VrmRig.bind(model.parameters.map((parameter) => parameter.name), primary) : null;
      if (vrm) return vrm;
    }
    if (this.#arkit) return this.#arkit;
    throw new Error('exprgen-character: faces drive the characters of the manifest, a glTF whose morph targets '
      + 'carry ARKit\'s blendshape names, a VRM avatar with VRM\'s expression presets, or a glTF given a '
      + '`pose-map`; this `src` has none of these (pose it in the viewer and save its map, or set `character`)');
  }

  /** The `pose-map` attribute's map for `model`, fetched once per URL and character. */
  #poseMapOf(model) {
    const url = this.poseMap;
    if (this.#poseMapLoad?.url !== url || this.#poseMapLoad.model !== model) {
      const map = loadPoseMap(url, this.manifest, model.schema.parameterNames);
      this.#poseMapLoad = { url, model, map };
      map.catch(() => {
        if (this.#poseMapLoad?.map === map) this.#poseMapLoad = null;  // asked for again at the next picture
      });
    }
    return this.#poseMapLoad.map;
  }

  /** The `expressiveness` attribute, checked against the networks' range. */
  #expressivenessFor(photos) {
    const value = this.expressiveness;
    const [low, high] = photos.expressivenessRange;
    if (!(Number.isFinite(value) && value >= low && value <= high)) {
      throw new Error(`exprgen-character: expressiveness must be a number from ${low} to ${high} (1 is the trained `
        + `strength), not ${JSON.stringify(this.getAttribute('expressiveness'))}`);
    }
    return value;
  }

  /** The face and transfer networks, in a module of their own that is imported at the first picture. */
  async #networks() {
    const { loadPhotoTransfer } = await import('./loadPhotoTransfer.js');
    return loadPhotoTransfer(this.manifest);
  }

  /** Animates to the reading's rig for the character on screen, and dispatches it. */
  #follow(reading) {
    const { name } = this.model;
    const driver = this.#driver;
    const primaryRig = driver && reading.rigs[driver.primary];
    const rig = driver ? primaryRig && driver.rigFromPrimary(primaryRig) : reading.rigs[name];
    if (!rig) {
      throw new Error(`exprgen-character: the networks drive ${Object.keys(reading.rigs).join(', ')}, not ${name}`);
    }
    const { expression, source, face: { box, score, count } } = reading;
    this.showNotice('');
    this.animateTo(rig, source === 'camera' ? { duration: FrameLoop.FOLLOW_SECONDS } : undefined);
    const detail = { expression, face: { box, score, count }, rig, source };
    this.dispatchEvent(new CustomEvent('transfer', { detail }));
    return detail;
  }

  /** The error to throw, its message prefixed; shown as the notice (and `error`). The follower throws only
   * for the latest call, so none of them is stale. */
  #fail(error, doing) {
    const prefix = 'exprgen-character: ';
    const message = error.message.startsWith(prefix) ? error.message : `${prefix}${doing}: ${error.message}`;
    this.showNotice(`${message.replace(/\.$/, '')}. ${KEEPS}`);
    return new Error(message, { cause: error });
  }

  #handleReading = ({ detail: reading }) => {
    if (!reading.face) {
      this.showNotice('No face in view: face the camera, in good light.', { isError: false });
      return;
    }
    try {
      this.#follow(reading);
    } catch (error) {
      this.showNotice(`A frame could not be read: ${error.message}`, { isError: false });
    }
  };

  #handleFrameError = ({ detail }) => {
    this.showNotice(`A frame could not be read: ${detail.message}`, { isError: false });
  };

  /** The attribute's picture; its failure is the notice and the `error` event, nobody awaits it. */
  #showPhotoAttribute() {
    this.showPhoto(this.photo).catch(() => {});
  }

  #handleChange = () => {
    const [file] = this.#input.files;
    // Picking the same picture again should read it again.
    this.#input.value = '';
    if (file) this.showPhoto(file).catch(() => {});
  };

  #handleCameraClick = () => {
    if (this.cameraActive) this.stopCamera();
    else this.startCamera().catch(() => {});
  };

  #handleDragOver = (event) => {
    if (!this.photoInput || !event.dataTransfer?.types.includes('Files')) return;
    event.preventDefault();
    event.dataTransfer.dropEffect = 'copy';
  };

  #handleDrop = (event) => {
    if (!this.photoInput) return;
    const [file] = event.dataTransfer?.files ?? [];
    if (!file) return;
    event.preventDefault();
    this.showPhoto(file).catch(() => {});
  };

  #listen(on) {
    if (on === this.#listening) return;
    this.#listening = on;
    const method = on ? 'addEventListener' : 'removeEventListener';
    this.#input[method]('change', this.#handleChange);
    this.#cameraButton[method]('click', this.#handleCameraClick);
    this[method]('dragover', this.#handleDragOver);
    this[method]('drop', this.#handleDrop);
    this.#follower[method]('reading', this.#handleReading);
    this.#follower[method]('frameerror', this.#handleFrameError);
  }

  #setBusy(busy) {
    this.#picker.setAttribute('aria-busy', String(busy));
    this.#pickerText.textContent = busy ? READING : PICK;
  }
};

/** A picture's bytes by URL, with an error that says what went wrong (CORS shows as a failed fetch). */
async function fetchPicture(url) {
  let response;
  try {
    response = await fetch(new URL(url, document.baseURI));
  } catch (error) {
    throw new Error(`exprgen-character: could not fetch ${url} (${error.message}); a picture of another site `
      + 'must be served with CORS', { cause: error });
  }
  if (!response.ok) throw new Error(`exprgen-character: could not fetch ${url}: HTTP ${response.status}`);
  return response.blob();
}

/** A pose map saved in the viewer, by URL, made for the rig of `parameters` and the manifest's primary. */
async function loadPoseMap(url, manifestUrl, parameters) {
  let response;
  try {
    response = await fetch(new URL(url, document.baseURI));
  } catch (error) {
    throw new Error(`exprgen-character: could not fetch the pose map ${url} (${error.message}); a map of another `
      + 'site must be served with CORS', { cause: error });
  }
  if (!response.ok) throw new Error(`exprgen-character: could not fetch the pose map ${url}: HTTP ${response.status}`);
  let json;
  try {
    json = await response.json();
  } catch (error) {
    throw new Error(`exprgen-character: the pose map ${url} is not JSON (${error.message})`, { cause: error });
  }
  const manifest = await Manifest.load(manifestUrl);
  const { primary } = manifest;
  try {
    return PoseMap.fromJSON(json, { primary, parameters });
  } catch (error) {
    throw new Error(`exprgen-character: the pose map ${url}: ${error.message}`, { cause: error });
  }
}
