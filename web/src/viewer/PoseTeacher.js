import { PoseMap } from '../rigs/PoseMap.js';

/** Prefix of the browser-storage key a rig's poses are kept under (the rest is its parameter names). */
const STORAGE_PREFIX = 'exprgen-pose-map:';

/**
 * Teaches a character of the user's own to follow faces: the user poses it with its sliders and says which
 * expression the pose shows, one button per class; from the first pose on, the panel follows faces through a
 * {@link PoseMap}. The poses are kept in the browser for this rig (its parameter names) and can be downloaded
 * as JSON and loaded again; a file that is not a map for this rig is refused with the reason, and the poses
 * already made stay.
 */
export class PoseTeacher {
  /**
   * @param {{primary: Object, parameters: string[], classes: string[], rig: function(): Object<string, number>,
   *   storage?: ?Storage, onChange?: function(?PoseMap): void}} options - `primary`: the primary's manifest
   *   entry; `parameters`: the character's parameter names; `classes`: the buttons' order; `rig`: the
   *   character's rig now (what a button takes as the pose); `storage`: where poses are kept (default the
   *   page's localStorage; null: nowhere); `onChange`: called with the map after each change (null: none).
   */
  constructor({ primary, parameters, classes, rig, storage = globalThis.localStorage ?? null, onChange = () => {} }) {
    /**
     * The teacher's container.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('div');
    this.element.className = 'pose-teacher';

    /**
     * The map from the poses so far, or null before the first.
     *
     * @type {?PoseMap}
     */
    this.map = null;

    this.#primary = primary;
    this.#parameters = [...parameters];
    this.#rig = rig;
    this.#storage = storage;
    this.#onChange = onChange;

    const heading = document.createElement('p');
    heading.className = 'pose-teacher-heading';
    heading.textContent = 'Teach it to follow faces: pose it with its sliders, then say which expression the '
      + 'pose shows.';
    this.#buttons = document.createElement('div');
    this.#buttons.className = 'pose-teacher-classes';
    for (const name of classes) {
      const button = document.createElement('button');
      button.type = 'button';
      button.dataset.class = name;
      button.textContent = name;
      button.title = `Use the pose on screen for ${name}`;
      button.setAttribute('aria-pressed', 'false');
      this.#buttons.append(button);
    }
    const actions = document.createElement('div');
    actions.className = 'pose-teacher-actions';
    this.#forget = this.#actionButton('forget', 'Forget poses');
    this.#download = this.#actionButton('download', 'Download map');
    const load = document.createElement('label');
    load.className = 'pose-teacher-load';
    load.textContent = 'Load map';
    this.#input = document.createElement('input');
    this.#input.type = 'file';
    this.#input.accept = '.json,application/json';
    load.append(this.#input);
    actions.append(this.#forget, this.#download, load);
    this.#status = document.createElement('p');
    this.#status.className = 'pose-teacher-status';
    this.#status.setAttribute('role', 'status');
    this.element.append(heading, this.#buttons, actions, this.#status);

    this.#restore();
  }

  #primary;
  #parameters;
  #rig;
  #storage;
  #onChange;
  #buttons;
  #forget;
  #download;
  #input;
  #status;
  #downloadUrl = null;

  /**
   * The key its poses are kept under in the browser's storage.
   *
   * @type {string}
   */
  get storageKey() {
    return `${STORAGE_PREFIX}${this.#parameters.join(',')}`;
  }

  /**
   * Puts the teacher in `container` and starts listening to its buttons and file input.
   *
   * @param {HTMLElement} container - Where it goes (the character's panel).
   */
  connect(container) {
    container.append(this.element);
    this.element.addEventListener('click', this.#handleClick);
    this.#input.addEventListener('change', this.#handleFile);
  }

  /**
   * Stops listening.
   */
  disconnect() {
    this.element.removeEventListener('click', this.#handleClick);
    this.#input.removeEventListener('change', this.#handleFile);
  }

  /**
   * Stops listening, removes the teacher from the page and releases its download.
   */
  dispose() {
    this.disconnect();
    this.element.remove();
    if (this.#downloadUrl) URL.revokeObjectURL(this.#downloadUrl);
    this.#downloadUrl = null;
  }

  /**
   * Takes the character's rig now as its pose for a class.
   *
   * @param {string} name - The class.
   */
  pose(name) {
    this.#use(PoseMap.fit({ primary: this.#primary, parameters: this.#parameters,
      poses: { ...this.map?.poses, [name]: this.#rig() } }));
  }

  /**
   * Loads a saved map; a map that is not for this rig is refused, and the poses already made stay.
   *
   * @param {string} text - The file's text.
   * @returns {boolean} Whether it was loaded (the status says why not).
   */
  load(text) {
    let map;
    try {
      map = PoseMap.fromJSON(JSON.parse(text), { primary: this.#primary, parameters: this.#parameters });
    } catch (error) {
      const reason = error instanceof SyntaxError ? `PoseMap: the file is not JSON (${error.message})` : error.message;
      this.#say(`${reason}. The poses you had are kept.`, true);
      return false;
    }
    this.#use(map);
    return true;
  }

  #use(map) {
    this.map = map;
    try {
      this.#storage?.setItem(this.storageKey, JSON.stringify(map));
    } catch (error) {
      // Storage full or refused (private windows): the map still works for this visit.
      console.warn(`PoseTeacher: could not keep the poses in this browser: ${error.message}`);
    }
    this.#show();
    this.#onChange(map);
  }

  #restore() {
    let saved = null;
    try {
      saved = this.#storage?.getItem(this.storageKey) ?? null;
    } catch {
      saved = null;
    }
    if (saved !== null) {
      try {
        this.map = PoseMap.fromJSON(JSON.parse(saved), { primary: this.#primary, parameters: this.#parameters });
      } catch (error) {
        console.warn(`PoseTeacher: the poses kept for this rig could not be used: ${error.message}`);
      }
    }
    this.#show();
  }

  #show() {
    const posed = this.map?.classes ?? [];
    const primary = this.#primary.title ?? this.#primary.name;
    for (const button of this.#buttons.querySelectorAll('button')) {
      button.setAttribute('aria-pressed', String(posed.includes(button.dataset.class)));
    }
    this.#forget.disabled = posed.length === 0;
    this.#download.disabled = posed.length === 0;
    this.#say(posed.length
      ? `Poses for ${posed.join(', ')}: faces drive it through ${primary}'s rig; an expression with no `
        + 'pose leaves it at rest.'
      : 'No pose yet: faces do not drive it.', false);
  }

  #say(text, isError) {
    this.#status.textContent = text;
    this.#status.classList.toggle('error', isError);
  }

  #actionButton(action, text) {
    const button = document.createElement('button');
    button.type = 'button';
    button.dataset.action = action;
    button.textContent = text;
    return button;
  }

  #handleClick = (event) => {
    const button = event.target.closest('button');
    if (!button || !this.element.contains(button) || button.disabled) return;
    if (button.dataset.class) {
      this.pose(button.dataset.class);
    } else if (button.dataset.action === 'forget') {
      this.map = null;
      try {
        this.#storage?.removeItem(this.storageKey);
      } catch (error) {
        console.warn(`PoseTeacher: could not forget the poses kept in this browser: ${error.message}`);
      }
      this.#show();
      this.#onChange(null);
    } else if (button.dataset.action === 'download') {
      if (this.#downloadUrl) URL.revokeObjectURL(this.#downloadUrl);
      const json = JSON.stringify(this.map, null, 2);
      this.#downloadUrl = URL.createObjectURL(new Blob([json], { type: 'application/json' }));
      const link = document.createElement('a');
      link.href = this.#downloadUrl;
      link.download = 'pose-map.json';
      link.click();
    }
  };

  #handleFile = async () => {
    const [file] = this.#input.files;
    this.#input.value = '';
    if (!file) return;
    this.load(await file.text());
  };
}
