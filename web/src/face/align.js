/**
 * Alignment: a similarity transform (rotation, uniform scale, shift) from the detector's eyes and mouth to
 * where they sit in a FER2013 image, so photo crops look like the images the expression network learns
 * from. The twin of training/exprgen/face/align.py (its constants are explained there).
 */

import { warpAffine } from './warp.js';

/** Keypoints used: both eyes and the mouth (the nose tip moves with head yaw far more). */
const ALIGN_KEYPOINTS = [0, 1, 3];
/** Where those keypoints sit in a FER2013 image, as fractions of its side. */
const TEMPLATE = [[0.322, 0.386], [0.678, 0.386], [0.5, 0.768]];
/** ITU-R BT.601 luma, as FER2013's gray images use. */
const LUMA = [0.299, 0.587, 0.114];

/**
 * @typedef {Object} Crop
 * @property {Uint8Array} data - Row by row, `channels` bytes a pixel.
 * @property {number} width
 * @property {number} height
 * @property {number} channels - 1 (gray) or 3 (RGB).
 */

/**
 * The 2x3 similarity that maps source points onto target points with the least squared error.
 *
 * @param {number[][]} source - `[x, y]` points.
 * @param {number[][]} target - As many `[x, y]` points.
 * @returns {number[][]}
 */
export function similarityMatrix(source, target) {
  const mean = (points, axis) => points.reduce((sum, point) => sum + point[axis], 0) / points.length;
  const [sx, sy, tx, ty] = [mean(source, 0), mean(source, 1), mean(target, 0), mean(target, 1)];
  let norm = 0;
  let a = 0;
  let b = 0;
  source.forEach(([x, y], i) => {
    const [px, py, qx, qy] = [x - sx, y - sy, target[i][0] - tx, target[i][1] - ty];
    norm += px * px + py * py;
    a += px * qx + py * qy;
    b += px * qy - py * qx;
  });
  a /= norm;
  b /= norm;
  return [
    [a, -b, tx - (a * sx - b * sy)],
    [b, a, ty - (b * sx + a * sy)],
  ];
}

/**
 * Maps the size x size aligned crop to the image.
 *
 * @param {number[][]} keypoints - The detector's six `[x, y]`.
 * @param {number} size - Side of the crop.
 * @returns {number[][]}
 */
export function cropMatrix(keypoints, size) {
  return similarityMatrix(
    TEMPLATE.map(([x, y]) => [x * size, y * size]),
    ALIGN_KEYPOINTS.map((index) => keypoints[index]),
  );
}

/**
 * The aligned crop.
 *
 * @param {import('./warp.js').RGBImage} image
 * @param {number[][]} matrix - From cropMatrix.
 * @param {number} size
 * @param {boolean} grayscale - BT.601 luma instead of RGB.
 * @param {boolean} equalize - Spread the histogram (equalizeHistogram).
 * @returns {Crop}
 */
export function alignedCrop(image, matrix, size, grayscale, equalize) {
  const samples = warpAffine(image, matrix, size, size);
  const channels = grayscale ? 1 : 3;
  const data = new Uint8Array(size * size * channels);
  const round = (value) => Math.min(255, Math.max(0, Math.floor(value + 0.5)));
  for (let i = 0; i < size * size; i++) {
    const [r, g, b] = samples.subarray(i * 3, i * 3 + 3);
    if (grayscale) data[i] = round(LUMA[0] * r + LUMA[1] * g + LUMA[2] * b);
    else data.set([round(r), round(g), round(b)], i * 3);
  }
  const crop = { data, width: size, height: size, channels };
  return equalize ? equalizeHistogram(crop) : crop;
}

/**
 * Histogram equalisation with the arithmetic of Pillow's ImageOps.equalize (how FER2013's train split was
 * made), each channel on its own.
 *
 * @param {Crop} crop
 * @returns {Crop} A new crop.
 */
export function equalizeHistogram({ data, width, height, channels }) {
  const out = new Uint8Array(data.length);
  for (let channel = 0; channel < channels; channel++) {
    const histogram = new Array(256).fill(0);
    for (let i = channel; i < data.length; i += channels) histogram[data[i]]++;
    let last = 255;
    while (histogram[last] === 0) last--;
    const step = Math.floor((data.length / channels - histogram[last]) / 255);
    const lut = new Uint8Array(256);
    for (let level = 0, before = 0; level < 256; before += histogram[level], level++) {
      lut[level] = step === 0 ? level : Math.min(255, Math.floor((before + Math.floor(step / 2)) / step));
    }
    for (let i = channel; i < data.length; i += channels) out[i] = lut[data[i]];
  }
  return { data: out, width, height, channels };
}
