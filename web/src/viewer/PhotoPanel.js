import { FaceFollower } from '../face/FaceFollower.js';
import { VideoFile } from '../face/VideoFile.js';
import { mostLikely } from '../transfer/mostLikely.js';

/** File name endings of the photos the panel opens (the browser decodes them; pixels.js reads them). */
const PHOTO_ENDINGS = ['.jpg', '.jpeg', '.png', '.webp', '.gif', '.bmp', '.avif'];

/** Side of the shown crop in CSS pixels: the network's 48x48, enlarged so a person can see it. */
const CROP_DISPLAY_SIZE = 96;

/** Longest side of the photo preview in device pixels (the photo itself is kept only while it is read). */
const PREVIEW_MAX_SIDE = 640;

const CAMERA_START = 'Use the camera';
const CAMERA_STOP = 'Stop the camera';

/**
 * @typedef {Object} PhotoTransferDetail
 * @property {string} file - The photo's or the video's name; `camera` for a frame of the camera.
 * @property {string} source - `photo`, `camera` or `video`.
 * @property {number} time - Seconds: a video frame's time in the video; a camera frame's on the page's clock
 *   (`performance.now()`); 0 for a photo.
 * @property {{box: number[], score: number, count: number}} face - The largest face: its box in the photo's
 *   pixels, the detector's score and how many faces the photo has.
 * @property {Object<string, number>} expression - Class to probability (the HCNN's reading of the face).
 * @property {Object<string, Object<string, number>>} rigs - Character to rig: what each character shows; for
 *   the camera and a video, smoothed over their frames (RigSmoother).
 * @property {Object<string, number>} timings - Milliseconds each stage of the read took (FaceFollower's
 *   FaceReading `timings`: `decode`, `detect` where the detector ran, `landmarks`, `align`, `transfer`).
 */

/**
 * @typedef {Object} VideoEndDetail
 * @property {string} file - The video's name.
 * @property {number} frames - How many of its frames had a face and were read.
 * @property {number} videoFrames - How many frames it has (as the browser decoded them).
 * @property {number} duration - The video's length in seconds.
 */

/**
 * The user's face in the viewer, from a photo or live from the camera: finds the largest face, reads its
 * expression and gives every character's rig for it, all in the page (onnxruntime-web, in the networks'
 * worker: WorkerPhotoTransfer), so neither photo nor video leaves the device. Shows the picture with the
 * face's box, the aligned crop the networks read and the expression's probabilities; a photo that cannot be
 * read or has no face gets a message and leaves the
 * characters as they were. The camera reads one frame after another, as fast as the networks go; so does a
 * video file (a recorded performance), read through once, slowly, the video waiting while each frame is read.
 *
 * Dispatches `transfer` (a CustomEvent whose `detail` is a {@link PhotoTransferDetail}) for each photo or
 * frame read; `videostart` (detail: `{file, duration}`) as a video begins to play, and `videoend` (detail: a
 * {@link VideoEndDetail}) once it has been read through (a video superseded first has none). The
 * element carries `data-state`: `empty`, `working`, `ready`, `live` (the camera or a video runs) or `error`.
 *
 * ```js
 * const photos = new PhotoPanel({ networks: () => networksPromise });
 * photos.addEventListener('transfer', ({ detail }) => panels.get('mira').animateTo(detail.rigs.mira));
 * photos.connect(toolbar);
 * await photos.open(file);
 * ```
 */
export class PhotoPanel extends EventTarget {
  /**
   * Whether a file looks like a photo or a video this panel opens (by type, else by name).
   *
   * @param {File} file
   * @returns {boolean}
   */
  static accepts(file) {
    if (VideoFile.accepts(file)) return true;
    if (file.type) return file.type.startsWith('image/');
    const name = file.name.toLowerCase();
    return PHOTO_ENDINGS.some((ending) => name.endsWith(ending));
  }

  /**
   * @param {{networks: function(): Promise<import('../transfer/WorkerPhotoTransfer.js').WorkerPhotoTransfer>}}
   *   options - Where the networks come from (the viewer's, shared with its readings; asked for at every
   *   photo or frame, loaded at the first and again after a failure).
   */
  constructor({ networks }) {
    super();
    /**
     * The panel's root element.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('section');
    this.element.className = 'photo-panel';
    this.element.setAttribute('aria-label', 'Your photo');

    const heading = document.createElement('h2');
    heading.textContent = 'Your face';
    const picker = document.createElement('label');
    picker.className = 'photo-picker';
    const pickerText = document.createElement('span');
    pickerText.textContent = 'Open a photo or a video (or drop it on the page); it stays on this device';

    /**
     * The file input.
     *
     * @type {HTMLInputElement}
     */
    this.input = document.createElement('input');
    this.input.type = 'file';
    this.input.accept = ['image/*', 'video/*', ...PHOTO_ENDINGS, ...VideoFile.ENDINGS].join(',');
    picker.append(pickerText, this.input);

    /**
     * Starts and stops the camera.
     *
     * @type {HTMLButtonElement}
     */
    this.cameraButton = document.createElement('button');
    this.cameraButton.type = 'button';
    this.cameraButton.className = 'camera-button';
    this.cameraButton.textContent = CAMERA_START;
    const sources = document.createElement('div');
    sources.className = 'photo-sources';
    sources.append(picker, this.cameraButton);

    /**
     * How strongly the characters show the face's expression (1: the trained strength).
     *
     * @type {HTMLInputElement}
     */
    this.expressivenessInput = document.createElement('input');
    Object.assign(this.expressivenessInput, { type: 'range', min: '0', max: '2', step: '0.05', value: '1' });
    this.#expressivenessValue = document.createElement('output');
    this.#expressivenessValue.textContent = '1.00';
    const expressiveness = document.createElement('label');
    expressiveness.className = 'photo-expressiveness';
    expressiveness.append('Expressiveness ', this.expressivenessInput, this.#expressivenessValue);
    sources.append(expressiveness);

    this.#preview = document.createElement('canvas');
    this.#preview.className = 'photo-preview';
    this.#preview.setAttribute('aria-label', 'Your photo, the face the characters follow boxed');
    this.#crop = document.createElement('canvas');
    this.#crop.className = 'photo-crop';
    this.#crop.setAttribute('aria-label', 'The aligned face the networks read');
    this.#bars = document.createElement('dl');
    this.#bars.className = 'expression-bars';
    this.#message = document.createElement('p');
    this.#message.className = 'photo-message';
    this.#caption = document.createElement('p');
    this.#caption.className = 'photo-caption';
    const figures = document.createElement('figure');
    figures.className = 'photo-figures';
    const images = document.createElement('div');
    images.className = 'photo-images';
    images.append(this.#preview, this.#crop, this.#bars);
    figures.append(this.#caption, images);

    this.element.append(heading, sources, this.#message, figures);
    this.#follower = new FaceFollower({ networks, expressiveness: () => this.expressiveness });
    this.#setState('empty', '');
  }

  #preview;
  #crop;
  #bars;
  #caption;
  #message;
  #container = null;
  #follower;
  /** The name of the video being read, for its frames' captions. */
  #videoName = '';
  #expressivenessValue;
  /** The last photo's reading and what was dispatched for it, kept to show it at a new expressiveness. */
  #lastPhoto = null;

  /**
   * What the panel shows: `empty`, `working`, `ready` (a face and its expression), `live` (the camera's
   * latest) or `error` (a message).
   *
   * @type {string}
   */
  get state() {
    return this.element.dataset.state;
  }

  #handleChange = () => {
    const [file] = this.input.files;
    if (file) this.open(file);
    // Picking the same photo again should read it again.
    this.input.value = '';
  };

  #handleCameraClick = () => {
    if (this.#follower.live === 'camera') this.stopCamera();
    else this.startCamera();
  };

  #handleExpressiveness = () => {
    this.#expressivenessValue.textContent = this.expressiveness.toFixed(2);
    // The camera and a video take it at their next frame; the photo shown is transferred again.
    if (this.#lastPhoto && this.state === 'ready') {
      this.#retransfer().catch((error) => this.#setState('error', `Could not show the photo again: ${sentence(error)}`));
    }
  };

  #handleReading = ({ detail: reading }) => {
    const name = reading.source === 'camera' ? 'camera' : this.#videoName;
    if (reading.face) {
      this.#show(reading, name);
    } else if (reading.source === 'camera') {
      this.#setState('live', 'No face in view: face the camera, in good light.');
    } else {
      this.#setState('live', `No face at ${reading.time.toFixed(1)} s of ${name}.`);
    }
  };

  #handleFrameError = ({ detail }) => {
    this.#setState('live', `A frame could not be read: ${sentence(detail)}`);
  };

  #handleVideoStart = ({ detail: { duration } }) => {
    this.#setState('live', `Reading ${this.#videoName}…`);
    this.dispatchEvent(new CustomEvent('videostart', { detail: { file: this.#videoName, duration } }));
  };

  /**
   * How strongly the characters show the face's expression: 1 the trained strength, 0 rest, 2 twice (each rig
   * clipped to its range); the slider's value.
   *
   * @type {number}
   */
  get expressiveness() {
    return Number(this.expressivenessInput.value);
  }

  /**
   * Puts the panel on the page and listens to its file input.
   *
   * @param {HTMLElement} container - Where the panel goes.
   */
  connect(container) {
    if (this.#container) this.disconnect();
    this.#container = container;
    container.append(this.element);
    this.input.addEventListener('change', this.#handleChange);
    this.cameraButton.addEventListener('click', this.#handleCameraClick);
    this.expressivenessInput.addEventListener('input', this.#handleExpressiveness);
    this.#follower.addEventListener('reading', this.#handleReading);
    this.#follower.addEventListener('frameerror', this.#handleFrameError);
    this.#follower.addEventListener('videostart', this.#handleVideoStart);
  }

  /**
   * Stops listening and takes the panel off the page.
   */
  disconnect() {
    if (!this.#container) return;
    this.#stopLive();
    this.input.removeEventListener('change', this.#handleChange);
    this.cameraButton.removeEventListener('click', this.#handleCameraClick);
    this.expressivenessInput.removeEventListener('input', this.#handleExpressiveness);
    this.#follower.removeEventListener('reading', this.#handleReading);
    this.#follower.removeEventListener('frameerror', this.#handleFrameError);
    this.#follower.removeEventListener('videostart', this.#handleVideoStart);
    this.element.remove();
    this.#container = null;
  }

  /**
   * Like {@link PhotoPanel#disconnect}; the panel reads nothing after this (the networks are the viewer's).
   */
  dispose() {
    this.disconnect();
    this.#follower.close();
  }

  /**
   * Reads a photo: its largest face, that face's expression and every character's rig, shown in the panel and
   * dispatched as a `transfer` event. A video is read through, frame after frame, each a `transfer` event,
   * then a `videoend`. Stops the camera (or a video); a later call supersedes an earlier one still at work.
   *
   * @param {File|Blob} file - A JPEG, PNG or WebP photo, or a WebM or MP4 video (what the browser decodes).
   * @returns {Promise<PhotoTransferDetail|VideoEndDetail|null>} The photo's reading, or the video's summary
   *   once read through; null when the photo has no face, a file cannot be read, or a later one superseded
   *   it; the panel says which.
   */
  async open(file) {
    this.#stopLive();
    const name = file.name ?? 'the photo';
    this.#setState('working', `Reading ${name}…`);
    if (VideoFile.accepts(file)) return this.#openVideo(file, name);
    let reading;
    try {
      reading = await this.#follower.detect(file);
    } catch (error) {
      this.#setState('error', `Could not read ${name}: ${sentence(error)}`);
      return null;
    }
    if (reading === null) return null;
    if (!reading.face) {
      this.#setState('error', `No face found in ${name}. Use a photo of a face seen from the front and well lit. `
        + 'The characters keep their expression.');
      return null;
    }
    return this.#show(reading, name);
  }

  /**
   * Starts the camera: its frames are read one after another (a frame arriving while one is read is
   * skipped), each dispatched as a `transfer` event, until stopCamera(), open() or disconnect().
   *
   * @returns {Promise<boolean>} Whether the camera runs; if not, the panel says why.
   */
  async startCamera() {
    this.#stopLive();
    this.#setState('working', 'Starting the camera…');
    let runs;
    try {
      runs = await this.#follower.startCamera();
    } catch (error) {
      this.#setState('error', `Could not use the camera: ${sentence(error)}`);
      return false;
    }
    if (!runs) return false;
    this.cameraButton.textContent = CAMERA_STOP;
    this.#setState('live', 'Looking for a face…');
    return true;
  }

  /**
   * Stops the camera, if it runs; the panel keeps showing the last frame read.
   */
  stopCamera() {
    if (this.#follower.live === 'camera') this.#stopLive();
  }

  /** Stops the camera or the video that runs, if any. */
  #stopLive() {
    if (!this.#follower.live) return;
    this.#follower.stop();
    this.cameraButton.textContent = CAMERA_START;
    this.#setState(this.#caption.textContent ? 'ready' : 'empty', '');
  }

  /** A video, read through frame after frame (see open()). */
  async #openVideo(file, name) {
    this.#videoName = name;
    let summary;
    try {
      summary = await this.#follower.playVideo(file);
    } catch (error) {
      this.#setState('error', `Could not read ${name}: ${sentence(error)}`);
      return null;
    }
    if (summary === null) return null;
    if (summary.frames === 0) {
      this.#setState('error', `No face found in ${name}. Use a video of a face seen from the front and well lit. `
        + 'The characters keep their expression.');
      return null;
    }
    this.#setState('ready', '');
    const detail = { file: name, ...summary };
    this.dispatchEvent(new CustomEvent('videoend', { detail }));
    return detail;
  }

  /** A reading with a face, drawn and dispatched as `transfer`. */
  #show(reading, name) {
    const { source, time, pixels, face, expression, rigs, timings } = reading;
    const { box, score, count } = face;
    const detail = { file: name, source, time, face: { box, score, count }, expression, rigs, timings };
    this.#lastPhoto = source === 'photo' ? { detail, reading: { ...reading, pixels: null } } : null;
    this.#drawPreview(pixels, face.box);
    this.#drawCrop(face.crop);
    this.#drawBars(expression);
    const faces = count === 1 ? '' : ` ${count} faces found; the largest is used.`;
    // The caption names the picture the figures (and the characters) show, after a later photo fails too.
    const picture = source === 'video' ? `${name} at ${time.toFixed(1)} s` : name;
    this.#caption.textContent = `${picture}: ${mostLikely(expression)[0]}.${faces}`;
    this.#setState(source === 'photo' ? 'ready' : 'live', '');
    this.dispatchEvent(new CustomEvent('transfer', { detail }));
    return detail;
  }

  /** The last photo's face transferred again at the slider's expressiveness, and dispatched. */
  async #retransfer() {
    const { detail, reading } = this.#lastPhoto;
    const rigs = await this.#follower.transferAgain(reading);
    if (rigs !== null) this.dispatchEvent(new CustomEvent('transfer', { detail: { ...detail, rigs } }));
  }

  /** The photo (the ImageData readPixels gives for a file), scaled to fit the preview, with the face's box. */
  #drawPreview(pixels, box) {
    const { width, height } = pixels;
    const full = new OffscreenCanvas(width, height);
    full.getContext('2d').putImageData(pixels, 0, 0);
    const scale = Math.min(1, PREVIEW_MAX_SIDE / Math.max(width, height));
    const canvas = this.#preview;
    canvas.width = Math.round(width * scale);
    canvas.height = Math.round(height * scale);
    const context = canvas.getContext('2d');
    context.drawImage(full, 0, 0, canvas.width, canvas.height);
    const [x0, y0, x1, y1] = box.map((value) => value * scale);
    context.lineWidth = Math.max(2, canvas.width / 160);
    context.strokeStyle = '#2f6fde';
    context.strokeRect(x0, y0, x1 - x0, y1 - y0);
  }

  /** The 48x48 gray crop the networks read, enlarged with square pixels. */
  #drawCrop(crop) {
    const { data, width, height } = crop;
    const rgba = new Uint8ClampedArray(width * height * 4);
    for (let i = 0; i < width * height; i += 1) {
      rgba.set([data[i], data[i], data[i], 255], i * 4);
    }
    this.#crop.width = width;
    this.#crop.height = height;
    this.#crop.style.width = `${CROP_DISPLAY_SIZE}px`;
    this.#crop.style.height = `${CROP_DISPLAY_SIZE}px`;
    this.#crop.getContext('2d').putImageData(new ImageData(rgba, width, height), 0, 0);
  }

  /** One bar per class, the most likely marked. */
  #drawBars(expression) {
    const top = mostLikely(expression)[0];
    const rows = Object.entries(expression).flatMap(([name, probability]) => {
      const term = document.createElement('dt');
      term.textContent = name;
      const value = document.createElement('dd');
      value.dataset.expression = name;
      value.dataset.probability = String(probability);
      value.classList.toggle('top', name === top);
      const bar = document.createElement('span');
      bar.className = 'bar';
      bar.style.width = `${(probability * 100).toFixed(1)}%`;
      const figure = document.createElement('span');
      figure.className = 'figure';
      figure.textContent = `${Math.round(probability * 100)}%`;
      value.append(bar, figure);
      return [term, value];
    });
    this.#bars.replaceChildren(...rows);
  }

  #setState(state, message) {
    this.element.dataset.state = state;
    this.#message.textContent = message;
    this.#message.hidden = message === '';
    this.#message.setAttribute('role', state === 'error' ? 'alert' : 'status');
  }
}

/** An error's message as the end of a sentence that tells the user the characters are unchanged. */
function sentence(error) {
  return `${error.message.replace(/\.$/, '')}. The characters keep their expression.`;
}
