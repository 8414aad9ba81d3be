import { FacePipeline } from '../face/FacePipeline.js';
import { readPixels } from '../face/pixels.js';
import { ExpressionTransfer } from '../transfer/ExpressionTransfer.js';

/** File name endings of the photos the panel opens (the browser decodes them; pixels.js reads them). */
const PHOTO_ENDINGS = ['.jpg', '.jpeg', '.png', '.webp', '.gif', '.bmp', '.avif'];

/** Side of the shown crop in CSS pixels: the network's 48x48, enlarged so a person can see it. */
const CROP_DISPLAY_SIZE = 96;

/** Longest side of the photo preview in device pixels (the photo itself is kept only while it is read). */
const PREVIEW_MAX_SIDE = 640;

/**
 * @typedef {Object} PhotoTransferDetail
 * @property {string} file - The photo's name.
 * @property {{box: number[], score: number, count: number}} face - The largest face: its box in the photo's
 *   pixels, the detector's score and how many faces the photo has.
 * @property {Object<string, number>} expression - Class to probability (the HCNN's reading of the face).
 * @property {Object<string, Object<string, number>>} rigs - Character to rig: what each character shows.
 */

/**
 * @typedef {Object} PhotoNetworks
 * @property {FacePipeline} pipeline - With `landmarks` on (the primary's rig follows the face's shape).
 * @property {ExpressionTransfer} transfer
 */

/**
 * The user's photo in the viewer: finds the largest face, reads its expression and gives every character's
 * rig for it, all in the page (onnxruntime-web), so the photo never leaves the device. Shows the photo with
 * the face's box, the aligned crop the networks read and the expression's probabilities; a photo that cannot
 * be read or has no face gets a message and leaves the characters as they were.
 *
 * Dispatches `transfer` (a CustomEvent whose `detail` is a {@link PhotoTransferDetail}) for each photo read.
 * The element carries `data-state`: `empty`, `working`, `ready` or `error`.
 *
 * ```js
 * const photos = new PhotoPanel({ manifest });
 * photos.addEventListener('transfer', ({ detail }) => panels.get('mira').animateTo(detail.rigs.mira));
 * photos.connect(toolbar);
 * await photos.open(file);
 * ```
 */
export class PhotoPanel extends EventTarget {
  /**
   * Whether a file looks like a photo this panel opens (by type, else by name).
   *
   * @param {File} file
   * @returns {boolean}
   */
  static accepts(file) {
    if (file.type) return file.type.startsWith('image/');
    const name = file.name.toLowerCase();
    return PHOTO_ENDINGS.some((ending) => name.endsWith(ending));
  }

  /**
   * @param {{manifest: import('../Manifest.js').Manifest}} options - The loaded manifest: it names the face
   *   networks' files and describes the transfer network.
   */
  constructor({ manifest }) {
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
    pickerText.textContent = 'Open a photo (or drop it on the page); it stays on this device';

    /**
     * The file input.
     *
     * @type {HTMLInputElement}
     */
    this.input = document.createElement('input');
    this.input.type = 'file';
    this.input.accept = ['image/*', ...PHOTO_ENDINGS].join(',');
    picker.append(pickerText, this.input);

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

    this.element.append(heading, picker, this.#message, figures);
    this.#manifest = manifest;
    this.#setState('empty', '');
  }

  #manifest;
  #preview;
  #crop;
  #bars;
  #caption;
  #message;
  #networks = null;
  #openToken = 0;
  #container = null;

  /**
   * What the panel shows: `empty`, `working`, `ready` (a face and its expression) or `error` (a message).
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
  }

  /**
   * Stops listening and takes the panel off the page.
   */
  disconnect() {
    if (!this.#container) return;
    this.input.removeEventListener('change', this.#handleChange);
    this.element.remove();
    this.#container = null;
  }

  /**
   * Like {@link PhotoPanel#disconnect}, and releases the networks; open() fails after this.
   *
   * @returns {Promise<void>}
   */
  async dispose() {
    this.disconnect();
    this.#openToken += 1;
    const networks = this.#networks;
    this.#networks = Promise.reject(new Error('PhotoPanel: open() after dispose()'));
    this.#networks.catch(() => {});
    const loaded = await networks?.catch(() => null);
    await Promise.all([loaded?.pipeline.close(), loaded?.transfer.close()]);
  }

  /**
   * Reads a photo: its largest face, that face's expression and every character's rig, shown in the panel and
   * dispatched as a `transfer` event. A later call supersedes an earlier one still at work.
   *
   * @param {File|Blob} file - A JPEG, PNG or WebP photo (what the browser decodes).
   * @returns {Promise<PhotoTransferDetail|null>} null when the photo has no face, cannot be read, or was
   *   superseded; the panel says which.
   */
  async open(file) {
    const token = ++this.#openToken;
    const name = file.name ?? 'the photo';
    this.#setState('working', `Reading ${name}…`);
    let detail;
    try {
      const { pipeline, transfer } = await this.#loadNetworks();
      const pixels = await readPixels(file);
      const face = await pipeline.detect(pixels);
      if (token !== this.#openToken) return null;
      if (face === null) {
        this.#setState('error', `No face found in ${name}. Use a photo of a face seen from the front and well lit. `
          + 'The characters keep their expression.');
        return null;
      }
      const { expression, rigs } = await transfer.transfer(face.crop, face.landmarks);
      if (token !== this.#openToken) return null;
      detail = { file: name, face: { box: face.box, score: face.score, count: face.count }, expression, rigs };
      this.#drawPreview(pixels, face.box);
      this.#drawCrop(face.crop);
      this.#drawBars(expression);
    } catch (error) {
      if (token === this.#openToken) {
        const reason = error.message.replace(/\.$/, '');
        this.#setState('error', `Could not read ${name}: ${reason}. The characters keep their expression.`);
      }
      return null;
    }
    const faces = detail.face.count === 1 ? '' : ` ${detail.face.count} faces found; the largest is used.`;
    // The caption names the photo the figures (and the characters) show, after a later photo fails too.
    this.#caption.textContent = `${name}: ${topClass(detail.expression)}.${faces}`;
    this.#setState('ready', '');
    this.dispatchEvent(new CustomEvent('transfer', { detail }));
    return detail;
  }

  /** The networks, loaded on the first photo (the page does not pay for them until then). */
  #loadNetworks() {
    if (!this.#networks) {
      const manifest = this.#manifest;
      const url = (name) => manifest.fileUrl(manifest.network(name));
      this.#networks = (async () => {
        const pipeline = await FacePipeline.create({
          detectorModel: url('face-detector'),
          landmarkModel: url('face-landmarker'),
          landmarks: true,
        });
        try {
          return { pipeline, transfer: await ExpressionTransfer.create({ manifest }) };
        } catch (error) {
          await pipeline.close();
          throw error;
        }
      })();
      // A network that failed to load is tried again with the next photo.
      this.#networks.catch(() => {
        this.#networks = null;
      });
    }
    return this.#networks;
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
    const top = topClass(expression);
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

function topClass(expression) {
  return Object.entries(expression).reduce((best, entry) => (entry[1] > best[1] ? entry : best))[0];
}
