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
   * Seconds a character should take to follow a frame's expression: about the time until the next frame is
   * read, so that it moves on steadily instead of jumping from frame to frame.
   *
   * @type {number}
   */
  static FOLLOW_SECONDS = 0.15;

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
  }

  #stream;
  #callback = null;
  #frameRequest = 0;
  #busy = false;

  /**
   * Calls `callback` for each new video frame (each animation frame where the browser lacks
   * `requestVideoFrameCallback`) until close(), one call at a time: frames that arrive while the promise the
   * last call returned is pending are skipped, so a slow reader reads the newest frame next instead of
   * falling behind. A second call replaces the callback.
   *
   * @param {function(): (void|Promise<void>)} callback - Handles its own errors.
   */
  onFrame(callback) {
    this.#callback = callback;
    if (this.#frameRequest === 0) this.#request();
  }

  /**
   * Stops the camera (its light goes off) and the frame callbacks.
   */
  close() {
    this.#callback = null;
    if (this.#frameRequest !== 0) {
      if ('cancelVideoFrameCallback' in this.video) this.video.cancelVideoFrameCallback(this.#frameRequest);
      else cancelAnimationFrame(this.#frameRequest);
      this.#frameRequest = 0;
    }
    for (const track of this.#stream.getTracks()) track.stop();
    this.video.srcObject = null;
  }

  #request() {
    const next = () => {
      this.#frameRequest = 0;
      const callback = this.#callback;
      if (!callback) return;
      if (!this.#busy && this.video.videoWidth > 0) {
        this.#busy = true;
        Promise.resolve(callback()).finally(() => {
          this.#busy = false;
        });
      }
      this.#request();
    };
    this.#frameRequest = 'requestVideoFrameCallback' in this.video
      ? this.video.requestVideoFrameCallback(next)
      : requestAnimationFrame(next);
  }
}
