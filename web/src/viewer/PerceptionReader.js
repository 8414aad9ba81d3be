import { alignedCrop, cropMatrix } from '../face/align.js';
import { alignmentKeypoints } from '../face/geometry.js';
import { RenderHarness } from '../render/RenderHarness.js';

/** The side the SCNN's training renders had (`exprgen render --size 128`, the character databases). */
const RENDER_SIZE = 128;
/**
 * The side of the rest render the face mesh finds a file's keypoints on, scaled to RENDER_SIZE after: at 128 px
 * it places a stylized head's eyes further from where the head's own keypoints are (Mira's 0.16 of her eye
 * distance against 0.14; exprgen.transfer.avatars' KEYPOINT_RENDER_SIZE, its twin, has the figures).
 */
const KEYPOINT_RENDER_SIZE = 2 * RENDER_SIZE;

/**
 * Milliseconds from the end of one reading to the start of the next: a reading is a render on a software
 * WebGL stage and the SCNN, about 100 ms of the page's main thread, which the camera's frames would wait on
 * (issue 27: the readout off the hot path, never on every frame).
 */
const READING_INTERVAL_MS = 1000;

/**
 * How a character's rig reads to the SCNN, the paper's check that an expression reads as intended: the rig
 * rendered as the SCNN's training images were (128x128, on the viewer's own stage, off screen), cropped and
 * read by the SCNN (perceiveRender, in the networks' worker). One off-screen WebGL context for the page;
 * readings run one at a time, in the order asked, at most one a second; a character's reading asked for while its last is still
 * waiting to start joins it, and both get the reading of the newer rig (the one the character shows now).
 *
 * ```js
 * const reader = new PerceptionReader(() => networksPromise);
 * const { expression } = await reader.read('mira', rig);
 * reader.dispose();
 * ```
 */
export class PerceptionReader {
  /**
   * @param {function(): Promise<import('../transfer/WorkerPhotoTransfer.js').WorkerPhotoTransfer>} networks -
   *   Where the networks come from (the viewer's, shared with the photo panel), asked for at each reading.
   */
  constructor(networks) {
    this.#networks = networks;
  }

  #networks;
  #harness = null;
  /** The character (a manifest name, or a file's key) on the harness. */
  #loaded = null;
  /** The loaded file's crop matrix and rest crop. */
  #fileCrop = null;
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
    return this.#enqueue(character, rig, (latest) => this.#read(character, latest));
  }

  /**
   * How a character of the user's own reads to the SCNN (the unseen-character path): its rest pose rendered,
   * the face pipeline's face mesh on that render placing the crop (the networks' read() of it: the eye
   * corners, nose tip and mouth a manifest character's keypoints are made of, geometry.js's alignmentKeypoints; one crop for every rig,
   * since the character does not move), and the rig's render read against the rest pose's crop. As
   * `exprgen evaluate avatars` reads the sample avatars.
   *
   * @param {{key: string, title: string, bytes: ArrayBuffer}} file - The character's file: `key` names this
   *   file (another key, another file), `title` is what messages call it.
   * @param {Object<string, number>} rig - The rig to read.
   * @returns {Promise<import('../transfer/ExpressionTransfer.js').Perception>} As read() gives.
   * @throws {Error} `PerceptionReader: ...` when the face pipeline finds no face on its rest pose; the
   *   networks', stage's or file's own errors.
   */
  readFile(file, rig) {
    return this.#enqueue(file.key, rig, (latest) => this.#readFile(file, latest));
  }

  /**
   * A reading in the queue, at most one a second; a newer rig of a reading still waiting replaces its rig
   * (`run` gets the rig the character shows when the reading starts).
   */
  #enqueue(character, rig, run) {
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
      const reading = run(entry.rig);
      try {
        return await reading;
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
    const networks = await this.#networks();
    this.#harness ??= new RenderHarness(document.createElement('canvas'));
    if (this.#loaded !== character) {
      this.#loaded = null;
      await this.#harness.load(character, RENDER_SIZE, { manifest: networks.manifest });
      this.#loaded = character;
    }
    return networks.perceiveRender(this.#render(rig).rgb, character);
  }

  async #readFile(file, rig) {
    const networks = await this.#networks();
    this.#harness ??= new RenderHarness(document.createElement('canvas'));
    if (this.#loaded !== file.key) {
      this.#loaded = null;
      await this.#harness.loadFile(file.bytes, KEYPOINT_RENDER_SIZE);
      const large = this.#render({}, KEYPOINT_RENDER_SIZE);
      this.#harness.setSize(RENDER_SIZE);
      this.#fileCrop = await this.#restCrop(large, this.#render({}), file.title, networks);
      this.#loaded = file.key;
    }
    const { matrix, rest } = this.#fileCrop;
    return networks.perceive(alignedCrop(this.#render(rig).rgb, matrix, networks.cropSize, true, false), rest);
  }

  /**
   * The crop matrix and the rest crop of a character's rest render, from the face mesh on a larger render of
   * the same rest (the networks' read(), once a file: the face pipeline the photos use, its transfer's answer
   * unused), its landmarks scaled to `render`'s side.
   */
  async #restCrop(large, render, title, networks) {
    const { manifest } = networks;
    const face = (await networks.read(large.rgba))?.face ?? null;
    if (face === null) {
      throw new Error(`PerceptionReader: the face pipeline finds no face on ${title} at rest, so the SCNN has no `
        + 'crop to read; "Reads as" needs a face with eyes and a mouth where a person\'s are');
    }
    const { landmarks: named } = manifest.network('transfer').inputs.find((input) => input.landmarks);
    const scale = render.rgba.width / large.rgba.width;
    const points = Object.fromEntries(Object.entries(named).map(([name, index]) => [name,
      face.landmarks[index].map((value) => value * scale)]));
    const matrix = cropMatrix(alignmentKeypoints(points), networks.cropSize);
    return { matrix, rest: alignedCrop(render.rgb, matrix, networks.cropSize, true, false) };
  }

  /** A rig of the character on the harness (at `size`, the harness's): its RGBA and RGB pixels, rows top first. */
  #render(rig, size = RENDER_SIZE) {
    return topRowFirst(Uint8Array.fromBase64(this.#harness.render([rig])), size);
  }
}

/** WebGL's RGBA rows, bottom row first, as RGBA and RGB rows top row first (an image as a PNG holds it). */
function topRowFirst(rgba, size) {
  const flipped = new Uint8ClampedArray(size * size * 4);
  const rgb = new Uint8Array(size * size * 3);
  for (let row = 0; row < size; row += 1) {
    const from = (size - 1 - row) * size * 4;
    flipped.set(rgba.subarray(from, from + size * 4), row * size * 4);
    for (let column = 0; column < size; column += 1) {
      rgb.set(rgba.subarray(from + column * 4, from + column * 4 + 3), (row * size + column) * 3);
    }
  }
  return { rgba: { data: flipped, width: size, height: size }, rgb: { data: rgb, width: size, height: size } };
}
