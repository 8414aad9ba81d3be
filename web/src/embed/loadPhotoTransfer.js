import { Manifest } from '../Manifest.js';
import { configureOnnxRuntime } from '../transfer/configureOnnxRuntime.js';
import { PhotoTransfer } from '../transfer/PhotoTransfer.js';

// The widget's build puts onnxruntime's loader and WebAssembly at embed/ort/ (web/vite.widget.config.js).
configureOnnxRuntime(new URL('./ort/', import.meta.url));

/** Manifest URL to its networks, loading or loaded: every widget of the page shares them. */
const loaded = new Map();

/**
 * The face and transfer networks that a manifest names, loaded once per page for every `<exprgen-character>`
 * that reads pictures with it; a load that failed is tried again at the next picture. Its own module, which
 * the widget imports at its first picture: the widget's script stays small, and a page whose widgets read no
 * picture never loads onnxruntime-web.
 *
 * @param {string} manifestUrl - Absolute URL of the manifest.
 * @returns {Promise<PhotoTransfer>}
 * @throws {Error} `Manifest: ...`, or the networks' own errors when one cannot be loaded.
 */
export function loadPhotoTransfer(manifestUrl) {
  let photos = loaded.get(manifestUrl);
  if (!photos) {
    photos = Manifest.load(manifestUrl).then((manifest) => PhotoTransfer.create({ manifest }));
    loaded.set(manifestUrl, photos);
    photos.catch(() => loaded.delete(manifestUrl));
  }
  return photos;
}
