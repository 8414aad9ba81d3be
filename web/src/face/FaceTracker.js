import { similarityMatrix } from './align.js';

/**
 * Face-mesh landmarks that hold still while the face changes expression (forehead, nose ridge, eye corners,
 * temples, the sides of the face): how they move from one frame to the next is how the head moved. The mouth,
 * jaw, lids and brows are left out, so that an open mouth does not read as the face growing.
 */
export const RIGID_LANDMARKS = [10, 151, 9, 168, 6, 197, 195, 5, 4, 33, 133, 362, 263, 127, 356, 234, 454];

/**
 * @typedef {Object} FaceTrackerOptions
 * @property {number} [redetectEvery=30] - The detector runs again after this many tracked frames (about a
 *   second of camera), so that a face that came into view beside the tracked one, or a track that drifted,
 *   is corrected; at least 1.
 * @property {number} [minPresence=0.5] - A tracked frame whose face mesh is less sure than this that its
 *   region holds a face (FaceMesh's `presence`) has lost the face; the detector looks for it on that frame.
 */

const DEFAULTS = { redetectEvery: 30, minPresence: 0.5 };

/**
 * Follows one face from frame to frame as MediaPipe's face landmarker does on video: the face mesh of one
 * frame gives the next frame's face region, so the detector runs only when the track is lost, and every
 * `redetectEvery` frames. The region is the last detection moved with the face: the similarity that takes
 * the rigid landmarks of the frame the detector ran on to this frame's moves the detector's box and
 * keypoints. A face that holds still keeps the detector's own box and keypoints, so a tracked frame's crop
 * and rigs are what the detector would give (the page's numbers stay those of `exprgen transfer`).
 * Pure logic, no networks: FacePipeline.detectForVideo runs them.
 *
 * ```js
 * const tracker = new FaceTracker();
 * const region = tracker.region();           // null: run the detector, then tracker.detected(...)
 * const next = tracker.tracked(landmarks);   // this frame's detection, and the next frame's region
 * tracker.reset();                           // a new video or camera
 * ```
 *
 * A read in a worker (WorkerPhotoTransfer) follows a copy of the track: snapshot() is the track as plain data,
 * FaceTracker.fromSnapshot() the worker's tracker of it, and adopt() takes back the worker's track unless this
 * one changed meanwhile (a new source reset it while the frame was read).
 */
export class FaceTracker {
  /**
   * @param {FaceTrackerOptions} [options]
   * @throws {Error} `FaceTracker: ...` for an unknown option or one out of range.
   */
  constructor(options = {}) {
    const unknown = Object.keys(options).filter((key) => !(key in DEFAULTS));
    if (unknown.length > 0) throw new Error(`FaceTracker: unknown option ${unknown.join(', ')}`);
    const settings = { ...DEFAULTS, ...options };
    if (!Number.isInteger(settings.redetectEvery) || settings.redetectEvery < 1) {
      throw new Error(`FaceTracker: redetectEvery must be an integer of at least 1, not ${settings.redetectEvery}`);
    }
    if (!(settings.minPresence >= 0 && settings.minPresence < 1)) {
      throw new Error(`FaceTracker: minPresence must be in [0, 1), not ${settings.minPresence}`);
    }
    /** The options in force, defaults filled in. @type {Required<FaceTrackerOptions>} */
    this.options = settings;
  }

  /**
   * A worker's tracker of a snapshot: the same options and track.
   *
   * @param {FaceTrackerSnapshot} snapshot - What snapshot() gave (structured-cloned).
   * @returns {FaceTracker}
   * @throws {Error} `FaceTracker: ...` for a snapshot's options out of range.
   */
  static fromSnapshot(snapshot) {
    const tracker = new FaceTracker(snapshot.options);
    tracker.#take(snapshot);
    return tracker;
  }

  /** The detection the detector gave, and the rigid landmarks it was found with. */
  #anchor = null;
  /** The last frame's detection, moved with its landmarks: the next frame's region. */
  #current = null;
  #framesTracked = 0;
  #faces = 0;
  /** How many times the track changed: a snapshot taken at another count is of an older track. */
  #changes = 0;

  /**
   * How many faces the detector saw when it last ran (the track follows the largest); 0 without a track.
   *
   * @type {number}
   */
  get faces() {
    return this.#faces;
  }

  /**
   * Where to read the next frame's face mesh.
   *
   * @returns {?import('./BlazeFace.js').Detection} The face's region (the last frame's face, moved with its
   *   landmarks); null when the detector should run: no face is tracked, or `redetectEvery` frames were
   *   tracked since it last ran.
   */
  region() {
    if (this.#current === null || this.#framesTracked >= this.options.redetectEvery) return null;
    return this.#current;
  }

  /**
   * Starts a track from a frame the detector ran on.
   *
   * @param {import('./BlazeFace.js').Detection} detection - The detector's detection of the face.
   * @param {number[][]} landmarks - The face mesh's landmarks read in that detection.
   * @param {number} [faces=1] - How many faces the detector found.
   * @returns {import('./BlazeFace.js').Detection} `detection` itself.
   */
  detected(detection, landmarks, faces = 1) {
    this.#changes += 1;
    this.#faces = faces;
    this.#anchor = { detection, points: rigidPoints(landmarks) };
    this.#current = detection;
    this.#framesTracked = 0;
    return detection;
  }

  /**
   * Follows the face to a frame read without the detector.
   *
   * @param {number[][]} landmarks - The face mesh's landmarks of this frame, read in region().
   * @param {number} presence - The face mesh's presence for them (0..1).
   * @returns {?import('./BlazeFace.js').Detection} This frame's detection: the detector's moved with the
   *   face; null when the mesh lost the face (presence under `minPresence`), the track then ended.
   * @throws {Error} `FaceTracker: ...` when no track was started (detected()).
   */
  tracked(landmarks, presence) {
    if (this.#anchor === null) throw new Error('FaceTracker: tracked() before detected(); run the detector first');
    if (!(presence >= this.options.minPresence)) {
      this.reset();
      return null;
    }
    this.#changes += 1;
    this.#framesTracked += 1;
    this.#current = moveDetection(this.#anchor.detection, similarityMatrix(this.#anchor.points, rigidPoints(landmarks)));
    return this.#current;
  }

  /** Ends the track: the next frame runs the detector (a new camera or video, or no face found). */
  reset() {
    this.#changes += 1;
    this.#anchor = null;
    this.#current = null;
    this.#framesTracked = 0;
    this.#faces = 0;
  }

  /**
   * The track as plain data, for a worker to follow it from (FaceTracker.fromSnapshot) and hand back (adopt()).
   *
   * @returns {FaceTrackerSnapshot}
   */
  snapshot() {
    return {
      options: { ...this.options },
      anchor: this.#anchor,
      current: this.#current,
      framesTracked: this.#framesTracked,
      faces: this.#faces,
      changes: this.#changes,
    };
  }

  /**
   * Takes the track a worker followed from a snapshot of this tracker, unless this one changed since that
   * snapshot (reset() for a new source while the worker read the frame: the reset stands).
   *
   * @param {FaceTrackerSnapshot} moved - The worker's tracker's snapshot() after the frame.
   * @param {FaceTrackerSnapshot} from - This tracker's snapshot() the worker started from.
   * @returns {boolean} Whether the track was taken.
   */
  adopt(moved, from) {
    if (from.changes !== this.#changes) return false;
    this.#take(moved);
    this.#changes = from.changes + 1;
    return true;
  }

  #take({ anchor, current, framesTracked, faces }) {
    this.#anchor = anchor;
    this.#current = current;
    this.#framesTracked = framesTracked;
    this.#faces = faces;
  }
}

/**
 * @typedef {Object} FaceTrackerSnapshot
 * @property {Required<FaceTrackerOptions>} options
 * @property {?{detection: import('./BlazeFace.js').Detection, points: number[][]}} anchor - The detector's
 *   detection the track started from, and its rigid landmarks.
 * @property {?import('./BlazeFace.js').Detection} current - The next frame's region.
 * @property {number} framesTracked - Frames tracked since the detector ran.
 * @property {number} faces - How many faces the detector saw.
 * @property {number} changes - How many times the tracker's track had changed when the snapshot was taken.
 */

function rigidPoints(landmarks) {
  return RIGID_LANDMARKS.map((index) => [landmarks[index][0], landmarks[index][1]]);
}

/**
 * A detection through a similarity: its keypoints mapped, its box kept upright, centred on the mapped centre
 * and scaled by the similarity's scale (the face mesh's region takes its turn from the eyes).
 */
function moveDetection({ box, score, keypoints }, matrix) {
  const [[a, b, c], [d, e, f]] = matrix;
  const map = ([x, y]) => [a * x + b * y + c, d * x + e * y + f];
  const scale = Math.hypot(a, d);
  const [centreX, centreY] = map([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2]);
  const halfWidth = (scale * (box[2] - box[0])) / 2;
  const halfHeight = (scale * (box[3] - box[1])) / 2;
  return {
    box: [centreX - halfWidth, centreY - halfHeight, centreX + halfWidth, centreY + halfHeight],
    score,
    keypoints: keypoints.map(map),
  };
}
