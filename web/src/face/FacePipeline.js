import { alignedCrop, cropMatrix } from './align.js';
import { allOrClose } from './allOrClose.js';
import { BlazeFace, tileMatrices } from './BlazeFace.js';
import { FaceMesh } from './FaceMesh.js';
import { readPixels } from './pixels.js';
import { compositeOverBlack } from './warp.js';

/**
 * @typedef {Object} FacePipelineOptions
 * @property {string|Uint8Array|ArrayBuffer} [detectorModel=FacePipeline.DETECTOR_URL] - The detector ONNX
 *   file: URL, file path under Node, or bytes.
 * @property {string|Uint8Array|ArrayBuffer} [landmarkModel=FacePipeline.LANDMARKER_URL] - The face-mesh ONNX
 *   file; loaded only when `landmarks` is set.
 * @property {number} [cropSize=48] - Side of the aligned crop in pixels (8..1024).
 * @property {boolean} [grayscale=true] - Crop in gray (BT.601 luma, as FER2013) rather than RGB.
 * @property {boolean} [equalize=false] - Equalize the crop's histogram as Pillow's ImageOps.equalize does.
 * @property {boolean} [landmarks=false] - Also run the face mesh for 468 landmarks.
 * @property {number} [minScore=0.5] - Detections scoring lower are dropped.
 * @property {number} [nmsThreshold=0.3] - Detections overlapping a stronger one by this IoU are merged.
 * @property {boolean} [tiles=true] - When the whole photo shows no face, look again in zoomed tiles
 *   (BlazeFace.js tileMatrices): faces under 100 px in a 640x480 photo are too small for the whole-photo
 *   pass. Up to 18 more detector runs.
 */

/**
 * @typedef {Object} Face
 * @property {number[]} box - `[x0, y0, x1, y1]` in image pixels; may reach past the edge for a cut face.
 * @property {number} score - Detector confidence in [0, 1].
 * @property {number} count - How many faces the image has (this is the largest).
 * @property {number[][]} keypoints - Six `[x, y]`, the person's right eye first (BlazeFace.js).
 * @property {import('./align.js').Crop} crop - The aligned crop.
 * @property {number[][]} cropMatrix - 2x3, maps crop coordinates to image coordinates.
 * @property {number[][]|null} landmarks - 468 `[x, y, z]` when the `landmarks` option is set.
 * @property {boolean} tracked - Whether the face was tracked from the last frame (detectForVideo) rather
 *   than found by the detector.
 * @property {Object<string, number>} timings - Milliseconds each stage took (`performance.now()`):
 *   `decode` (the picture to RGB), `detect` (the detector, when it ran), `landmarks` (the face mesh, when it
 *   ran), `align` (the aligned crop); for the breakdown benchmark (benchmarks/browser_breakdown.mjs).
 */

const DEFAULTS = {
  detectorModel: '/models/face_detection_short_range.onnx',
  landmarkModel: '/models/face_landmark.onnx',
  cropSize: 48,
  grayscale: true,
  equalize: false,
  landmarks: false,
  minScore: 0.5,
  nmsThreshold: 0.3,
  tiles: true,
};

/**
 * The face pipeline in the browser: the largest face of a photo, aligned for the expression network, with
 * the same numbers as Python's FacePipeline (training/exprgen/face/pipeline.py).
 *
 * ```js
 * const pipeline = await FacePipeline.create({ equalize: true });
 * const face = await pipeline.detect(file); // null: no face found
 * const tracker = new FaceTracker();          // a video's frames, tracked (with `landmarks: true`)
 * const frameFace = await pipeline.detectForVideo(video, tracker);
 * await pipeline.close();
 * ```
 *
 * onnxruntime-web is configured through `ort.env` by the page (threads, WASM paths).
 */
export class FacePipeline {
  /** Where the server (and vite's dev server) serve the detector. @type {string} */
  static DETECTOR_URL = DEFAULTS.detectorModel;

  /** Where the server serves the face mesh. @type {string} */
  static LANDMARKER_URL = DEFAULTS.landmarkModel;

  /**
   * @param {FacePipelineOptions} [options]
   * @returns {Promise<FacePipeline>}
   * @throws {Error} `FacePipeline: ...` for a bad option; `BlazeFace: ...`, `FaceMesh: ...` when a model
   *   cannot be loaded.
   */
  static async create(options = {}) {
    const settings = { ...DEFAULTS, ...options };
    const unknown = Object.keys(options).filter((key) => !(key in DEFAULTS));
    if (unknown.length > 0) throw new Error(`FacePipeline: unknown option ${unknown.join(', ')}`);
    if (!Number.isInteger(settings.cropSize) || settings.cropSize < 8 || settings.cropSize > 1024) {
      throw new Error(`FacePipeline: cropSize must be an integer in 8..1024, not ${settings.cropSize}`);
    }
    const { minScore, nmsThreshold } = settings;
    if (!(minScore > 0 && minScore < 1) || !(nmsThreshold > 0 && nmsThreshold <= 1)) {
      throw new Error('FacePipeline: minScore must be in (0, 1) and nmsThreshold in (0, 1]');
    }
    // Side by side: each file downloads while the other's session is made.
    const [detector, mesh] = await allOrClose([
      BlazeFace.create(settings.detectorModel, settings),
      settings.landmarks ? FaceMesh.create(settings.landmarkModel) : null,
    ]);
    return new FacePipeline(settings, detector, mesh);
  }

  /**
   * Use FacePipeline.create().
   *
   * @param {Required<FacePipelineOptions>} options
   * @param {BlazeFace} detector
   * @param {FaceMesh|null} mesh
   */
  constructor(options, detector, mesh) {
    /** The options in force, defaults filled in. @type {Required<FacePipelineOptions>} */
    this.options = options;
    /** @type {BlazeFace|null} */
    this.detector = detector;
    /** @type {FaceMesh|null} */
    this.mesh = mesh;
  }

  /**
   * The largest face of an image: the detector on the whole image (and on zoomed tiles when it finds none).
   *
   * @param {Parameters<typeof readPixels>[0]} source - A photo file, something drawable, or RGBA pixels.
   * @returns {Promise<Face|null>} null when no face is found.
   * @throws {Error} `FacePipeline: ...` after close(); `pixels: ...` for an image that cannot be read.
   */
  async detect(source) {
    if (!this.detector) throw new Error('FacePipeline: detect() after close()');
    const timings = {};
    const image = await this.#image(source, timings);
    const found = await this.#detect(image, timings);
    if (found === null) return null;
    const face = await this.#face(image, found.detection, found.count, timings);
    return { ...face, tracked: false };
  }

  /**
   * The face of a video frame, tracked from the last frame as MediaPipe does on video: the face mesh of the
   * last frame gives this frame's face region (FaceTracker), and the detector runs only when no face is
   * tracked, when the mesh loses it, and every `redetectEvery` frames. Needs the `landmarks` option.
   *
   * @param {Parameters<typeof readPixels>[0]} source - The frame: something drawable or RGBA pixels.
   * @param {import('./FaceTracker.js').FaceTracker} tracker - The video's track, one per video or camera
   *   (reset() it when the source changes).
   * @returns {Promise<Face|null>} null when no face is found; on a tracked frame, `count` is the detector's
   *   when it last ran.
   * @throws {Error} `FacePipeline: ...` after close() or without landmarks; `pixels: ...` for a frame that
   *   cannot be read.
   */
  async detectForVideo(source, tracker) {
    if (!this.detector) throw new Error('FacePipeline: detectForVideo() after close()');
    if (!this.mesh) throw new Error('FacePipeline: detectForVideo() tracks with the face mesh; create it with `landmarks: true`');
    const timings = {};
    const image = await this.#image(source, timings);
    const region = tracker.region();
    if (region !== null) {
      const began = performance.now();
      const { landmarks, presence } = await this.mesh.landmarks(image, region);
      timings.landmarks = performance.now() - began;
      const detection = tracker.tracked(landmarks, presence);
      if (detection !== null) return { ...this.#align(image, detection, tracker.faces, landmarks, timings), tracked: true };
    }
    const found = await this.#detect(image, timings);
    if (found === null) {
      tracker.reset();
      return null;
    }
    const face = await this.#face(image, found.detection, found.count, timings);
    tracker.detected(found.detection, face.landmarks, found.count);
    return { ...face, tracked: false };
  }

  /** The source as RGB over black; `timings.decode` the milliseconds. */
  async #image(source, timings) {
    const began = performance.now();
    const image = compositeOverBlack(await readPixels(source));
    timings.decode = performance.now() - began;
    return image;
  }

  /** The largest detection and how many faces there are, or null; `timings.detect` the milliseconds. */
  async #detect(image, timings) {
    const began = performance.now();
    let detections = await this.detector.detect(image);
    if (detections.length === 0 && this.options.tiles) {
      detections = await this.detector.detect(image, tileMatrices(image.width, image.height));
    }
    timings.detect = performance.now() - began;
    if (detections.length === 0) return null;
    const area = ({ box }) => (box[2] - box[0]) * (box[3] - box[1]);
    const largest = detections.reduce((best, detection) => (area(detection) > area(best) ? detection : best));
    return { detection: largest, count: detections.length };
  }

  /** A detection's face: its landmarks (with the `landmarks` option) and its crop. */
  async #face(image, detection, count, timings) {
    let landmarks = null;
    if (this.mesh) {
      const began = performance.now();
      ({ landmarks } = await this.mesh.landmarks(image, detection));
      timings.landmarks = performance.now() - began;
    }
    return this.#align(image, detection, count, landmarks, timings);
  }

  /** The Face of a detection, its aligned crop made; `timings.align` the milliseconds. */
  #align(image, detection, count, landmarks, timings) {
    const began = performance.now();
    const { cropSize, grayscale, equalize } = this.options;
    const matrix = cropMatrix(detection.keypoints, cropSize);
    const crop = alignedCrop(image, matrix, cropSize, grayscale, equalize);
    timings.align = performance.now() - began;
    return {
      box: detection.box,
      score: detection.score,
      count,
      keypoints: detection.keypoints,
      crop,
      cropMatrix: matrix,
      landmarks,
      timings,
    };
  }

  /**
   * Releases the networks; detect() fails after this.
   *
   * @returns {Promise<void>}
   */
  async close() {
    const { detector, mesh } = this;
    this.detector = null;
    this.mesh = null;
    await Promise.all([detector?.close(), mesh?.close()]);
  }
}
