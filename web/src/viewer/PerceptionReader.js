import { RenderHarness } from '../render/RenderHarness.js';

/** The side the SCNN's training renders had (`exprgen render --size 128`, the character databases). */
const RENDER_SIZE = 128;

/**
 * Milliseconds from the end of one reading to the start of the next: a reading is a render on a software
 * WebGL stage and the SCNN, about 100 ms of the page's main thread, which the camera's frames would wait on
 * (issue 27: the readout off the hot path, never on every frame).
 */
const READING_INTERVAL_MS = 1000;

/**
 * How a character's rig reads to the SCNN, the paper's check that an expression reads as intended: the rig
 * rendered as the SCNN's training images were (128x128, on the viewer's own stage, off screen), cropped and
 * read by ExpressionTransfer.perceiveRender. One off-screen WebGL context for the page; readings run one at
 * a time, in the order asked, at most one a second; a character's reading asked for while its last is still
 * waiting to start joins it, and both get the reading of the newer rig (the one the character shows now).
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
  /** Character to its reading that has not started yet: `{rig, reading}`. */
  #waiting = new Map();
  #lastEnd = -Infinity;

  /**
   * @param {string} character - A character of the manifest that the SCNN has a rest pose of.
   * @param {Object<string, number>} rig - The rig to read.
   * @returns {Promise<import('../transfer/ExpressionTransfer.js').Perception>} The reading of `rig`, or of a
   *   newer rig of the same character asked for before this one's reading started.
   * @throws {Error} `ExpressionTransfer: ...`, `RenderHarness: ...` or `CharacterModel: ...` naming what failed.
   */
  read(character, rig) {
    const waiting = this.#waiting.get(character);
    if (waiting) {
      waiting.rig = rig;
      return waiting.reading;
    }
    const entry = { rig };
    entry.reading = this.#queue.then(async () => {
      const wait = this.#lastEnd + READING_INTERVAL_MS - performance.now();
      if (wait > 0) await new Promise((resolve) => { setTimeout(resolve, wait); });
      this.#waiting.delete(character);
      try {
        return await this.#read(character, entry.rig);
      } finally {
        this.#lastEnd = performance.now();
      }
    });
    this.#waiting.set(character, entry);
    this.#queue = entry.reading.catch(() => {});
    return entry.reading;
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
