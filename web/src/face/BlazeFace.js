import * as ort from 'onnxruntime-web';

import { toTensorData, warpAffine } from './warp.js';

const INPUT_SIZE = 128;
// MediaPipe's SSD anchors for this model: [stride, anchors per cell]; every anchor is 1x1, so only centres.
const ANCHOR_LAYERS = [[8, 2], [16, 6]];
// MediaPipe clips logits at +-100; 80 keeps exp() finite in float32 as well.
const LOGIT_LIMIT = 80;
// The second pass's tiles (tileMatrices) start every 1 / 1.5 = 2/3 of their side: neighbours overlap by a
// third. 1.5 is exact in binary, so a 3:2 photo's (length - side) / side = 2 gives its count without rounding.
const STEPS_PER_TILE = 1.5;

/**
 * @typedef {Object} Detection
 * @property {number[]} box - `[x0, y0, x1, y1]` in image pixels.
 * @property {number} score - In [0, 1].
 * @property {number[][]} keypoints - Six `[x, y]`: the person's right eye, left eye, nose tip, mouth, right
 *   ear tragion, left ear tragion.
 */

/**
 * BlazeFace short-range, MediaPipe's face detector, in an onnxruntime-web session: letterbox to 128x128,
 * run, decode the 896 anchors, merge overlaps by weighted NMS; the same on zoomed squares of the photo
 * (tileMatrices) for faces too small for the whole-photo letterbox. The twin of
 * training/exprgen/face/detector.py.
 */
export class BlazeFace {
  /**
   * @param {string|Uint8Array|ArrayBuffer} model - URL (a file path under Node) or bytes of the ONNX file.
   * @param {{minScore: number, nmsThreshold: number}} options
   * @returns {Promise<BlazeFace>}
   * @throws {Error} `BlazeFace: ...` when the model cannot be loaded.
   */
  static async create(model, { minScore, nmsThreshold }) {
    let session;
    try {
      session = await ort.InferenceSession.create(model);
    } catch (error) {
      throw new Error(`BlazeFace: could not load the detector model: ${error.message}`, { cause: error });
    }
    return new BlazeFace(session, minScore, nmsThreshold);
  }

  /**
   * @param {ort.InferenceSession} session
   * @param {number} minScore - Detections scoring lower are dropped.
   * @param {number} nmsThreshold - Detections overlapping a stronger one by this IoU are merged into it.
   */
  constructor(session, minScore, nmsThreshold) {
    /** @type {ort.InferenceSession|null} */
    this.session = session;
    /** @type {number} */
    this.minScore = minScore;
    /** @type {number} */
    this.nmsThreshold = nmsThreshold;
    /** Anchor centres in letterbox units, `[x, y]` each, in the network's output order. @type {number[][]} */
    this.anchors = anchorCentres();
  }

  /**
   * Every face in an RGB image, strongest first. The candidates of all squares are merged by one weighted
   * NMS, so a face two overlapping squares see is one detection.
   *
   * @param {import('./warp.js').RGBImage} image
   * @param {number[][][]|null} [squares] - Where to look, each a squareMatrix (the network runs once a
   *   square); the whole image letterboxed when null.
   * @returns {Promise<Detection[]>}
   */
  async detect(image, squares = null) {
    const candidates = [];
    for (const matrix of squares ?? [letterboxMatrix(image.width, image.height)]) {
      candidates.push(...await this.candidates(image, matrix));
    }
    return weightedNms(candidates, this.nmsThreshold);
  }

  /**
   * The network on the square `matrix` maps to.
   *
   * @param {import('./warp.js').RGBImage} image
   * @param {number[][]} matrix - A squareMatrix.
   * @returns {Promise<Detection[]>} Its candidates before NMS, in image pixels.
   */
  async candidates(image, matrix) {
    const samples = warpAffine(image, matrix, INPUT_SIZE, INPUT_SIZE);
    const input = new ort.Tensor('float32', toTensorData(samples, INPUT_SIZE, -1, 1), [1, 3, INPUT_SIZE, INPUT_SIZE]);
    const outputs = await this.session.run({ input });
    return this.decode(outputs.regressors.data, outputs.classificators.data, matrix);
  }

  /**
   * Raw outputs to candidates in image pixels, before NMS.
   *
   * @param {Float32Array} regressors - 896 x 16.
   * @param {Float32Array} logits - 896.
   * @param {number[][]} matrix - Maps input pixels to the image (scale and offset only).
   * @returns {Detection[]}
   */
  decode(regressors, logits, matrix) {
    const scale = matrix[0][0];
    const toImageX = (value) => value * INPUT_SIZE * scale + matrix[0][2];
    const toImageY = (value) => value * INPUT_SIZE * scale + matrix[1][2];
    const candidates = [];
    this.anchors.forEach(([anchorX, anchorY], index) => {
      const logit = Math.min(LOGIT_LIMIT, Math.max(-LOGIT_LIMIT, logits[index]));
      const score = 1 / (1 + Math.exp(-logit));
      if (!(score >= this.minScore)) return;
      const raw = Array.from(regressors.subarray(index * 16, index * 16 + 16), (value) => value / INPUT_SIZE);
      const [centreX, centreY] = [anchorX + raw[0], anchorY + raw[1]];
      const [sizeX, sizeY] = [raw[2], raw[3]];
      if (!(sizeX > 0 && sizeY > 0)) return;
      const box = [
        toImageX(centreX - sizeX / 2), toImageY(centreY - sizeY / 2),
        toImageX(centreX + sizeX / 2), toImageY(centreY + sizeY / 2),
      ];
      const keypoints = [];
      for (let k = 0; k < 6; k++) {
        keypoints.push([toImageX(anchorX + raw[4 + 2 * k]), toImageY(anchorY + raw[5 + 2 * k])]);
      }
      candidates.push({ box, score, keypoints });
    });
    return candidates;
  }

  /**
   * Releases the session; detect() fails after this.
   *
   * @returns {Promise<void>}
   */
  async close() {
    const session = this.session;
    this.session = null;
    await session?.release();
  }
}

/** @returns {number[][]} The 896 anchor centres, `[x, y]` in letterbox units (0..1). */
function anchorCentres() {
  const centres = [];
  for (const [stride, perCell] of ANCHOR_LAYERS) {
    const cells = INPUT_SIZE / stride;
    for (let y = 0; y < cells; y++) {
      for (let x = 0; x < cells; x++) {
        for (let n = 0; n < perCell; n++) centres.push([(x + 0.5) / cells, (y + 0.5) / cells]);
      }
    }
  }
  return centres;
}

/**
 * Maps the 128x128 network input to the square of `side` pixels whose top left corner is (x, y) in the
 * image (scale and offset only, as decode() needs).
 *
 * @returns {number[][]}
 */
function squareMatrix(x, y, side) {
  const scale = side / INPUT_SIZE;
  return [[scale, 0, x], [0, scale, y]];
}

/**
 * Maps the 128x128 letterbox to the image: the image fills it along its longer side, centred.
 *
 * @returns {number[][]}
 */
function letterboxMatrix(width, height) {
  const side = Math.max(width, height);
  return squareMatrix((width - side) / 2, (height - side) / 2, side);
}

/**
 * The zoomed squares of the second pass (squareMatrix each), row by row: their side is half the photo's
 * shorter side, or a quarter of its longer side if that is more; neighbours overlap by a third.
 *
 * The whole-photo letterbox shrinks a 640x480 photo 5 times, so a 60 px face reaches the network at 12 px,
 * smaller than the faces short-range BlazeFace was trained on (faces filling much of a selfie); a 240 px
 * tile shows it at 32 px. Overlapping by a third, some tile holds whole every face up to a third of its
 * side; the NMS merges what two tiles see of one face. The quarter of the longer side bounds the cost on a
 * panorama: at most 6 x 3 = 18 squares (12 for 4:3, 15 for 16:9, 9 for a square photo).
 *
 * @param {number} width
 * @param {number} height
 * @returns {number[][][]}
 */
export function tileMatrices(width, height) {
  const side = Math.max(Math.min(width, height) / 2, Math.max(width, height) / 4);
  return tileStarts(height, side).flatMap((y) => tileStarts(width, side).map((x) => squareMatrix(x, y, side)));
}

/**
 * Where tiles of `side` begin along an edge of `length`: the fewest whose starts are at most
 * side / STEPS_PER_TILE apart, the first and last flush with the ends.
 *
 * @returns {number[]}
 */
function tileStarts(length, side) {
  if (side >= length) return [(length - side) / 2];
  const steps = Math.ceil(STEPS_PER_TILE * (length - side) / side);
  return Array.from({ length: steps + 1 }, (_, i) => i * (length - side) / steps);
}

/**
 * MediaPipe's weighted NMS: the strongest box absorbs every box overlapping it by IoU >= threshold; the
 * merged box and keypoints are the score-weighted means, the score is the strongest one's.
 *
 * @param {Detection[]} candidates
 * @param {number} threshold
 * @returns {Detection[]}
 */
function weightedNms(candidates, threshold) {
  let remaining = [...candidates].sort((p, q) => q.score - p.score);
  const merged = [];
  while (remaining.length > 0) {
    const best = remaining[0];
    const cluster = remaining.filter((other) => iou(best.box, other.box) >= threshold);
    remaining = remaining.filter((other) => iou(best.box, other.box) < threshold);
    const total = cluster.reduce((sum, d) => sum + d.score, 0);
    const box = best.box.map((_, i) => cluster.reduce((sum, d) => sum + d.score * d.box[i], 0) / total);
    const keypoints = best.keypoints.map((_, k) => [0, 1].map(
      (axis) => cluster.reduce((sum, d) => sum + d.score * d.keypoints[k][axis], 0) / total,
    ));
    merged.push({ box, score: best.score, keypoints });
  }
  return merged;
}

/** Intersection over union of two `[x0, y0, x1, y1]` boxes. */
function iou(a, b) {
  const width = Math.min(a[2], b[2]) - Math.max(a[0], b[0]);
  const height = Math.min(a[3], b[3]) - Math.max(a[1], b[1]);
  if (width <= 0 || height <= 0) return 0;
  const intersection = width * height;
  return intersection / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - intersection);
}
