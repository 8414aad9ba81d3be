import { addMorphAnimation } from '../take/addMorphAnimation.js';
import { Take } from '../take/Take.js';

const RECORD = 'Record a take';
const STOP = 'Stop recording';

/** The name the take's animation has in each character's .glb. */
const ANIMATION_NAME = 'exprgen take';

/**
 * @typedef {Object} TakeFile
 * A character of the user's own in the take (the viewer's file panel), as it was when the take began.
 * @property {string} name - The file's name (`avatar.vrm`): the character's name in the take, and its download's.
 * @property {string} title - What the downloads list calls it.
 * @property {ArrayBuffer} bytes - The file, which its download is with the take added as an animation.
 * @property {string[]} parameters - Its rig's parameters.
 * @property {function(Object): ?Object<string, number>} rigOf - Its rig for a `transfer` event's detail;
 *   null while nothing drives it (rest).
 * @property {function(Object<string, number>): Object<string, number>} morphWeightsOf - The morph target
 *   weights of one of its rigs (a VRM's expressions are not its morph targets).
 */

/**
 * Records the camera's performance as a take: every frame the photo panel reads while recording, with each
 * character's rig and the time. Stopped, it offers the take for download as JSON (every character, with the
 * expressions) and as each character's .glb with the take as an animation of its morph targets (standard
 * glTF, docs/character-format.md); so for a file of the user's own that faces drive (the viewer's file
 * panel), as its own file animated. A video the photo panel reads through becomes a take by itself, timed by
 * the video: its downloads are offered once it has ended.
 *
 * The element carries `data-state`: `idle`, `recording`, `working` (making the downloads), `ready` (a take
 * to download) or `error`.
 *
 * ```js
 * const recorder = new TakeRecorder({ manifest, photos });
 * recorder.connect(toolbar);
 * recorder.start();
 * const take = await recorder.stop(); // the links are on the page
 * ```
 */
export class TakeRecorder {
  /**
   * @param {{manifest: import('../Manifest.js').Manifest, photos: EventTarget, file?: function(): ?TakeFile}}
   *   options - The loaded manifest (the characters' files and parameters); the photo panel: its `transfer`
   *   events of the camera and of a video are the takes' frames, its `videostart` and `videoend` a video
   *   take's ends; `file`: the user's own character, asked for as each take begins (default: none).
   */
  constructor({ manifest, photos, file = () => null }) {
    /**
     * The recorder's root element.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('div');
    this.element.className = 'take-recorder';

    /**
     * Starts and stops recording.
     *
     * @type {HTMLButtonElement}
     */
    this.button = document.createElement('button');
    this.button.type = 'button';
    this.button.className = 'take-button';
    this.button.textContent = RECORD;
    this.#status = document.createElement('p');
    this.#status.className = 'take-status';
    this.#status.setAttribute('role', 'status');
    this.#links = document.createElement('ul');
    this.#links.className = 'take-downloads';
    this.element.append(this.button, this.#status, this.#links);
    this.#manifest = manifest;
    this.#photos = photos;
    this.#file = file;
    this.#setState('idle', '');
  }

  #manifest;
  #photos;
  #file;
  /** The user's character each take began with. */
  #takeFiles = new WeakMap();
  #status;
  #links;
  #container = null;
  #take = null;
  #videoTake = null;
  #generation = 0;
  #urls = [];

  /**
   * `idle`, `recording`, `working`, `ready` or `error`.
   *
   * @type {string}
   */
  get state() {
    return this.element.dataset.state;
  }

  /**
   * Whether a take is being recorded.
   *
   * @type {boolean}
   */
  get recording() {
    return this.#take !== null;
  }

  #handleClick = () => {
    if (this.recording) this.stop();
    else this.start();
  };

  #handleTransfer = ({ detail }) => {
    if (detail.source === 'video') {
      if (!this.#videoTake) return;
      this.#videoTake.add(detail.time, detail.expression, this.#rigsOf(this.#videoTake, detail));
      this.#setState('recording', `Recording ${detail.file}: ${describe(this.#videoTake)}.`);
      return;
    }
    if (!this.#take || detail.source !== 'camera') return;
    this.#take.add(detail.time, detail.expression, this.#rigsOf(this.#take, detail));
    this.#setState('recording', `Recording: ${describe(this.#take)}.`);
  };

  #handleVideoStart = () => {
    this.#clearDownloads();
    this.#videoTake = this.#newTake();
  };

  #handleVideoEnd = ({ detail }) => {
    const take = this.#videoTake;
    this.#videoTake = null;
    if (take) this.#offer(take, `Take from ${detail.file} (${detail.frames} of its ${detail.videoFrames} frames)`);
  };

  /**
   * Puts the recorder on the page and listens to its button and to the photo panel.
   *
   * @param {HTMLElement} container
   */
  connect(container) {
    if (this.#container) this.disconnect();
    this.#container = container;
    container.append(this.element);
    this.button.addEventListener('click', this.#handleClick);
    this.#photos.addEventListener('transfer', this.#handleTransfer);
    this.#photos.addEventListener('videostart', this.#handleVideoStart);
    this.#photos.addEventListener('videoend', this.#handleVideoEnd);
  }

  /** Stops listening (a take being recorded is dropped) and takes the recorder off the page. */
  disconnect() {
    if (!this.#container) return;
    this.#take = null;
    this.#videoTake = null;
    this.button.removeEventListener('click', this.#handleClick);
    this.#photos.removeEventListener('transfer', this.#handleTransfer);
    this.#photos.removeEventListener('videostart', this.#handleVideoStart);
    this.#photos.removeEventListener('videoend', this.#handleVideoEnd);
    this.element.remove();
    this.#container = null;
  }

  /** Like {@link TakeRecorder#disconnect}, and frees the downloads. */
  dispose() {
    this.disconnect();
    this.#clearDownloads();
  }

  /**
   * Starts a new take (the last one's downloads go): the camera's frames from now on.
   */
  start() {
    this.#clearDownloads();
    this.#take = this.#newTake();
    this.button.textContent = STOP;
    this.#setState('recording', 'Recording: waiting for the camera\'s frames (start the camera if it is off).');
  }

  /**
   * Ends the take and offers its downloads: `exprgen-take.json` and `exprgen-take-<character>.glb`.
   *
   * @returns {Promise<?Take>} The take; null when it has no frame (the status says so) or none was recorded.
   */
  async stop() {
    const take = this.#take;
    if (!take) return null;
    this.#take = null;
    this.button.textContent = RECORD;
    if (take.frameCount === 0) {
      this.#setState('error', 'Nothing recorded: a take records the camera\'s frames; start the camera, then '
        + 'record.');
      return null;
    }
    await this.#offer(take, 'Take');
    return take;
  }

  /**
   * An empty take of every character of the manifest, and of the user's own if there is one; the downloads
   * being made for an earlier take go.
   */
  #newTake() {
    this.#generation += 1;
    const characters = this.#manifest.characters.map(({ name, parameters }) => [name, parameters.map((p) => p.name)]);
    const file = this.#file();
    if (file) characters.push([file.name, file.parameters]);
    const take = new Take(Object.fromEntries(characters), this.#manifest.classes);
    if (file) this.#takeFiles.set(take, file);
    return take;
  }

  /** A frame's rigs: the manifest characters', and the user's character's (rest while nothing drives it). */
  #rigsOf(take, detail) {
    const file = this.#takeFiles.get(take);
    return file ? { ...detail.rigs, [file.name]: file.rigOf(detail) ?? {} } : detail.rigs;
  }

  /** The user's character's file with the take as an animation of its morph targets. */
  #fileWithTake(take, file) {
    const animation = take.animation(file.name, ANIMATION_NAME);
    const frames = animation.times.length;
    const weights = {};
    for (let frame = 0; frame < frames; frame += 1) {
      const rig = Object.fromEntries(file.parameters.map((name) => [name, animation.weights[name][frame]]));
      for (const [target, weight] of Object.entries(file.morphWeightsOf(rig))) {
        (weights[target] ??= new Float32Array(frames))[frame] = weight;
      }
    }
    return addMorphAnimation(file.bytes, { ...animation, weights });
  }

  /** Makes a take's downloads and puts them on the page, unless another take began meanwhile. */
  async #offer(take, title) {
    const generation = this.#generation;
    this.#setState('working', `${title}: ${describe(take)}. Preparing the downloads…`);
    const json = new Blob([JSON.stringify(take.toJSON())], { type: 'application/json' });
    const downloads = [{ name: 'exprgen-take.json', blob: json, label: 'every character (JSON)' }];
    const failed = [];
    const file = this.#takeFiles.get(take);
    if (file) {
      try {
        downloads.push({
          name: `exprgen-take-${file.name}`,
          blob: new Blob([this.#fileWithTake(take, file)], { type: 'model/gltf-binary' }),
          label: `${file.title} (your file, animated)`,
        });
      } catch (error) {
        failed.push(`${file.name} (${error.message})`);
      }
    }
    const manifestCharacters = take.characters.filter((character) => character !== file?.name);
    await Promise.all(manifestCharacters.map(async (character) => {
      try {
        const entry = this.#manifest.character(character);
        const response = await fetch(this.#manifest.fileUrl(entry));
        if (!response.ok) throw new Error(`HTTP ${response.status}`);
        const glb = addMorphAnimation(await response.arrayBuffer(), take.animation(character, ANIMATION_NAME));
        downloads.push({
          name: `exprgen-take-${character}.glb`,
          blob: new Blob([glb], { type: 'model/gltf-binary' }),
          label: `${entry.title ?? character} (glTF, animated)`,
        });
      } catch (error) {
        failed.push(`${character} (${error.message})`);
      }
    }));
    if (generation !== this.#generation) return; // a new take began meanwhile; its state stands
    this.#showDownloads(downloads);
    const missing = failed.length > 0 ? ` No .glb for ${failed.join(', ')}.` : '';
    this.#setState('ready', `${title}: ${describe(take)}.${missing}`);
  }

  #showDownloads(downloads) {
    this.#clearDownloads();
    const items = downloads.map(({ name, blob, label }) => {
      const url = URL.createObjectURL(blob);
      this.#urls.push(url);
      const link = document.createElement('a');
      link.href = url;
      link.download = name;
      link.textContent = name;
      const item = document.createElement('li');
      item.append(link, ` ${label}`);
      return item;
    });
    this.#links.replaceChildren(...items);
  }

  #clearDownloads() {
    for (const url of this.#urls) URL.revokeObjectURL(url);
    this.#urls = [];
    this.#links.replaceChildren();
  }

  #setState(state, message) {
    this.element.dataset.state = state;
    this.#status.textContent = message;
    this.#status.hidden = message === '';
  }
}

/** "48 frames, 6.1 s". */
function describe(take) {
  const frames = take.frameCount === 1 ? '1 frame' : `${take.frameCount} frames`;
  return `${frames}, ${take.duration.toFixed(1)} s`;
}
