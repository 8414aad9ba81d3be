import { Manifest } from '../Manifest.js';
import { CharacterModel } from '../stage/CharacterModel.js';
import { CharacterStage } from '../stage/CharacterStage.js';

/** Largest image side the harness renders; far above any training size, small enough for every GPU. */
const MAX_SIZE = 4096;

/**
 * What the headless renderer (`training/exprgen/render/`) drives: one character on the viewer's own
 * {@link CharacterStage}, many rigs per call, frames returned as raw pixels.
 *
 * Frames travel as one base64 string of raw RGBA bytes per batch rather than one PNG each
 * (`canvas.toDataURL`): the Python side gets pixel arrays it can use without decoding anything, and it
 * encodes PNGs in a thread while the page draws the next batch, where the canvas encoder would hold up
 * the drawing.
 */
export class RenderHarness {
  /**
   * @param {HTMLCanvasElement} canvas - The canvas the stage draws into.
   * @param {{antialias?: boolean}} [options] - `antialias` as in {@link CharacterStage} (default true: the
   *   viewer's look).
   */
  constructor(canvas, { antialias = true } = {}) {
    /**
     * The stage, the same one the viewer uses.
     *
     * @type {CharacterStage}
     */
    this.stage = new CharacterStage(canvas, { antialias });

    /**
     * The loaded character, or null before {@link RenderHarness#load}.
     *
     * @type {?CharacterModel}
     */
    this.model = null;
  }

  #manifest = null;
  #size = 0;

  /**
   * Loads a character from the manifest and sizes the image.
   *
   * @param {string} name - The character's name in the manifest.
   * @param {number} size - Width and height of the images, in pixels.
   * @param {{manifest?: Manifest}} [options] - `manifest`: one the page has loaded already (default: the
   *   harness loads the server's, once).
   * @returns {Promise<{name: string, parameters: string[], size: number}>} What was loaded.
   * @throws {Error} `RenderHarness: ...` for a bad size; `Manifest: ...` for an unknown character;
   *   `CharacterModel: ...` when its file does not load.
   */
  async load(name, size, { manifest } = {}) {
    checkSize(size);
    if (manifest) this.#manifest = manifest;
    this.#manifest ??= await Manifest.load();
    const entry = this.#manifest.character(name);
    this.#show(await CharacterModel.load(this.#manifest.fileUrl(entry)), size);
    return { name, parameters: this.model.schema.parameterNames, size };
  }

  /**
   * Loads a character file the manifest does not list (a user's avatar: an ARKit-named head, a VRM) as the
   * viewer's file panel does, and sizes the image: its parameters are what {@link CharacterModel} makes of
   * the file (a VRM's expressions, a foreign glTF's morph targets) and its view is the model's own.
   *
   * @param {string|ArrayBuffer} source - The file's URL, e.g. `/models/avatars/mira.vrm`, or its bytes.
   * @param {number} size - Width and height of the images, in pixels.
   * @returns {Promise<{name: ?string, parameters: string[], size: number}>} What was loaded (`name`: the
   *   URL; null for bytes).
   * @throws {Error} `RenderHarness: ...` for a bad size; `CharacterModel: ...` when the file does not load.
   */
  async loadFile(source, size) {
    checkSize(size);
    this.#show(await CharacterModel.load(source), size);
    return { name: typeof source === 'string' ? source : null, parameters: this.model.schema.parameterNames, size };
  }

  /**
   * Sizes the images of the character on stage, as load() does.
   *
   * @param {number} size - Width and height of the images, in pixels.
   * @throws {RangeError} `RenderHarness: ...` for a bad size.
   */
  setSize(size) {
    checkSize(size);
    this.stage.setSize(size, size, 1);
    this.#size = size;
  }

  /** Puts `model` on stage in place of the one before, at `size` x `size` pixels. */
  #show(model, size) {
    this.model?.dispose();
    this.model = model;
    this.stage.setModel(model);
    this.setSize(size);
  }

  /**
   * Renders one frame per rig.
   *
   * @param {Array<Object<string, number>>} rigs - Rigs (parameter name to value; missing = 0).
   * @param {number} [firstIndex=0] - Index of `rigs[0]` in the caller's list, for error messages.
   * @returns {string} Base64 of `rigs.length` frames of `size * size` RGBA pixels each, rows bottom first.
   * @throws {Error} `RenderHarness: ...` before {@link RenderHarness#load}; `CharacterModel: ...` naming the
   *   bad rig's index and problem.
   */
  render(rigs, firstIndex = 0) {
    if (!this.model) throw new Error('RenderHarness: load a character before rendering');
    if (!Array.isArray(rigs)) throw new TypeError('RenderHarness: render takes an array of rigs');
    const frameBytes = this.#size * this.#size * 4;
    const pixels = new Uint8Array(frameBytes * rigs.length);
    rigs.forEach((rig, index) => {
      try {
        this.model.setRig(rig);
      } catch (error) {
        throw new Error(`${error.message} (rig ${firstIndex + index})`, { cause: error });
      }
      this.stage.render();
      this.stage.readPixels(pixels, index * frameBytes);
    });
    return pixels.toBase64();
  }

  /**
   * Frees the character and the stage.
   */
  dispose() {
    this.model?.dispose();
    this.model = null;
    this.stage.dispose();
  }
}

/** Throws unless `size` is a whole number of pixels the harness renders. */
function checkSize(size) {
  if (!Number.isInteger(size) || size < 1 || size > MAX_SIZE) {
    throw new RangeError(`RenderHarness: size must be a whole number of pixels in [1, ${MAX_SIZE}], got ${size}`);
  }
}
