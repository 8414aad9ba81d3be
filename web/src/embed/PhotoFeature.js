import { readPixels } from '../face/pixels.js';

const STYLE = `
.photo-input { position: absolute; top: 0.4rem; right: 0.4rem; padding: 0.25rem 0.6rem; border-radius: 1rem;
  font: 500 0.8rem/1.3 system-ui, sans-serif; background: rgb(0 0 0 / 0.6); color: #fff; cursor: pointer; }
.photo-input:focus-within { outline: 2px solid #fff; }
.photo-input[aria-busy='true'] { opacity: 0.7; cursor: progress; }
.photo-input input { position: absolute; width: 1px; height: 1px; opacity: 0; }
`;

const PICK = 'Your face';
const READING = 'Reading…';

/**
 * @typedef {Object} PhotoTransferDetail
 * @property {Object<string, number>} expression - Class to probability: the HCNN's reading of the face.
 * @property {{box: number[], score: number, count: number}} face - The largest face: its box in the picture's
 *   pixels, the detector's score and how many faces the picture has.
 * @property {Object<string, number>} rig - The rig the character animates to.
 */

/**
 * Pictures of faces for `<exprgen-character>` (mixed onto CharacterElement): the character takes the
 * expression of the largest face, read in the visitor's browser (onnxruntime-web), so the picture never
 * leaves the device.
 * - `photo`: a picture's URL (the page's own, or served with CORS); the character follows it once loaded and
 *   at each new value.
 * - `photo-input` (boolean, property `photoInput`): a "Your face" button over the character that opens a
 *   picture of the visitor's; a picture dropped on the character is read too.
 * - `showPhoto(source)`: the same for a File, an `<img>`, `<video>`, `<canvas>`, ImageBitmap or a URL.
 *
 * Each picture read dispatches `transfer` (a CustomEvent whose `detail` is a {@link PhotoTransferDetail}). A
 * picture without a face, or one that cannot be read, gets a notice and an `error` event, and the character
 * keeps its expression; so does a character the networks do not drive (a `src` glTF). The networks load at
 * the first picture (about 20 MB: WebAssembly and models), once per page.
 *
 * @param {typeof import('./CharacterElement.js').CharacterElement} Base
 */
export const PhotoFeature = (Base) => class extends Base {
  /** @returns {string[]} */
  static get observedAttributes() {
    return [...super.observedAttributes, 'photo', 'photo-input'];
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
    this.#picker.hidden = true;
    this.shadowRoot.append(style, this.#picker);
  }

  #picker;
  #pickerText;
  #input;
  #token = 0;
  #listening = false;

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
   * The character takes the expression of the largest face in a picture; a later picture supersedes one
   * still being read.
   *
   * @param {string|Blob|HTMLImageElement|HTMLVideoElement|HTMLCanvasElement|ImageBitmap} source - A URL
   *   (resolved against the page's), a file, or something drawable.
   * @returns {Promise<?PhotoTransferDetail>} What the character shows; null when the picture has no face
   *   (the notice says so) or a later picture superseded it.
   * @throws {Error} `exprgen-character: ...` when the picture cannot be read, the networks cannot be loaded,
   *   or the character is not one the networks drive; the notice shows the same message.
   */
  async showPhoto(source) {
    const token = ++this.#token;
    const name = typeof source === 'string' ? source : source?.name || 'the picture';
    this.#setBusy(true);
    try {
      const { model } = this;
      if (!model) throw new Error('exprgen-character: no character has loaded yet; await element.loaded');
      if (this.src) {
        throw new Error('exprgen-character: faces drive the characters of the manifest, not a glTF of the page\'s '
          + 'own (`src`); set `character` instead');
      }
      const [pixels, photos] = await Promise.all([
        readPixels(typeof source === 'string' ? await fetchPicture(source) : source),
        import('./loadPhotoTransfer.js').then(({ loadPhotoTransfer }) => loadPhotoTransfer(this.manifest)),
      ]);
      const reading = await photos.read(pixels);
      if (token !== this.#token || model !== this.model) return null;
      if (reading === null) {
        this.showNotice(`No face found in ${name}. Use a photo of a face seen from the front and well lit; `
          + 'the character keeps its expression.');
        return null;
      }
      const rig = reading.rigs[model.name];
      if (!rig) {
        throw new Error(`exprgen-character: the networks drive ${photos.transfer.characters.join(', ')}, `
          + `not ${model.name}`);
      }
      const { expression, face: { box, score, count } } = reading;
      this.showNotice('');
      this.animateTo(rig);
      const detail = { expression, face: { box, score, count }, rig };
      this.dispatchEvent(new CustomEvent('transfer', { detail }));
      return detail;
    } catch (error) {
      const message = error.message.startsWith('exprgen-character: ')
        ? error.message
        : `exprgen-character: could not read ${name}: ${error.message}`;
      if (token === this.#token) this.showNotice(`${message.replace(/\.$/, '')}. The character keeps its expression.`);
      throw new Error(message, { cause: error });
    } finally {
      if (token === this.#token) this.#setBusy(false);
    }
  }

  /** Listens to the picker and to drops while on the page. */
  connectedCallback() {
    super.connectedCallback();
    this.#listen(true);
  }

  disconnectedCallback() {
    this.#listen(false);
    this.#token += 1;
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
    if (name === 'photo-input') {
      this.#picker.hidden = !this.photoInput;
      return;
    }
    super.attributeChangedCallback(name, previous, value);
  }

  /** @param {import('../stage/CharacterModel.js').CharacterModel} model */
  onModelLoad(model) {
    super.onModelLoad(model);
    if (this.photo) this.#showPhotoAttribute();
  }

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
    this[method]('dragover', this.#handleDragOver);
    this[method]('drop', this.#handleDrop);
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
