/**
 * The frames of a playing `<video>`, handed to a reader one at a time. Live (a camera), frames that arrive
 * while the reader's last call is pending are skipped, so a slow reader reads the newest frame next instead
 * of falling behind; `everyFrame` (a file), the video is paused while each frame is read, so that only the
 * frames shown between a frame's arrival and its callback are skipped. Each call gets the frame's time in
 * the media (`requestVideoFrameCallback`'s `mediaTime`; where the browser lacks it, one call per animation
 * frame with `currentTime`).
 *
 * ```js
 * const frames = new FrameLoop(video);
 * frames.onFrame(async (mediaTime) => read(video, mediaTime));
 * frames.close();
 * ```
 */
export class FrameLoop {
  /**
   * Seconds a character should take to follow a frame's expression (of the camera or a video): about the
   * time until the next frame is read, so that it moves on steadily instead of jumping from frame to frame.
   *
   * @type {number}
   */
  static FOLLOW_SECONDS = 0.15;

  /**
   * @param {HTMLVideoElement} video
   * @param {{everyFrame?: boolean}} [options] - `everyFrame` (default false): pause the video while a frame
   *   is read, and play on after it (for a file; a live stream cannot wait).
   */
  constructor(video, { everyFrame = false } = {}) {
    /** The video whose frames are read. @type {HTMLVideoElement} */
    this.video = video;
    this.#everyFrame = everyFrame;
  }

  #everyFrame;

  #callback = null;
  #request = 0;
  #busy = false;
  #pending = Promise.resolve();

  /**
   * Calls `callback` for each new frame until close(); a second call replaces the callback.
   *
   * @param {function(number): (void|Promise<void>)} callback - Gets the frame's media time in seconds;
   *   handles its own errors.
   */
  onFrame(callback) {
    this.#callback = callback;
    if (this.#request === 0) this.#next();
  }

  /**
   * Settles once the call in progress, if any, has ended (a video's last frame is read after it ends).
   *
   * @returns {Promise<void>}
   */
  settled() {
    return this.#pending;
  }

  /** Ends the calls (the video itself is the caller's). */
  close() {
    this.#callback = null;
    if (this.#request === 0) return;
    if ('cancelVideoFrameCallback' in this.video) this.video.cancelVideoFrameCallback(this.#request);
    else cancelAnimationFrame(this.#request);
    this.#request = 0;
  }

  #next() {
    const frame = (_now, metadata) => {
      this.#request = 0;
      const callback = this.#callback;
      if (!callback) return;
      if (!this.#busy && this.video.videoWidth > 0) {
        this.#busy = true;
        if (this.#everyFrame) this.video.pause();
        this.#pending = Promise.resolve(callback(metadata?.mediaTime ?? this.video.currentTime)).finally(() => {
          this.#busy = false;
          // A play() that close() or the page interrupts rejects; nothing is left to read then.
          if (this.#everyFrame && this.#callback && !this.video.ended) this.video.play().catch(() => {});
        });
      }
      this.#next();
    };
    this.#request = 'requestVideoFrameCallback' in this.video
      ? this.video.requestVideoFrameCallback(frame)
      : requestAnimationFrame(frame);
  }
}
