import { Manifest } from '../Manifest.js';
import { WorkerPhotoTransfer } from '../transfer/WorkerPhotoTransfer.js';

/** Manifest URL to its networks, loading or loaded: every widget of the page shares them. */
const loaded = new Map();

/**
 * The face and transfer networks that a manifest names, loaded once per page for every `<exprgen-character>`
 * that reads pictures with it, in a Web Worker of their own (WorkerPhotoTransfer: the page's renders never
 * wait on them); a load that failed is tried again at the next picture. Its own module, which the widget
 * imports at its first picture: the widget's script stays small, and a page whose widgets read no picture
 * never starts the worker nor loads onnxruntime-web.
 *
 * @param {string} manifestUrl - Absolute URL of the manifest.
 * @returns {Promise<WorkerPhotoTransfer>}
 * @throws {Error} `Manifest: ...`, `WorkerPhotoTransfer: ...`, or the networks' own errors when one cannot be
 *   loaded.
 */
export function loadPhotoTransfer(manifestUrl) {
  let photos = loaded.get(manifestUrl);
  if (!photos) {
    // The widget's build puts onnxruntime's loader and WebAssembly at embed/ort/ (web/vite.widget.config.js).
    const wasmPaths = new URL('./ort/', import.meta.url);
    photos = Manifest.load(manifestUrl).then((manifest) => WorkerPhotoTransfer.create({ manifest, wasmPaths }));
    loaded.set(manifestUrl, photos);
    photos.catch(() => loaded.delete(manifestUrl));
  }
  return photos;
}
