/**
 * Whatever image a page has, as RGBA pixels: the browser decodes (applying EXIF orientation, as Python's
 * loader does), a canvas reads the pixels back. Under Node, pass the pixels themselves.
 */

import { declaredImageSize } from './imageHeader.js';

/** The same limit as Python's loader (training/exprgen/face/images.py): larger is more likely a bomb. */
export const MAX_PIXELS = 50_000_000;

const UNDECODABLE = 'pixels: the browser cannot decode this file as an image; give a JPEG, PNG or WebP photo';

/**
 * @typedef {Object} RGBAPixels
 * @property {Uint8ClampedArray|Uint8Array} data - RGBA, 4 bytes a pixel, row by row, not premultiplied.
 * @property {number} width
 * @property {number} height
 */

/**
 * Whether `source` is a file (a `Blob` or `File`) that readPixels() decodes.
 *
 * @param {*} source
 * @returns {boolean}
 */
export function isFile(source) {
  return typeof Blob !== 'undefined' && source instanceof Blob;
}

/**
 * @param {Blob|ImageBitmap|HTMLImageElement|HTMLVideoElement|HTMLCanvasElement|OffscreenCanvas|RGBAPixels} source
 *   A photo file (`Blob`, `File`), something drawable, or pixels (an `ImageData` is RGBAPixels).
 * @returns {Promise<RGBAPixels>}
 * @throws {Error} `pixels: ...` for a file the browser cannot decode, an empty or oversized image.
 */
export async function readPixels(source) {
  if (source?.data && Number.isInteger(source.width) && Number.isInteger(source.height)) {
    if (source.data.length !== source.width * source.height * 4) {
      throw new Error(`pixels: ${source.width}x${source.height} RGBA needs ${source.width * source.height * 4} bytes, `
        + `not ${source.data.length}`);
    }
    return checkSize(source);
  }
  if (isFile(source)) {
    // The size its header declares first: a decompression bomb (a small file of a huge image) is refused
    // before anything allocates its pixels. A format imageHeader.js does not read is checked once decoded.
    const declared = await declaredImageSize(source);
    if (declared) checkSize(declared);
    let bitmap;
    try {
      bitmap = await createImageBitmap(source, { imageOrientation: 'from-image', premultiplyAlpha: 'none' });
    } catch (error) {
      throw new Error(UNDECODABLE, { cause: error });
    }
    try {
      return draw(bitmap, bitmap.width, bitmap.height);
    } finally {
      bitmap.close();
    }
  }
  const width = source?.naturalWidth ?? source?.videoWidth ?? source?.width;
  const height = source?.naturalHeight ?? source?.videoHeight ?? source?.height;
  if (!Number.isInteger(width) || !Number.isInteger(height)) {
    throw new Error('pixels: expected a Blob, an image, video or canvas element, an ImageBitmap or RGBA pixels');
  }
  return draw(source, width, height);
}

function draw(drawable, width, height) {
  checkSize({ width, height });
  const canvas = new OffscreenCanvas(width, height);
  const context = canvas.getContext('2d', { willReadFrequently: true });
  context.drawImage(drawable, 0, 0);
  return context.getImageData(0, 0, width, height);
}

function checkSize(pixels) {
  const { width, height } = pixels;
  if (width < 1 || height < 1) throw new Error(`pixels: the image is empty (${width}x${height})`);
  if (width * height > MAX_PIXELS) {
    throw new Error(`pixels: the image is ${width}x${height} pixels, over the limit of ${MAX_PIXELS / 1e6} `
      + 'megapixels; scale it down');
  }
  return pixels;
}
