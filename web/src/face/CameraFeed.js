import { FrameLoop } from './FrameLoop.js';

/** What each getUserMedia failure means to the user, and what to do about it. */
const FAILURES = {
  NotAllowedError: 'the browser was not allowed to use the camera; allow it in the site settings and try again',
  SecurityError: 'the browser was not allowed to use the camera; allow it in the site settings and try again',
  NotFoundError: 'no camera was found; connect one, or open a photo instead',
  OverconstrainedError: 'no camera was found; connect one, or open a photo instead',
  NotReadableError: 'the camera is in use by another program; close it and try again',
  AbortError: 'the camera did not start; try again',
};

/**
 * The user's camera as a playing `<video>` in the page: frames are read where they are, never recorded or
 * sent.
 *
 * ```js
 * const feed = await CameraFeed.open();
 * feed.onFrame(() => pipeline.detect(feed.video));
 * feed.close();
 * ```
 */
export class CameraFeed {
  /**
   * @param {{width?: number, height?: number}} [options] - The resolution to ask for (default 640x480:
   *   the face pipeline reads 128x128 and 192x192, so more only costs time).
   * @returns {Promise<CameraFeed>}
   * @throws {Error} `CameraFeed: ...` saying why there is no camera (not allowed, none, busy, not a secure
   *   page) and what to do.
   */
  static async open({ width = 640, height = 480 } = {}) {
    if (!navigator.mediaDevices?.getUserMedia) {
      throw new Error('CameraFeed: this page cannot use a camera; open it over https or on localhost');
    }
    let stream;
    try {
      stream = await navigator.mediaDevices.getUserMedia({
        video: { facingMode: 'user', width: { ideal: width }, height: { ideal: height } },
        audio: false,
      });
    } catch (error) {
      throw new Error(`CameraFeed: ${FAILURES[error.name] ?? `the camera did not start (${error.message})`}`, {
        cause: error,
      });
    }
    const video = document.createElement('video');
    video.muted = true;
    video.playsInline = true;
    video.srcObject = stream;
    try {
      await video.play();
    } catch (error) {
      for (const track of stream.getTracks()) track.stop();
      throw new Error(`CameraFeed: the camera's video did not play (${error.message})`, { cause: error });
    }
    return new CameraFeed(stream, video);
  }

  /**
   * Use CameraFeed.open().
   *
   * @param {MediaStream} stream
   * @param {HTMLVideoElement} video
   */
  constructor(stream, video) {
    /**
     * The camera's picture, playing; not on the page unless the caller puts it there.
     *
     * @type {HTMLVideoElement}
     */
    this.video = video;
    this.#stream = stream;
    this.#frames = new FrameLoop(video);
  }

  #stream;
  #frames;

  /**
   * Calls `callback` for each new frame until close(), one call at a time (FrameLoop.js: frames that arrive
   * while the last call is pending are skipped). A second call replaces the callback.
   *
   * @param {function(number): (void|Promise<void>)} callback - Gets the frame's time; handles its own errors.
   */
  onFrame(callback) {
    this.#frames.onFrame(callback);
  }

  /**
   * Stops the camera (its light goes off) and the frame callbacks.
   */
  close() {
    this.#frames.close();
    for (const track of this.#stream.getTracks()) track.stop();
    this.video.srcObject = null;
  }
}
