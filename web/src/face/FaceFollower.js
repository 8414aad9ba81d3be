import { CameraFeed } from './CameraFeed.js';
import { FaceTracker } from './FaceTracker.js';
import { isFile, readPixels } from './pixels.js';
import { RigSmoother } from './RigSmoother.js';
import { VideoFile } from './VideoFile.js';

/**
 * @typedef {Object} FaceFollowerOptions
 * @property {function(): Promise<Networks>} networks - Where the face and transfer networks come from; asked at
 *   every picture or frame (the owner caches them, and may load them again after a failure).
 * @property {function(Networks): number} [expressiveness] - How strongly the characters show the face's
 *   expression, asked at every picture or frame with the networks it is for (their `expressivenessRange`);
 *   default: always 1, the trained strength. What it throws fails that read.
 */

/**
 * @typedef {import('../transfer/WorkerPhotoTransfer.js').WorkerPhotoTransfer
 *   |import('../transfer/PhotoTransfer.js').PhotoTransfer} Networks
 *   The pages' WorkerPhotoTransfer (the networks in a worker), or a PhotoTransfer: the same methods.
 */

/**
 * @typedef {Object} FaceReading
 * @property {string} source - `photo`, `camera` or `video`.
 * @property {number} time - Seconds: a video frame's time in the video, a camera frame's on the page's clock
 *   (`performance.now()`); 0 for a photo.
 * @property {?ImageData} pixels - The picture that was read; null for a file without a face.
 * @property {?Object} face - The largest face (PhotoTransfer's: `box`, `score`, `count`, `crop`, `landmarks`);
 *   null when the picture has none.
 * @property {?Object<string, number>} expression - Class to probability; null without a face.
 * @property {?Object<string, Object<string, number>>} rigs - Character to rig; for the camera and a video,
 *   smoothed over their frames (RigSmoother); null without a face.
 * @property {?Object<string, number>} timings - Milliseconds a stage (FacePipeline's Face `timings`, with
 *   the picture's reading into pixels in `decode`, and `transfer`); null without a face.
 */

/**
 * @typedef {Object} VideoSummary
 * @property {number} frames - How many of its frames had a face.
 * @property {number} videoFrames - How many frames it has (as the browser decoded them).
 * @property {number} duration - The video's length in seconds.
 */

/**
 * Follows a face, headless: a photo, the camera, or a video file read through, each picture through the face
 * and transfer networks in the page, so nothing leaves the device. The camera's and a video's frames are
 * tracked (FaceTracker: the detector runs only when the face is lost, and now and then). One source at a time: starting one stops
 * the last, and a read that a later call superseded resolves to null and dispatches nothing. The viewer's
 * photo panel and the `<exprgen-character>` widget show what it reads; neither reads faces itself.
 *
 * Dispatches, for the camera and a video: `reading` (detail: a {@link FaceReading}) for every frame read, with
 * or without a face; `frameerror` (detail: `{message}`) for a frame that could not be read (the source goes on);
 * and `videostart` (detail: `{duration}`) as a video begins to play.
 *
 * ```js
 * const follower = new FaceFollower({ networks: () => loadNetworks(), expressiveness: () => slider.value });
 * const reading = await follower.detect(file);           // one photo: a FaceReading, or null if superseded
 * follower.addEventListener('reading', ({ detail }) => show(detail));
 * await follower.startCamera();                          // frames until stop()
 * follower.close();
 * ```
 */
export class FaceFollower extends EventTarget {
  /** @param {FaceFollowerOptions} options */
  constructor({ networks, expressiveness = () => 1 } = {}) {
    super();
    if (typeof networks !== 'function') {
      throw new Error('FaceFollower: give `networks`, a function that resolves to the networks to read with '
        + '(WorkerPhotoTransfer)');
    }
    this.#networks = networks;
    this.#expressiveness = expressiveness;
  }

  #networks;
  #expressiveness;
  #token = 0;
  #live = null;
  #smoother = new RigSmoother();
  #tracker = new FaceTracker();
  #closed = false;

  /**
   * What runs: `camera`, `video`, or null.
   *
   * @type {?string}
   */
  get live() {
    if (this.#live instanceof CameraFeed) return 'camera';
    return this.#live ? 'video' : null;
  }

  /**
   * Reads one photo; stops the camera or a video first.
   *
   * @param {Blob|ImageData|HTMLImageElement|HTMLVideoElement|HTMLCanvasElement|ImageBitmap|Promise<Blob>} source
   *   A file, pixels, something drawable (pixels.js reads it), or a promise of one (a picture being fetched).
   * @returns {Promise<?FaceReading>} The reading (its `face` null when the photo has none); null when a later
   *   call superseded it, even if it failed.
   * @throws {Error} When the photo cannot be read or the networks cannot be loaded.
   */
  async detect(source) {
    const token = this.#begin();
    return this.#unlessSuperseded(token, null, async () => {
      const [picture, photos] = await Promise.all([source, this.#networks()]);
      // A file goes to the networks as it is: they decode it (in their worker, off the page's main thread) and
      // give its pixels back with the reading.
      if (isFile(picture)) return this.#read(photos, picture, 0, 'photo', 0);
      const [pixels, decode] = await timedPixels(picture);
      return this.#read(photos, pixels, decode, 'photo', 0);
    });
  }

  /**
   * The face of a photo's reading transferred again, at the expressiveness of now (a slider moved).
   *
   * @param {FaceReading} reading - A photo's reading, with a face.
   * @returns {Promise<?Object<string, Object<string, number>>>} Every character's rig; null when another
   *   read began meanwhile (even if it failed).
   */
  async transferAgain(reading) {
    return this.#unlessSuperseded(this.#token, null, async () => {
      const photos = await this.#networks();
      const { rigs } = await photos.transfer(reading.face, { expressiveness: this.#expressiveness(photos) });
      return rigs;
    });
  }

  /**
   * Starts the camera: its frames are read one after another (a frame arriving while one is read is
   * skipped), each a `reading`, until stop(), another source, or close().
   *
   * @returns {Promise<boolean>} Whether the camera runs (false: a later call superseded this one, even if it
   *   failed).
   * @throws {Error} When the camera cannot be used (CameraFeed's message says what to do) or the networks
   *   cannot be loaded.
   */
  async startCamera() {
    const token = this.#begin();
    return this.#unlessSuperseded(token, false, async () => {
      const photos = await this.#networks();
      const camera = await CameraFeed.open();
      if (token !== this.#token) {
        camera.close();
        return false;
      }
      this.#follow(camera, photos, token, () => performance.now() / 1000, 'camera');
      return true;
    });
  }

  /**
   * Reads a video file through, slowly: the video waits while each frame is read, each a `reading`.
   *
   * @param {File|Blob} file - A video the browser decodes (VideoFile).
   * @returns {Promise<?VideoSummary>} Once read through; null when stop(), another source or close() ended it
   *   first (even if it failed).
   * @throws {Error} When the video cannot be opened or played, or the networks cannot be loaded.
   */
  async playVideo(file) {
    const token = this.#begin();
    return this.#unlessSuperseded(token, null, () => this.#playVideo(file, token));
  }

  async #playVideo(file, token) {
    const photos = await this.#networks();
    const clip = await VideoFile.open(file);
    if (token !== this.#token) {
      clip.close();
      return null;
    }
    let frames = 0;
    this.#follow(clip, photos, token, (time) => time, 'video', (reading) => {
      if (reading.face) frames += 1;
    });
    this.dispatchEvent(new CustomEvent('videostart', { detail: { duration: clip.duration } }));
    try {
      const ended = await clip.play();
      const { decodedFrames: videoFrames, duration } = clip;  // before close() lets the video go
      return ended ? { frames, videoFrames, duration } : null;
    } finally {
      if (this.#live === clip) {
        clip.close();
        this.#live = null;
      }
    }
  }

  /** Stops the camera or the video, if one runs (the camera's light goes off); a read at work is superseded. */
  stop() {
    this.#token += 1;
    if (!this.#live) return;
    this.#live.close();
    this.#live = null;
  }

  /** Like stop(); the follower reads nothing after this. */
  close() {
    this.stop();
    this.#closed = true;
  }

  /** What `work` gives; `superseded` instead, and no error, once a later call began. */
  async #unlessSuperseded(token, superseded, work) {
    try {
      const result = await work();
      return token === this.#token ? result : superseded;
    } catch (error) {
      if (token !== this.#token) return superseded;
      throw error;
    }
  }

  /** A new read: the last one superseded, what runs stopped. */
  #begin() {
    if (this.#closed) throw new Error('FaceFollower: a read after close()');
    this.stop();
    this.#smoother.reset();
    this.#tracker.reset();
    return this.#token;
  }

  /** `feed`'s frames read while it runs, each dispatched (`count` sees each reading first). */
  #follow(feed, photos, token, clock, source, count = () => {}) {
    this.#live = feed;
    feed.onFrame(async (frameTime) => {
      try {
        const [pixels, decode] = await timedPixels(feed.video);
        const reading = await this.#read(photos, pixels, decode, source, clock(frameTime));
        if (token !== this.#token) return;
        count(reading);
        this.dispatchEvent(new CustomEvent('reading', { detail: reading }));
      } catch (error) {
        if (token === this.#token) this.dispatchEvent(new CustomEvent('frameerror', { detail: { message: error.message } }));
      }
    });
  }

  /**
   * A picture's reading (its pixels, or a photo file); a frame's (`source` not `photo`) tracked from the last
   * and its rigs smoothed.
   */
  async #read(photos, picture, decode, source, time) {
    const options = { expressiveness: this.#expressiveness(photos) };
    const photo = source === 'photo';
    const found = photo ? await photos.read(picture, options) : await photos.readForVideo(picture, this.#tracker, options);
    const pixels = isFile(picture) ? (found?.pixels ?? null) : picture;
    if (found === null) return { source, time, pixels, face: null, expression: null, rigs: null, timings: null };
    const rigs = photo ? found.rigs : this.#smoother.smooth(found.rigs, time);
    const timings = { ...found.face.timings, decode: decode + (found.face.timings.decode ?? 0) };
    return { source, time, pixels, face: found.face, expression: found.expression, rigs, timings };
  }
}

/** A picture's pixels (pixels.js) and the milliseconds their reading took. */
async function timedPixels(source) {
  const began = performance.now();
  const pixels = await readPixels(source);
  return [pixels, performance.now() - began];
}
