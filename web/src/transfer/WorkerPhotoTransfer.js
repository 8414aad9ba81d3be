import { isFile, readPixels } from '../face/pixels.js';
import workerUrl from './worker.js?worker&url';

/**
 * @typedef {Object} WorkerPhotoTransferOptions
 * @property {import('../Manifest.js').Manifest} manifest - A loaded manifest (Manifest.load()): it names the
 *   networks' files, resolved against its URL; the worker gets its JSON, and fetches it no second time.
 * @property {string|URL} wasmPaths - The folder of onnxruntime's loader and WebAssembly, ending in `/`
 *   (configureOnnxRuntime), as an absolute URL.
 * @property {function(): (Worker|Promise<Worker>)} [start] - Starts the worker (tests give a stand-in); default:
 *   the build's worker script (web/src/transfer/worker.js), from its URL on a page of the same origin, else from
 *   a blob: URL of its text (a page of another origin may not start a worker from the ExprGen server's URL).
 */

/**
 * PhotoTransfer in a Web Worker: the face pipeline, the transfer networks and the SCNN run off the page's main
 * thread, so the page's renders and input never wait on them; the same methods as PhotoTransfer, each a message
 * to the worker (TransferWorker) and its answer. A photo file goes to the worker as it is and is decoded there,
 * its pixels coming back with the reading for the page to show; a frame's pixels go as copies (a 640x480 frame
 * is 1.2 MB, copied in about a millisecond), the page keeping its own. A camera's or a video's track
 * (FaceTracker) stays the page's: each frame carries a snapshot of it, and the worker's track is adopted back
 * unless the page reset it meanwhile (a new source).
 *
 * Measured against the same networks on the main thread, headless Chromium on this project's 2-core machine
 * with software WebGL (`benchmarks/browser_transfer.mjs --rounds 10 --seconds 5`, two A/B pairs, 2026-12-24,
 * load 2.4 to 8): with the camera, the page's frames 117 against 167 ms apart and 67 against 100 (one
 * character), 300 against 283 and 133 against 833 (four); the camera's frames read a second about the same
 * with one character (5.2 and 8.4 against 5.4 and 8.8). A photo decoded in the worker rather than on the page,
 * which waits behind its renders: 262 and 502 ms against 488 and 574 (one character), 645 and 511 against 881
 * and 971 (four; two more A/B pairs, load 3.8 to 4.8). docs/face-pipeline.md, "The page's main thread".
 *
 * ```js
 * const photos = await WorkerPhotoTransfer.create({ manifest, wasmPaths: new URL('ort/', document.baseURI) });
 * const reading = await photos.read(imageData); // null: no face
 * animator.animateTo(reading.rigs.mira);
 * await photos.close(); // the worker ends
 * ```
 */
export class WorkerPhotoTransfer {
  /**
   * Starts the worker and loads the networks in it.
   *
   * @param {WorkerPhotoTransferOptions} options
   * @returns {Promise<WorkerPhotoTransfer>}
   * @throws {Error} `WorkerPhotoTransfer: ...` for bad options or a worker that cannot start; the networks'
   *   own errors (`BlazeFace: ...`, `FaceMesh: ...`, `ExpressionTransfer: ...`) when one cannot be loaded (the
   *   worker is ended then).
   */
  static async create({ manifest, wasmPaths, start = startWorker, ...rest } = {}) {
    const unknown = Object.keys(rest);
    if (unknown.length > 0) throw new Error(`WorkerPhotoTransfer: unknown option ${unknown.join(', ')}`);
    if (!manifest?.url) throw new Error('WorkerPhotoTransfer: give the loaded manifest (Manifest.load())');
    if (!wasmPaths) throw new Error('WorkerPhotoTransfer: give wasmPaths, the URL of onnxruntime\'s files (ort/)');
    let worker;
    try {
      worker = await start();
    } catch (error) {
      throw new Error(`WorkerPhotoTransfer: could not start the networks' worker: ${error.message}`, { cause: error });
    }
    const photos = new WorkerPhotoTransfer(worker, manifest);
    try {
      const { cropSize, expressivenessRange } = await photos.#call('open', [
        { manifest: manifest.toJSON(), url: manifest.url, wasmPaths: new URL(wasmPaths).href }]);
      photos.cropSize = cropSize;
      photos.expressivenessRange = expressivenessRange;
    } catch (error) {
      photos.#end(error);
      throw error;
    }
    return photos;
  }

  /**
   * Use WorkerPhotoTransfer.create().
   *
   * @param {Worker} worker - The started worker (worker.js).
   * @param {import('../Manifest.js').Manifest} manifest
   */
  constructor(worker, manifest) {
    /** The manifest the networks are described by. @type {import('../Manifest.js').Manifest} */
    this.manifest = manifest;
    /** Side of the crop the transfer networks read (48), once created. @type {number} */
    this.cropSize = 0;
    /** The expressiveness read() and transfer() take, `[lowest, highest]`, once created. @type {number[]} */
    this.expressivenessRange = [];
    this.#worker = worker;
    worker.addEventListener('message', this.#handleMessage);
    worker.addEventListener('error', this.#handleError);
    worker.addEventListener('messageerror', this.#handleError);
  }

  #worker;
  /** Message id to the call waiting on it: `{resolve, reject}`. */
  #pending = new Map();
  #nextId = 0;
  /** Why calls fail now: the worker was closed or died; null while it runs. */
  #ended = null;

  /**
   * The largest face of a picture, its expression and every character's rig (PhotoTransfer.read, in the worker).
   *
   * @param {Parameters<typeof readPixels>[0]} source - A photo file or pixels go to the worker as they are;
   *   something drawable is read into pixels here first.
   * @param {{expressiveness?: number}} [options] - As PhotoTransfer.read() takes them.
   * @returns {Promise<?import('./PhotoTransfer.js').PhotoReading>} null when the picture has no face.
   * @throws {Error} As PhotoTransfer.read() (`pixels: ...`, `ExpressionTransfer: ...`); `WorkerPhotoTransfer:
   *   ...` after close() or when the worker died.
   */
  async read(source, options = {}) {
    return this.#call('read', [await cloneable(source), options]);
  }

  /**
   * A video frame's face, tracked from the last frame, its expression and every character's rig
   * (PhotoTransfer.readForVideo, in the worker, on a snapshot of `tracker`; the track it moves to is taken back
   * unless `tracker` changed meanwhile).
   *
   * @param {Parameters<WorkerPhotoTransfer['read']>[0]} source - The frame.
   * @param {import('../face/FaceTracker.js').FaceTracker} tracker - The video's track, the page's.
   * @param {{expressiveness?: number}} [options] - As read() takes them.
   * @returns {Promise<?import('./PhotoTransfer.js').PhotoReading>} null when the frame has no face.
   * @throws {Error} As read().
   */
  async readForVideo(source, tracker, options = {}) {
    const pixels = await cloneable(source);
    const track = tracker.snapshot();
    const { reading, track: moved } = await this.#call('readForVideo', [pixels, track, options]);
    tracker.adopt(moved, track);
    return reading;
  }

  /**
   * A face read before, transferred again (PhotoTransfer.transfer, in the worker).
   *
   * @param {{crop: import('../face/align.js').Crop, landmarks: number[][]}} face - A reading's `face`.
   * @param {{expressiveness?: number}} [options] - As read() takes them.
   * @returns {Promise<import('./ExpressionTransfer.js').Transfer>}
   * @throws {Error} As PhotoTransfer.transfer(); `WorkerPhotoTransfer: ...` after close().
   */
  async transfer(face, options = {}) {
    return this.#call('transfer', [{ crop: face.crop, landmarks: face.landmarks }, options]);
  }

  /**
   * How the SCNN reads a crop against a rest crop (PhotoTransfer.perceive, in the worker).
   *
   * @param {import('../face/align.js').Crop} crop
   * @param {string|import('../face/align.js').Crop} rest
   * @returns {Promise<import('./ExpressionTransfer.js').Perception>}
   * @throws {Error} As ExpressionTransfer.perceive(); `WorkerPhotoTransfer: ...` after close().
   */
  async perceive(crop, rest) {
    return this.#call('perceive', [crop, rest]);
  }

  /**
   * How the SCNN reads a render of a shipped character (PhotoTransfer.perceiveRender, in the worker).
   *
   * @param {import('../face/warp.js').RGBImage} render
   * @param {string} character
   * @returns {Promise<import('./ExpressionTransfer.js').Perception>}
   * @throws {Error} As ExpressionTransfer.perceiveRender(); `WorkerPhotoTransfer: ...` after close().
   */
  async perceiveRender(render, character) {
    return this.#call('perceiveRender', [render, character]);
  }

  /**
   * Releases the networks and ends the worker; every call fails after this, and one still waiting fails too.
   *
   * @returns {Promise<void>}
   */
  async close() {
    if (this.#ended) return;
    try {
      await this.#call('close', []);
    } finally {
      this.#end(new Error('WorkerPhotoTransfer: the networks were closed (close())'));
    }
  }

  #handleMessage = ({ data: { id, result, error } }) => {
    const call = this.#pending.get(id);
    if (!call) return;
    this.#pending.delete(id);
    if (error === undefined) call.resolve(result);
    else call.reject(new Error(error));
  };

  #handleError = (event) => {
    event.preventDefault?.();
    const why = event.message || 'its script did not load or a message could not be read';
    this.#end(new Error(`WorkerPhotoTransfer: the networks' worker failed (${why}); reload the page`));
  };

  #call(method, args) {
    if (this.#ended) {
      const why = this.#ended.message;
      return Promise.reject(new Error(`WorkerPhotoTransfer: ${method}() after the worker ended: ${why}`));
    }
    const id = this.#nextId;
    this.#nextId += 1;
    return new Promise((resolve, reject) => {
      this.#pending.set(id, { resolve, reject });
      this.#worker.postMessage({ id, method, args });
    });
  }

  /** Ends the worker: its listeners removed, every waiting call failed with `error`. */
  #end(error) {
    if (this.#ended) return;
    this.#ended = error;
    const worker = this.#worker;
    worker.removeEventListener('message', this.#handleMessage);
    worker.removeEventListener('error', this.#handleError);
    worker.removeEventListener('messageerror', this.#handleError);
    worker.terminate();
    for (const { reject } of this.#pending.values()) reject(error);
    this.#pending.clear();
  }
}

/** A picture the worker can take: a file or pixels as they are, anything else read into pixels here. */
async function cloneable(source) {
  if (isFile(source)) return source;
  if (source?.data && Number.isInteger(source.width)) return source;
  return readPixels(source);
}

/**
 * The build's worker: from its URL where the page may start it (the same origin), else from a blob: URL of
 * its text, fetched with CORS (the widget on another site's page; the ExprGen server sends the files of
 * `embed/` with CORS). The worker's script is one file, importing nothing by a relative URL.
 */
async function startWorker() {
  const url = new URL(workerUrl, import.meta.url);
  if (url.origin === globalThis.location.origin) return new Worker(url, { type: 'module' });
  const response = await fetch(url);
  if (!response.ok) throw new Error(`${url.href}: HTTP ${response.status}`);
  const blob = new Blob([await response.text()], { type: 'text/javascript' });
  const blobUrl = URL.createObjectURL(blob);
  try {
    return new Worker(blobUrl, { type: 'module' });
  } finally {
    // The worker has its script's URL once constructed; the blob's URL is needed no longer.
    URL.revokeObjectURL(blobUrl);
  }
}
