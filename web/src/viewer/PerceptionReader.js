import { RenderHarness } from '../render/RenderHarness.js';

/** The side the SCNN's training renders had (`exprgen render --size 128`, the character databases). */
const RENDER_SIZE = 128;

/**
 * How a character's rig reads to the SCNN, the paper's check that an expression reads as intended: the rig
 * rendered as the SCNN's training images were (128x128, on the viewer's own stage, off screen), cropped and
 * read by ExpressionTransfer.perceiveRender. One off-screen WebGL context for the page; readings run one at
 * a time, in the order asked.
 *
 * ```js
 * const reader = new PerceptionReader(() => transferPromise);
 * const { expression } = await reader.read('mira', rig);
 * reader.dispose();
 * ```
 */
export class PerceptionReader {
  /**
   * @param {function(): Promise<import('../transfer/ExpressionTransfer.js').ExpressionTransfer>} transfer -
   *   Where the networks come from (the viewer's, shared with the photo panel), asked for at each reading.
   */
  constructor(transfer) {
    this.#transferNetworks = transfer;
  }

  #transferNetworks;
  #harness = null;
  #loaded = null;
  #queue = Promise.resolve();

  /**
   * @param {string} character - A character of the manifest that the SCNN has a rest pose of.
   * @param {Object<string, number>} rig - The rig to read.
   * @returns {Promise<import('../transfer/ExpressionTransfer.js').Perception>}
   * @throws {Error} `ExpressionTransfer: ...`, `RenderHarness: ...` or `CharacterModel: ...` naming what failed.
   */
  read(character, rig) {
    const reading = this.#queue.then(() => this.#read(character, rig));
    this.#queue = reading.catch(() => {});
    return reading;
  }

  /**
   * Frees the off-screen stage; read() starts a new one.
   */
  dispose() {
    this.#harness?.dispose();
    this.#harness = null;
    this.#loaded = null;
  }

  async #read(character, rig) {
    const transfer = await this.#transferNetworks();
    this.#harness ??= new RenderHarness(document.createElement('canvas'));
    if (this.#loaded !== character) {
      this.#loaded = null;
      await this.#harness.load(character, RENDER_SIZE, { manifest: transfer.manifest });
      this.#loaded = character;
    }
    const rgba = Uint8Array.fromBase64(this.#harness.render([rig]));
    return transfer.perceiveRender(topRowFirstRgb(rgba, RENDER_SIZE), character);
  }
}

/** WebGL's RGBA rows, bottom row first, as RGB rows top row first (an image as a PNG holds it). */
function topRowFirstRgb(rgba, size) {
  const rgb = new Uint8Array(size * size * 3);
  for (let row = 0; row < size; row += 1) {
    const from = (size - 1 - row) * size * 4;
    for (let column = 0; column < size; column += 1) {
      rgb.set(rgba.subarray(from + column * 4, from + column * 4 + 3), (row * size + column) * 3);
    }
  }
  return { data: rgb, width: size, height: size };
}
