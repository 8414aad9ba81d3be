import * as ort from 'onnxruntime-web';

import { toTensorData, warpAffine } from './warp.js';

const INPUT_SIZE = 192;
const ROI_SCALE = 1.5;
const LANDMARK_COUNT = 468;

/**
 * MediaPipe's face mesh in an onnxruntime-web session: 468 landmarks of one detected face. The region of
 * interest is the detection box's centre, a square of 1.5 times its longer side, turned so that the eyes
 * are level. The twin of training/exprgen/face/landmarks.py.
 */
export class FaceMesh {
  /**
   * @param {string|Uint8Array|ArrayBuffer} model - URL (a file path under Node) or bytes of the ONNX file.
   * @returns {Promise<FaceMesh>}
   * @throws {Error} `FaceMesh: ...` when the model cannot be loaded.
   */
  static async create(model) {
    let session;
    try {
      session = await ort.InferenceSession.create(model);
    } catch (error) {
      throw new Error(`FaceMesh: could not load the landmark model: ${error.message}`, { cause: error });
    }
    return new FaceMesh(session);
  }

  /** @param {ort.InferenceSession} session */
  constructor(session) {
    /** @type {ort.InferenceSession|null} */
    this.session = session;
  }

  /**
   * The landmarks of one face, and how surely the region shows one.
   *
   * @param {import('./warp.js').RGBImage} image
   * @param {import('./BlazeFace.js').Detection} detection - The face's region: a detection, or one that
   *   FaceTracker moved with the last frame's landmarks.
   * @returns {Promise<{landmarks: number[][], presence: number}>} `landmarks`: 468 `[x, y, z]` in image
   *   pixels, z on the x scale, smaller towards the camera; `presence`: the probability (0..1) that the
   *   region holds a face (the network's face flag), which tells a tracked face from a lost one.
   */
  async landmarks(image, detection) {
    const matrix = roiMatrix(detection);
    const samples = warpAffine(image, matrix, INPUT_SIZE, INPUT_SIZE);
    const input = new ort.Tensor('float32', toTensorData(samples, INPUT_SIZE, 0, 1), [1, 3, INPUT_SIZE, INPUT_SIZE]);
    const { landmarks, face_flag: flag } = await this.session.run({ input });
    const [[a, b, c], [d, e, f]] = matrix;
    const zScale = Math.hypot(a, d);
    const points = [];
    for (let i = 0; i < LANDMARK_COUNT; i++) {
      const [x, y, z] = landmarks.data.subarray(i * 3, i * 3 + 3);
      points.push([x * a + y * b + c, x * d + y * e + f, z * zScale]);
    }
    // The flag is a logit: MediaPipe's graph puts it through a sigmoid.
    return { landmarks: points, presence: 1 / (1 + Math.exp(-flag.data[0])) };
  }

  /**
   * Releases the session; landmarks() fails after this.
   *
   * @returns {Promise<void>}
   */
  async close() {
    const session = this.session;
    this.session = null;
    await session?.release();
  }
}

/**
 * Maps the 192x192 crop to the image: centred on the box, its x axis along the eye line.
 *
 * @param {import('./BlazeFace.js').Detection} detection
 * @returns {number[][]}
 */
function roiMatrix({ box, keypoints }) {
  const [rightEye, leftEye] = keypoints;
  const angle = Math.atan2(leftEye[1] - rightEye[1], leftEye[0] - rightEye[0]);
  const side = ROI_SCALE * Math.max(box[2] - box[0], box[3] - box[1]);
  const scale = side / INPUT_SIZE;
  const cos = scale * Math.cos(angle);
  const sin = scale * Math.sin(angle);
  const centreX = (box[0] + box[2]) / 2;
  const centreY = (box[1] + box[3]) / 2;
  const half = INPUT_SIZE / 2;
  return [
    [cos, -sin, centreX - cos * half + sin * half],
    [sin, cos, centreY - sin * half - cos * half],
  ];
}
