import { FaceTracker } from '../face/FaceTracker.js';
import { Manifest } from '../Manifest.js';
import { configureOnnxRuntime } from './configureOnnxRuntime.js';
import { PhotoTransfer } from './PhotoTransfer.js';

/** The PhotoTransfer methods a page may call, each `(...args)` as PhotoTransfer takes them. */
const METHODS = ['read', 'transfer', 'perceive', 'perceiveRender'];

/**
 * The worker's side of WorkerPhotoTransfer: one PhotoTransfer (the face pipeline, the transfer networks and
 * the SCNN) in a Web Worker, driven by the page's messages. Each message is `{id, method, args}`; each reply
 * `{id, result}` or `{id, error}` (the error's message, as the networks wrote it), in any order.
 *
 * - `open` (`{manifest, url, wasmPaths}`: the manifest's JSON and URL, onnxruntime's folder) loads the networks
 *   and answers `{cropSize, expressivenessRange}`; every other method waits for it.
 * - `read`, `transfer`, `perceive`, `perceiveRender`: PhotoTransfer's, with its arguments and result.
 * - `readForVideo` (`pixels, track, options`, `track` a FaceTracker snapshot): answers `{reading, track}`, the
 *   track moved on by the frame, for the page's FaceTracker to adopt.
 * - `close` releases the networks; the page then ends the worker.
 *
 * ```js
 * // web/src/transfer/worker.js, the worker's script
 * new TransferWorker(self).listen();
 * ```
 */
export class TransferWorker {
  /**
   * @param {{postMessage: function(Object): void, addEventListener: Function, removeEventListener: Function}} scope
   *   The worker's global scope (`self`), or a stand-in for tests.
   * @param {function({manifest: Manifest, wasmPaths: string}): Promise<PhotoTransfer>} [open] - Loads the
   *   networks (tests give fakes); default: onnxruntime configured, then PhotoTransfer.create().
   */
  constructor(scope, open = openPhotoTransfer) {
    this.#scope = scope;
    this.#open = open;
  }

  #scope;
  #open;
  /** The networks as they load; null before `open`. */
  #photos = null;

  /** Answers the page's messages until stop(). */
  listen() {
    this.#scope.addEventListener('message', this.#handleMessage);
  }

  /** Stops answering. */
  stop() {
    this.#scope.removeEventListener('message', this.#handleMessage);
  }

  #handleMessage = async ({ data: { id, method, args } }) => {
    try {
      this.#scope.postMessage({ id, result: await this.#call(method, args) });
    } catch (error) {
      this.#scope.postMessage({ id, error: error?.message ?? String(error) });
    }
  };

  async #call(method, args) {
    if (method === 'open') {
      const { manifest, url, wasmPaths } = args[0];
      if (this.#photos) throw new Error('TransferWorker: open twice; one worker holds one set of networks');
      this.#photos = this.#open({ manifest: new Manifest(manifest, url), wasmPaths });
      this.#photos.catch(() => { this.#photos = null; });
      const { cropSize, expressivenessRange } = await this.#photos;
      return { cropSize, expressivenessRange };
    }
    if (!this.#photos) throw new Error(`TransferWorker: ${method}() before the networks were opened`);
    const photos = await this.#photos;
    if (method === 'close') return photos.close();
    if (method === 'readForVideo') {
      const [pixels, track, options] = args;
      const tracker = FaceTracker.fromSnapshot(track);
      const reading = await photos.readForVideo(pixels, tracker, options);
      return { reading, track: tracker.snapshot() };
    }
    if (!METHODS.includes(method)) throw new Error(`TransferWorker: unknown method ${JSON.stringify(method)}`);
    return photos[method](...args);
  }
}

/** The worker's networks: onnxruntime pointed at its files, then the manifest's networks loaded. */
function openPhotoTransfer({ manifest, wasmPaths }) {
  configureOnnxRuntime(wasmPaths);
  return PhotoTransfer.create({ manifest });
}
