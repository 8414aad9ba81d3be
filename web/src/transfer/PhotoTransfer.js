import { FacePipeline } from '../face/FacePipeline.js';
import { allOrClose } from '../face/allOrClose.js';
import { isFile, readPixels } from '../face/pixels.js';
import { ExpressionTransfer } from './ExpressionTransfer.js';

/**
 * @typedef {Object} PhotoTransferOptions
 * @property {import('../Manifest.js').Manifest} manifest - A loaded manifest (Manifest.load()): it names the
 *   face networks' and the transfer networks' files, resolved against its URL.
 */

/**
 * @typedef {Object} PhotoReading
 * @property {import('../face/FacePipeline.js').Face} face - The largest face, with its crop and landmarks.
 * @property {Object<string, number>} expression - Class to probability (the HCNN's reading of the face).
 * @property {Object<string, Object<string, number>>} rigs - Character to rig: what each character shows.
 * @property {ImageData} [pixels] - The picture as decoded, when read() was given a file: the page that gave it
 *   shows these (in a worker, the file is decoded there, off the page's main thread, and only once).
 */

/**
 * A picture to the expression of its largest face and every character's rig for it: the face pipeline (with
 * landmarks) and then the transfer networks, as `exprgen transfer` runs them; and the SCNN's readings of
 * renders, on the same networks. The page runs it in a worker (WorkerPhotoTransfer, the same methods), so
 * that its renders never wait on the networks; Node's tests run it as it is.
 *
 * ```js
 * const photos = await PhotoTransfer.create({ manifest });
 * const reading = await photos.read(file); // null: no face
 * animator.animateTo(reading.rigs.mira);
 * const { rigs } = await photos.transfer(reading.face, { expressiveness: 1.5 }); // a slider moved
 * await photos.close();
 * ```
 *
 * onnxruntime-web is configured through `ort.env` by whoever runs it (threads, WASM paths).
 */
export class PhotoTransfer {
  /**
   * @param {PhotoTransferOptions} options
   * @returns {Promise<PhotoTransfer>}
   * @throws {Error} `PhotoTransfer: ...` for bad options; the networks' own errors (`BlazeFace: ...`,
   *   `FaceMesh: ...`, `ExpressionTransfer: ...`, `Manifest: ...`) when one cannot be loaded.
   */
  static async create({ manifest, ...rest } = {}) {
    const unknown = Object.keys(rest);
    if (unknown.length > 0) throw new Error(`PhotoTransfer: unknown option ${unknown.join(', ')}`);
    if (!manifest) throw new Error('PhotoTransfer: give the loaded manifest (Manifest.load())');
    const url = (name) => manifest.fileUrl(manifest.network(name));
    // The face networks and the transfer network load side by side (allOrClose: all of them, or none kept).
    const [pipeline, transfer] = await allOrClose([
      FacePipeline.create({
        detectorModel: url('face-detector'),
        landmarkModel: url('face-landmarker'),
        landmarks: true,
      }),
      ExpressionTransfer.create({ manifest }),
    ]);
    return new PhotoTransfer(pipeline, transfer);
  }

  /**
   * Use PhotoTransfer.create().
   *
   * @param {FacePipeline} pipeline
   * @param {ExpressionTransfer} transfer
   */
  constructor(pipeline, transfer) {
    /** The manifest the networks are described by. @type {import('../Manifest.js').Manifest} */
    this.manifest = transfer.manifest;
    /** Side of the crop the transfer networks read (48). @type {number} */
    this.cropSize = transfer.cropSize;
    /**
     * The expressiveness read() and transfer() take, `[lowest, highest]` (1 is the trained strength).
     *
     * @type {number[]}
     */
    this.expressivenessRange = transfer.expressivenessRange;
    this.#pipeline = pipeline;
    this.#transfer = transfer;
  }

  #pipeline;
  #transfer;

  /**
   * The largest face of a picture, its expression and every character's rig.
   *
   * @param {Parameters<FacePipeline['detect']>[0]} source - A photo file, something drawable, or RGBA pixels.
   * @param {{expressiveness?: number}} [options] - `expressiveness` (default 1): how strongly the characters
   *   show the face's expression, as ExpressionTransfer.transfer() takes it.
   * @returns {Promise<?PhotoReading>} null when the picture has no face; a file's reading has its `pixels`.
   * @throws {Error} `pixels: ...` for a picture that cannot be read; `FacePipeline: ...` after close();
   *   `ExpressionTransfer: ...` for an expressiveness out of range.
   */
  async read(source, options = {}) {
    if (!isFile(source)) return this.#transferFace(await this.#pipeline.detect(source), options);
    const began = performance.now();
    const pixels = await readPixels(source);
    const decode = performance.now() - began;
    const reading = await this.#transferFace(await this.#pipeline.detect(pixels), options);
    if (reading === null) return null;
    reading.face.timings.decode += decode;
    return { ...reading, pixels };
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

  /**
   * A face read before, transferred again (at another expressiveness, say).
   *
   * @param {{crop: import('../face/align.js').Crop, landmarks: number[][]}} face - A reading's `face`.
   * @param {{expressiveness?: number}} [options] - As read() takes them.
   * @returns {Promise<import('./ExpressionTransfer.js').Transfer>} Its expression and every character's rig.
   * @throws {Error} `ExpressionTransfer: ...` for an expressiveness out of range, or after close().
   */
  async transfer(face, { expressiveness = 1 } = {}) {
    return this.#transfer.transfer(face.crop, face.landmarks, { expressiveness });
  }

  /**
   * How the SCNN reads a crop against a rest crop (ExpressionTransfer.perceive).
   *
   * @param {import('../face/align.js').Crop} crop
   * @param {string|import('../face/align.js').Crop} rest
   * @returns {Promise<import('./ExpressionTransfer.js').Perception>}
   * @throws {Error} `ExpressionTransfer: ...`, as ExpressionTransfer.perceive() throws.
   */
  async perceive(crop, rest) {
    return this.#transfer.perceive(crop, rest);
  }

  /**
   * How the SCNN reads a render of a shipped character (ExpressionTransfer.perceiveRender).
   *
   * @param {import('../face/warp.js').RGBImage} render
   * @param {string} character
   * @returns {Promise<import('./ExpressionTransfer.js').Perception>}
   * @throws {Error} `ExpressionTransfer: ...`, as ExpressionTransfer.perceiveRender() throws.
   */
  async perceiveRender(render, character) {
    return this.#transfer.perceiveRender(render, character);
  }

  /** A face's reading; the face's `timings` gain `transfer`, the milliseconds of the transfer network. */
  async #transferFace(face, options) {
    if (face === null) return null;
    const began = performance.now();
    const { expression, rigs } = await this.transfer(face, options);
    face.timings.transfer = performance.now() - began;
    return { face, expression, rigs };
  }

  /**
   * Releases the networks; read() and the others fail after this.
   *
   * @returns {Promise<void>}
   */
  async close() {
    await Promise.all([this.#pipeline.close(), this.#transfer.close()]);
  }
}
