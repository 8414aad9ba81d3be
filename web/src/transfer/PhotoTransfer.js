import { FacePipeline } from '../face/FacePipeline.js';
import { ExpressionTransfer } from './ExpressionTransfer.js';

/**
 * @typedef {Object} PhotoTransferOptions
 * @property {import('../Manifest.js').Manifest} manifest - A loaded manifest (Manifest.load()): it names the
 *   face networks' and the transfer networks' files, resolved against its URL.
 * @property {?ExpressionTransfer} [transfer=null] - Transfer networks to use (a page that also reads renders
 *   shares them); null: loaded from the manifest, and closed by close().
 */

/**
 * @typedef {Object} PhotoReading
 * @property {import('../face/FacePipeline.js').Face} face - The largest face, with its crop and landmarks.
 * @property {Object<string, number>} expression - Class to probability (the HCNN's reading of the face).
 * @property {Object<string, Object<string, number>>} rigs - Character to rig: what each character shows.
 */

/**
 * A picture to the expression of its largest face and every character's rig for it, in the page: the face
 * pipeline (with landmarks) and then the transfer networks, as `exprgen transfer` runs them.
 *
 * ```js
 * const photos = await PhotoTransfer.create({ manifest });
 * const reading = await photos.read(file); // null: no face
 * animator.animateTo(reading.rigs.mira);
 * await photos.close();
 * ```
 *
 * onnxruntime-web is configured through `ort.env` by the page (threads, WASM paths).
 */
export class PhotoTransfer {
  /**
   * @param {PhotoTransferOptions} options
   * @returns {Promise<PhotoTransfer>}
   * @throws {Error} `PhotoTransfer: ...` for bad options; the networks' own errors (`BlazeFace: ...`,
   *   `FaceMesh: ...`, `ExpressionTransfer: ...`, `Manifest: ...`) when one cannot be loaded.
   */
  static async create({ manifest, transfer = null, ...rest } = {}) {
    const unknown = Object.keys(rest);
    if (unknown.length > 0) throw new Error(`PhotoTransfer: unknown option ${unknown.join(', ')}`);
    if (!manifest) throw new Error('PhotoTransfer: give the loaded manifest (Manifest.load())');
    const url = (name) => manifest.fileUrl(manifest.network(name));
    const pipeline = await FacePipeline.create({
      detectorModel: url('face-detector'),
      landmarkModel: url('face-landmarker'),
      landmarks: true,
    });
    if (transfer) return new PhotoTransfer(pipeline, transfer, false);
    try {
      return new PhotoTransfer(pipeline, await ExpressionTransfer.create({ manifest }), true);
    } catch (error) {
      await pipeline.close();
      throw error;
    }
  }

  /**
   * Use PhotoTransfer.create().
   *
   * @param {FacePipeline} pipeline
   * @param {ExpressionTransfer} transfer
   * @param {boolean} ownsTransfer - Whether close() closes the transfer networks too.
   */
  constructor(pipeline, transfer, ownsTransfer) {
    /** The transfer networks (for the characters they drive, say). @type {ExpressionTransfer} */
    this.transfer = transfer;
    this.#pipeline = pipeline;
    this.#ownsTransfer = ownsTransfer;
  }

  #pipeline;
  #ownsTransfer;

  /**
   * The largest face of a picture, its expression and every character's rig.
   *
   * @param {Parameters<FacePipeline['detect']>[0]} source - A photo file, something drawable, or RGBA pixels.
   * @param {{expressiveness?: number}} [options] - `expressiveness` (default 1): how strongly the characters
   *   show the face's expression, as ExpressionTransfer.transfer() takes it.
   * @returns {Promise<?PhotoReading>} null when the picture has no face.
   * @throws {Error} `pixels: ...` for a picture that cannot be read; `FacePipeline: ...` after close();
   *   `ExpressionTransfer: ...` for an expressiveness out of range.
   */
  async read(source, options = {}) {
    return this.#transferFace(await this.#pipeline.detect(source), options);
  }

  /**
   * A video frame's face, tracked from the last frame (FacePipeline.detectForVideo), its expression and
   * every character's rig.
   *
   * @param {Parameters<FacePipeline['detectForVideo']>[0]} source - The frame.
   * @param {import('../face/FaceTracker.js').FaceTracker} tracker - The video's track.
   * @param {{expressiveness?: number}} [options] - As read() takes them.
   * @returns {Promise<?PhotoReading>} null when the frame has no face.
   * @throws {Error} As read().
   */
  async readForVideo(source, tracker, options = {}) {
    return this.#transferFace(await this.#pipeline.detectForVideo(source, tracker), options);
  }

  /** A face's reading; the face's `timings` gain `transfer`, the milliseconds of the transfer network. */
  async #transferFace(face, { expressiveness = 1 }) {
    if (face === null) return null;
    const began = performance.now();
    const { expression, rigs } = await this.transfer.transfer(face.crop, face.landmarks, { expressiveness });
    face.timings.transfer = performance.now() - began;
    return { face, expression, rigs };
  }

  /**
   * Releases the face pipeline, and the transfer networks if create() loaded them; read() fails after this.
   *
   * @returns {Promise<void>}
   */
  async close() {
    await Promise.all([this.#pipeline.close(), this.#ownsTransfer ? this.transfer.close() : null]);
  }
}
