/**
 * Pixel sampling shared by every stage of the face pipeline: composite, then warp through an affine map
 * with antialiasing. The twin of training/exprgen/face/warp.py, step for step (integer compositing and box
 * sums, double-precision bilinear weights), so the browser feeds the networks the same tensors as Python.
 *
 * Coordinates are continuous: pixel (i, j) covers [j, j+1) x [i, i+1), its centre is (j + 0.5, i + 0.5).
 * A warp matrix is `[[a, b, c], [d, e, f]]` and maps output coordinates to source coordinates.
 */

/**
 * @typedef {Object} RGBImage
 * @property {Uint8Array} data - RGB, 3 bytes a pixel, row by row.
 * @property {number} width
 * @property {number} height
 */

/**
 * RGBA pixels (as `ImageData` holds them) to RGB over black, rounded: `(c * a + 127) // 255`.
 *
 * @param {{data: Uint8ClampedArray|Uint8Array, width: number, height: number}} rgba
 * @returns {RGBImage}
 */
export function compositeOverBlack({ data, width, height }) {
  const rgb = new Uint8Array(width * height * 3);
  for (let i = 0, j = 0; i < data.length; i += 4, j += 3) {
    const alpha = data[i + 3];
    for (let c = 0; c < 3; c++) rgb[j + c] = Math.floor((data[i + c] * alpha + 127) / 255);
  }
  return { data: rgb, width, height };
}

/**
 * Samples `image` at `matrix` applied to every output pixel centre; black outside the image. Where an
 * output pixel spans k >= 2 source pixels the source is first averaged over k x k blocks aligned to the
 * image origin (bilinear sampling alone aliases when it shrinks).
 *
 * @param {RGBImage} image
 * @param {number[][]} matrix - 2x3, output coordinates to source coordinates.
 * @param {number} width - Output width.
 * @param {number} height - Output height.
 * @returns {Float64Array} RGB values in [0, 255], `height * width * 3`.
 */
export function warpAffine(image, matrix, width, height) {
  const [[a, b, c], [d, e, f]] = matrix;
  const block = Math.max(1, Math.floor(Math.sqrt(Math.abs(a * e - b * d))));
  const count = width * height;
  const sx = new Float64Array(count);
  const sy = new Float64Array(count);
  let minX = Infinity;
  let minY = Infinity;
  let maxX = -Infinity;
  let maxY = -Infinity;
  for (let v = 0, i = 0; v < height; v++) {
    for (let u = 0; u < width; u++, i++) {
      // Source positions in (block-averaged) pixel-index space, where pixel centres are integers.
      sx[i] = (a * (u + 0.5) + b * (v + 0.5) + c) / block - 0.5;
      sy[i] = (d * (u + 0.5) + e * (v + 0.5) + f) / block - 0.5;
      minX = Math.min(minX, Math.floor(sx[i]));
      maxX = Math.max(maxX, Math.floor(sx[i]));
      minY = Math.min(minY, Math.floor(sy[i]));
      maxY = Math.max(maxY, Math.floor(sy[i]));
    }
  }
  const out = new Float64Array(count * 3);
  // Only the blocks the taps touch are averaged: the bounding box of (x0, y0) .. (x0 + 1, y0 + 1).
  const left = Math.max(0, minX);
  const top = Math.max(0, minY);
  const right = Math.min(Math.ceil(image.width / block), maxX + 2);
  const bottom = Math.min(Math.ceil(image.height / block), maxY + 2);
  if (right <= left || bottom <= top) return out;
  const source = boxAverage(image, block, left, top, right, bottom);
  const columns = right - left;
  const rows = bottom - top;
  const tap = (ty, tx, channel) => (ty >= 0 && ty < rows && tx >= 0 && tx < columns
    ? source[(ty * columns + tx) * 3 + channel] : 0);
  for (let i = 0; i < count; i++) {
    const x0 = Math.floor(sx[i]);
    const y0 = Math.floor(sy[i]);
    const fx = sx[i] - x0;
    const fy = sy[i] - y0;
    const tx = x0 - left;
    const ty = y0 - top;
    for (let channel = 0; channel < 3; channel++) {
      const upper = (1 - fx) * tap(ty, tx, channel) + fx * tap(ty, tx + 1, channel);
      const lower = (1 - fx) * tap(ty + 1, tx, channel) + fx * tap(ty + 1, tx + 1, channel);
      out[i * 3 + channel] = (1 - fy) * upper + fy * lower;
    }
  }
  return out;
}

/**
 * Means of the block x block tiles [left, right) x [top, bottom) (in tiles); tiles cut by the image's right
 * or bottom edge average what is there.
 *
 * @returns {Float64Array} `(bottom - top) * (right - left) * 3` values.
 */
function boxAverage(image, block, left, top, right, bottom) {
  const columns = right - left;
  const out = new Float64Array((bottom - top) * columns * 3);
  const { data, width, height } = image;
  for (let ty = top; ty < bottom; ty++) {
    const y1 = Math.min(height, (ty + 1) * block);
    for (let tx = left; tx < right; tx++) {
      const x1 = Math.min(width, (tx + 1) * block);
      let r = 0;
      let g = 0;
      let b = 0;
      for (let y = ty * block; y < y1; y++) {
        for (let x = tx * block, k = (y * width + x) * 3; x < x1; x++, k += 3) {
          r += data[k];
          g += data[k + 1];
          b += data[k + 2];
        }
      }
      const pixels = (y1 - ty * block) * (x1 - tx * block);
      const o = ((ty - top) * columns + (tx - left)) * 3;
      out[o] = r / pixels;
      out[o + 1] = g / pixels;
      out[o + 2] = b / pixels;
    }
  }
  return out;
}

/**
 * Warped RGB values in [0, 255] to an NCHW float32 tensor's data in [low, high].
 *
 * @param {Float64Array} samples - From warpAffine, `size * size * 3`.
 * @param {number} size - Side of the square.
 * @returns {Float32Array} `3 * size * size`.
 */
export function toTensorData(samples, size, low, high) {
  const plane = size * size;
  const data = new Float32Array(3 * plane);
  const factor = (high - low) / 255;
  for (let i = 0; i < plane; i++) {
    for (let c = 0; c < 3; c++) data[c * plane + i] = samples[i * 3 + c] * factor + low;
  }
  return data;
}
