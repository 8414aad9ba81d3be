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
    if (!Number.isInteger(size) || size < 1 || size > MAX_SIZE) {
      throw new RangeError(`RenderHarness: size must be a whole number of pixels in [1, ${MAX_SIZE}], got ${size}`);
    }
    if (manifest) this.#manifest = manifest;
    this.#manifest ??= await Manifest.load();
    const entry = this.#manifest.character(name);
    const model = await CharacterModel.load(this.#manifest.fileUrl(entry));
    this.model?.dispose();
    this.model = model;
    this.stage.setModel(model);
    this.stage.setSize(size, size, 1);
    this.#size = size;
    return { name, parameters: model.schema.parameterNames, size };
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
