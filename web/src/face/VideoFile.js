import { FrameLoop } from './FrameLoop.js';

/**
 * How fast a video plays while it is read. The video pauses while each frame is read, but the frame's
 * callback comes a moment after the frame is shown, and at full speed the next frame or two have come and
 * gone by then; at a quarter of the speed, few slip by (31 of 32, 11 of 13 and 6 of 8 frames were read of
 * WebMs recorded in the page as the browser test's, at full speed 31 of 60).
 */
const READ_PLAYBACK_RATE = 0.25;

/** File name endings of the videos a page opens when the file has no type (the browser decodes them). */
const VIDEO_ENDINGS = ['.webm', '.mp4', '.m4v', '.mov', '.ogv'];

/**
 * A video file, a recorded performance, played in the page (muted, never on screen unless the caller puts
 * it there) for its frames to be read: slowly, and waiting while each frame is read (FrameLoop's
 * `everyFrame`), so that most of its frames are. They are read where they are, never uploaded.
 *
 * ```js
 * const clip = await VideoFile.open(file);
 * clip.onFrame(async (mediaTime) => read(clip.video, mediaTime));
 * const ended = await clip.play(); // false: closed before its end
 * clip.close();
 * ```
 */
export class VideoFile {
  /**
   * Whether a file looks like a video (by type, else by name).
   *
   * @param {File} file
   * @returns {boolean}
   */
  static accepts(file) {
    if (file.type) return file.type.startsWith('video/');
    const name = file.name.toLowerCase();
    return VIDEO_ENDINGS.some((ending) => name.endsWith(ending));
  }

  /**
   * The endings accept() knows, for a file input's `accept`.
   *
   * @type {string[]}
   */
  static ENDINGS = VIDEO_ENDINGS;

  /**
   * Loads a video file, ready to play.
   *
   * @param {Blob} file
   * @returns {Promise<VideoFile>}
   * @throws {Error} `VideoFile: ...` for a file the browser cannot play.
   */
  static async open(file) {
    const url = URL.createObjectURL(file);
    const video = document.createElement('video');
    video.muted = true;
    video.playsInline = true;
    video.preload = 'auto';
    try {
      await new Promise((resolve, reject) => {
        video.addEventListener('loadeddata', resolve, { once: true });
        video.addEventListener('error', reject, { once: true });
        video.src = url;
      });
    } catch {
      URL.revokeObjectURL(url);
      throw new Error('VideoFile: the browser cannot play this file as a video; give a WebM or MP4 video');
    }
    video.playbackRate = READ_PLAYBACK_RATE;
    return new VideoFile(url, video);
  }

  /**
   * Use VideoFile.open().
   *
   * @param {string} url - The file's object URL (revoked by close()).
   * @param {HTMLVideoElement} video
   */
  constructor(url, video) {
    /** The video, loaded. @type {HTMLVideoElement} */
    this.video = video;
    this.#url = url;
    this.#frames = new FrameLoop(video, { everyFrame: true });
  }

  #url;
  #frames;
  #stop = null;

  /**
   * The video's length in seconds (Infinity when the file does not say).
   *
   * @type {number}
   */
  get duration() {
    return this.video.duration;
  }

  /**
   * How many frames the browser has decoded so far: after play(), the video's frames.
   *
   * @type {number}
   */
  get decodedFrames() {
    return this.video.getVideoPlaybackQuality().totalVideoFrames;
  }

  /**
   * Calls `callback` for each frame while the video plays, one call at a time, the video waiting for it.
   *
   * @param {function(number): (void|Promise<void>)} callback - Gets the frame's media time in seconds;
   *   handles its own errors.
   */
  onFrame(callback) {
    this.#frames.onFrame(callback);
  }

  /**
   * Plays the video from its start to its end.
   *
   * @returns {Promise<boolean>} Resolves once it has ended and its last frame's call has settled (`true`), or
   *   when close() stopped it first (`false`).
   * @throws {Error} `VideoFile: ...` when the browser stops playing it with an error.
   */
  async play() {
    const ended = new Promise((resolve, reject) => {
      const detach = () => {
        this.video.removeEventListener('ended', onEnded);
        this.video.removeEventListener('error', onError);
        this.#stop = null;
      };
      const onEnded = () => {
        detach();
        resolve(true);
      };
      const onError = () => {
        detach();
        reject(new Error('VideoFile: the video stopped playing with an error; it may be damaged'));
      };
      this.video.addEventListener('ended', onEnded);
      this.video.addEventListener('error', onError);
      this.#stop = () => {
        detach();
        resolve(false);
      };
    });
    this.video.currentTime = 0;
    try {
      await this.video.play();
    } catch (error) {
      this.#stop?.();
      throw new Error(`VideoFile: the video did not play (${error.message})`, { cause: error });
    }
    const result = await ended;
    await this.#frames.settled();
    return result;
  }

  /** Stops the video and the frame calls, and frees the file. */
  close() {
    this.#frames.close();
    this.#stop?.();
    this.video.pause();
    this.video.removeAttribute('src');
    this.video.load();
    URL.revokeObjectURL(this.#url);
  }
}
