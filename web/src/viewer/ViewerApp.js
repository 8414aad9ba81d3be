import { FrameLoop } from '../face/FrameLoop.js';
import { Manifest } from '../Manifest.js';
import { ArkitRig } from '../rigs/ArkitRig.js';
import { CharacterModel } from '../stage/CharacterModel.js';
import { VrmRig } from '../rigs/VrmRig.js';
import { WorkerPhotoTransfer } from '../transfer/WorkerPhotoTransfer.js';
import { CharacterPanel } from './CharacterPanel.js';
import { FileDrop } from './FileDrop.js';
import { ModelFilePicker } from './ModelFilePicker.js';
import { PerceptionReader } from './PerceptionReader.js';
import { PhotoPanel } from './PhotoPanel.js';
import { PoseTeacher } from './PoseTeacher.js';
import { SampleAvatars } from './SampleAvatars.js';
import { TakeRecorder } from './TakeRecorder.js';

/** Key of the panel that shows the user's own file. */
const FILE_PANEL_KEY = 'file';

/** A rig is read this long after it last changed (a dragged slider changes it at every step). */
const READING_DELAY_MS = 150;

/**
 * The viewer page: the characters of the manifest side by side (or those named by `?characters=a,b`), a
 * photo panel whose face every character takes the expression of, and a panel for a glTF file the user
 * opens. A file dropped on the page goes to the photo panel if it is an image, else to the glTF panel. Once
 * a character's rig changes (a photo, a key pose, a slider), its panel says how the rig reads to the SCNN.
 * A file whose morph targets carry ARKit's blendshape names follows the face too, through the primary's rig
 * (ArkitRig), and so does a VRM avatar, by its expressions (VrmRig); any other file follows it once the user
 * has posed it for an expression or more (PoseTeacher). The sample avatars (an ARKit head, VRM 1.0 and 0.x)
 * open from the toolbar as if they were the user's own files.
 * The camera's performance can be recorded as a take, and downloaded as JSON or animated glTF (the user's file
 * too, once faces drive it).
 */
export class ViewerApp {
  /**
   * @param {{manifestUrl?: string, search?: string, wasmPaths?: string|URL}} [options] - Where the manifest is,
   *   the page's query string (`characters=mira,finn` picks characters; default: all of them), and where
   *   onnxruntime's loader and WebAssembly are (default: `ort/` beside the page, where the app's build puts
   *   them, web/vite.config.js).
   */
  constructor({ manifestUrl = Manifest.DEFAULT_URL, search = '', wasmPaths = new URL('ort/', document.baseURI) } = {}) {
    /**
     * The panels by key: character name, or `file` for the user's file.
     *
     * @type {Map<string, CharacterPanel>}
     */
    this.panels = new Map();

    /**
     * The manifest, once loaded.
     *
     * @type {?Manifest}
     */
    this.manifest = null;

    /**
     * Settles when every panel has loaded its character or shown why not.
     *
     * @type {Promise<void>}
     */
    this.ready = Promise.resolve();

    /**
     * The photo panel, once the manifest is loaded (it describes the networks).
     *
     * @type {?PhotoPanel}
     */
    this.photos = null;

    /**
     * Records the camera's performance as a take, once the manifest is loaded.
     *
     * @type {?TakeRecorder}
     */
    this.recorder = null;

    this.#manifestUrl = manifestUrl;
    this.#wasmPaths = wasmPaths;
    this.#requested = new URLSearchParams(search)
      .get('characters')
      ?.split(',')
      .map((name) => name.trim())
      .filter(Boolean);
    if (this.#requested) this.#requested = [...new Set(this.#requested)];
    this.#picker = new ModelFilePicker(
      (file) => this.openFile(file),
      (message) => this.#refuseFile('Your file', message),
    );
    this.#samples = new SampleAvatars(
      manifestUrl,
      (file) => this.openFile(file),
      (message) => this.#refuseFile('Sample avatar', message),
    );
    this.#drop = new FileDrop((file) => (PhotoPanel.accepts(file) ? this.openPhoto(file) : this.#picker.offer(file)));
  }

  #manifestUrl;
  #wasmPaths;
  #requested;
  #picker;
  #samples;
  #drop;
  #fileMessage = null;
  #fileCalls = 0;
  #photoArea = null;
  #grid = null;
  /**
   * The networks (a WorkerPhotoTransfer) as they load; null before the manifest is in, and after a failure
   * until the next picture or reading.
   */
  #networks = null;
  #reader = new PerceptionReader(() => this.#loadNetworks());
  #readingTimers = new Map();
  /**
   * The file panel, its file and bytes, and what drives it from the primary's rig: a VrmRig, an ArkitRig, or
   * a PoseTeacher's map (null until posed).
   */
  #fileRig = null;
  #filesOpened = 0;

  /**
   * Builds the page inside `root` and starts loading the characters.
   *
   * @param {HTMLElement} root - The viewer's container; files dropped anywhere on the page are opened.
   */
  connect(root) {
    const toolbar = document.createElement('div');
    toolbar.className = 'viewer-toolbar';
    this.#fileMessage = document.createElement('p');
    this.#fileMessage.className = 'file-message';
    this.#fileMessage.setAttribute('role', 'alert');
    this.#fileMessage.hidden = true;
    toolbar.append(this.#picker.element, this.#samples.element, this.#fileMessage);
    this.#photoArea = document.createElement('div');
    this.#photoArea.className = 'photo-area';
    this.#grid = document.createElement('div');
    this.#grid.className = 'panels';
    root.append(this.#photoArea, toolbar, this.#grid);
    this.#picker.connect();
    this.#samples.connect();
    this.#drop.connect(root.ownerDocument.body);
    this.ready = this.#loadCharacters();
  }

  /**
   * The panel of a character (or `file`).
   *
   * @param {string} key - Character name, or `file`.
   * @returns {CharacterPanel|undefined}
   */
  panel(key) {
    return this.panels.get(key);
  }

  /**
   * What drives the file panel's character from the primary's rig (a VrmRig, an ArkitRig or a PoseTeacher's
   * PoseMap: `primary` and `rigFromPrimary(rig)`); null while no file is open or nothing drives it.
   *
   * @type {?{primary: string, rigFromPrimary: function(Object<string, number>): Object<string, number>}}
   */
  get fileDriver() {
    return this.#fileRig?.driver() ?? null;
  }

  /**
   * Shows a glTF file in the file panel, replacing the previous file, which stays on screen while this one
   * loads (the toolbar says so). A file opened while another still loads supersedes it.
   *
   * @param {File} file - A .glb, a self-contained .gltf, or a .vrm avatar.
   * @returns {Promise<boolean>} Whether it is on screen (false too when a later file superseded it).
   */
  async openFile(file) {
    const call = ++this.#fileCalls;
    this.#sayFile('opening', `Opening ${file.name}…`);
    let bytes;
    let model;
    try {
      bytes = await file.arrayBuffer();
      if (call !== this.#fileCalls) return false;
    } catch (error) {
      if (call === this.#fileCalls) this.#refuseFile(file.name, `Could not read ${file.name}: ${error.message}`);
      return false;
    }
    try {
      model = await CharacterModel.load(bytes);
    } catch (error) {
      if (call === this.#fileCalls) this.#refuseFile(file.name, error.message);
      return false;
    }
    if (call !== this.#fileCalls) {
      model.dispose();
      return false;
    }
    const panel = this.#filePanel(file.name);
    if (!(await panel.load(model))) return false;
    const parameters = panel.model.parameters.map((parameter) => parameter.name);
    const primary = this.manifest?.primary;
    const vrm = panel.model.vrm && primary?.name === VrmRig.PRIMARY ? VrmRig.bind(parameters, primary) : null;
    const arkit = panel.model.vrm ? null : ArkitRig.bind(parameters);
    const title = primary?.title ?? primary?.name;
    this.#filesOpened += 1;
    const fileRig = { panel, file, bytes, key: `${this.#filesOpened}:${file.name}`, driver: () => null };
    if (vrm) {
      fileRig.driver = () => vrm;
      panel.subtitle = `Opened from your computer · VRM ${panel.model.vrm.isVrm0 ? '0.x' : '1.0'} avatar: its `
        + `expressions for ${vrm.classes.join(', ')} and its ${vrm.ownMoves.join(', ')} follow the face through `
        + `${title}'s rig`;
    } else if (arkit) {
      fileRig.driver = () => arkit;
      panel.subtitle = `Opened from your computer · ARKit blendshapes: ${arkit.drivenShapes.length} of its `
        + `${arkit.shapes.length} follow the face through ${title}'s rig`;
    } else if (primary) {
      const teacher = new PoseTeacher({
        primary, parameters, classes: this.manifest.classes, rig: () => panel.model.getRig(),
      });
      teacher.connect(panel.element);
      Object.assign(fileRig, { driver: () => teacher.map, teacher });
      panel.subtitle = `Opened from your computer · ${unknownRig(panel.model)}: pose it for an expression or more `
        + 'and faces drive it';
    } else {
      panel.subtitle = `Opened from your computer · ${unknownRig(panel.model)}, so faces do not drive it: pose it `
        + 'with its sliders';
    }
    this.#fileRig = fileRig;
    return true;
  }

  /**
   * Gives every character the expression of the largest face in a photo (the photo panel shows what it
   * found, or why nothing).
   *
   * @param {File} file - A JPEG, PNG or WebP photo.
   * @returns {Promise<import('./PhotoPanel.js').PhotoTransferDetail|null>} What the photo gave; null when it
   *   has no face, cannot be read, or the manifest did not load (its panel says so).
   */
  async openPhoto(file) {
    await this.ready;
    return this.photos ? this.photos.open(file) : null;
  }

  /**
   * Stops listening and removes the panels (their WebGL contexts are freed).
   */
  disconnect() {
    this.#picker.disconnect();
    this.#samples.disconnect();
    this.#drop.disconnect();
    this.photos?.removeEventListener('transfer', this.#handleTransfer);
    this.recorder?.disconnect();
    this.photos?.disconnect();
    for (const timer of this.#readingTimers.values()) clearTimeout(timer);
    this.#readingTimers.clear();
    this.#fileRig?.teacher?.dispose();
    this.#fileRig = null;
    for (const panel of this.panels.values()) panel.dispose();
    this.panels.clear();
  }

  /**
   * Like {@link ViewerApp#disconnect}, and removes the page's elements and releases the networks (their worker
   * ends).
   */
  dispose() {
    this.disconnect();
    this.#picker.dispose();
    this.#samples.dispose();
    this.#drop.dispose();
    this.recorder?.dispose();
    this.recorder = null;
    this.photos?.dispose();
    this.photos = null;
    this.#reader.dispose();
    this.#networks?.then((networks) => networks.close(), () => {});
    this.#networks = Promise.reject(new Error('ViewerApp: the networks were asked for after dispose()'));
    this.#networks.catch(() => {});
    this.#grid?.parentElement?.remove();
  }

  /**
   * The networks, in their worker, shared by the photo panel and the readings: loaded as the viewer connects
   * (the SCNN at the first reading), and again at the next picture or reading after a failure.
   */
  #loadNetworks() {
    if (!this.#networks) {
      const loading = WorkerPhotoTransfer.create({ manifest: this.manifest, wasmPaths: this.#wasmPaths });
      this.#networks = loading;
      loading.catch(() => {
        if (this.#networks === loading) this.#networks = null;
      });
    }
    return this.#networks;
  }

  /**
   * Reads a character's rig once it has stopped changing, and shows the reading in its panel: a manifest
   * character against the SCNN's rest pose of it, the user's file against its own rest render.
   */
  #scheduleReading = (panel) => {
    const key = panel.element.dataset.character;
    clearTimeout(this.#readingTimers.get(key));
    this.#readingTimers.set(key, setTimeout(async () => {
      this.#readingTimers.delete(key);
      if (this.panels.get(key) !== panel || panel.state !== 'ready') return;
      const file = key === FILE_PANEL_KEY ? this.#fileRig : null;
      if (key === FILE_PANEL_KEY && file?.panel !== panel) return;
      const rig = panel.model.getRig();
      try {
        panel.showReading(await (file
          ? this.#reader.readFile({ key: file.key, title: file.file.name, bytes: file.bytes }, rig)
          : this.#reader.read(key, rig)));
      } catch (error) {
        // The networks did not load (the photo panel says why at the next photo), the stage failed, or the
        // user's character has no face the face pipeline finds.
        console.warn(`ViewerApp: could not read how ${key}'s rig reads: ${error.message}`);
        panel.showReading(null);
      }
    }, READING_DELAY_MS));
  };

  #handleTransfer = ({ detail }) => {
    // A frame of the camera or a video: about until the next one is read.
    const options = detail.source === 'photo' ? undefined : { duration: FrameLoop.FOLLOW_SECONDS };
    for (const [character, rig] of Object.entries(detail.rigs)) {
      const panel = this.panels.get(character);
      if (panel?.state === 'ready') panel.animateTo(rig, options);
    }
    const file = this.#fileRig;
    const driver = file?.driver();
    const primaryRig = driver && detail.rigs[driver.primary];
    if (driver && primaryRig && this.panels.get(FILE_PANEL_KEY) === file.panel && file.panel.state === 'ready') {
      file.panel.animateTo(driver.rigFromPrimary(primaryRig), options);
    }
  };

  async #loadCharacters() {
    try {
      this.manifest = await Manifest.load(this.#manifestUrl);
    } catch (error) {
      this.#addPanel(new CharacterPanel({ key: 'manifest', title: 'Characters' })).showError(
        `${error.message}. The server serves the models at /models/; run \`npm start\`.`,
      );
      return;
    }
    // Nearly every visit reads a face: the networks load beside the characters, so that the first photo or
    // camera frame need not wait for them. A failure here is said at the first picture, which loads them again.
    this.#loadNetworks().catch(() => {});
    this.photos = new PhotoPanel({ networks: () => this.#loadNetworks() });
    this.photos.addEventListener('transfer', this.#handleTransfer);
    this.photos.connect(this.#photoArea);
    this.recorder = new TakeRecorder({ manifest: this.manifest, photos: this.photos, file: () => this.#takeFile() });
    this.recorder.connect(this.photos.element);
    const names = this.#requested ?? this.manifest.names;
    const loads = names.map((name) => {
      let entry;
      try {
        entry = this.manifest.character(name);
      } catch (error) {
        this.#addPanel(new CharacterPanel({ key: name, title: name })).showError(error.message);
        return false;
      }
      const panel = this.#addPanel(
        new CharacterPanel({
          key: entry.name,
          title: entry.title,
          subtitle: [entry.role, entry.description].filter(Boolean).join(' · '),
          classes: this.manifest.classes,
          onRigChange: this.#scheduleReading,
        }),
      );
      return panel.load(this.manifest.fileUrl(entry));
    });
    await Promise.all(loads);
  }

  /** The user's file as a take's character, while its panel shows it and something may drive it. */
  #takeFile() {
    const fileRig = this.#fileRig;
    if (!fileRig || this.panels.get(FILE_PANEL_KEY) !== fileRig.panel || fileRig.panel.state !== 'ready') return null;
    const { model } = fileRig.panel;
    return {
      name: fileRig.file.name,
      title: fileRig.file.name,
      bytes: fileRig.bytes,
      parameters: model.schema.parameterNames,
      rigOf: (detail) => {
        const driver = fileRig.driver();
        const primaryRig = driver && detail.rigs[driver.primary];
        return primaryRig ? driver.rigFromPrimary(primaryRig) : null;
      },
      morphWeightsOf: (rig) => model.morphWeightsOf(rig),
    };
  }

  /**
   * Says why a file cannot be shown: beside the picker while a file of the user's is on screen (it stays),
   * else in the file panel.
   */
  #refuseFile(title, message) {
    const shown = this.panels.get(FILE_PANEL_KEY);
    if (shown?.state === 'ready' && shown === this.#fileRig?.panel) {
      this.#sayFile('refused', `${message.replace(/\.$/, '')}. ${this.#fileRig.file.name} stays on screen.`);
    } else {
      this.#filePanel(title).showError(message);
    }
  }

  /** The toolbar's line about the user's file: which is opening (a status), or why one was refused (an alert). */
  #sayFile(state, text) {
    this.#fileMessage.dataset.state = state;
    this.#fileMessage.setAttribute('role', state === 'opening' ? 'status' : 'alert');
    this.#fileMessage.textContent = text;
    this.#fileMessage.hidden = false;
  }

  #filePanel(title) {
    this.#fileMessage.hidden = true;
    this.#fileRig?.teacher?.dispose();
    this.#fileRig = null;
    const panel = this.#addPanel(
      new CharacterPanel({
        key: FILE_PANEL_KEY,
        title,
        subtitle: 'Opened from your computer',
        classes: this.manifest?.classes ?? [],
        onRigChange: this.#scheduleReading,
      }),
    );
    panel.element.scrollIntoView({ block: 'nearest' });
    return panel;
  }

  #addPanel(panel) {
    const key = panel.element.dataset.character;
    this.panels.get(key)?.dispose();
    this.panels.set(key, panel);
    panel.connect(this.#grid);
    return panel;
  }
}

/** What a file's rig is not, when nothing drives it with no set-up. */
function unknownRig(model) {
  return model.vrm ? 'its VRM expressions are none of the presets faces drive (happy, angry, sad, surprised, '
    + 'blink, aa)' : 'its morph targets are not ARKit blendshapes';
}
