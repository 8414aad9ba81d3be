/**
 * File name endings the picker accepts: self-contained glTF (a .gltf only if its buffers are embedded), and
 * VRM avatars (a .vrm is a .glb with the VRM extension).
 */
const ACCEPTED = ['.glb', '.gltf', '.vrm'];

/**
 * Lets the user open a glTF file of their own with a file input; files dropped on the page come through
 * {@link ModelFilePicker#offer} (the viewer's FileDrop).
 */
export class ModelFilePicker {
  /**
   * @param {function(File): void} onFile - Called with each file the user picks or drops.
   * @param {function(string): void} onRefused - Called with a message when a file is not glTF or VRM.
   */
  constructor(onFile, onRefused) {
    /**
     * The picker: a label wrapping a file input.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('label');
    this.element.className = 'model-file-picker';
    const text = document.createElement('span');
    text.textContent = 'Open a .glb with morph targets or a .vrm avatar (or drop it on the page)';

    /**
     * The file input.
     *
     * @type {HTMLInputElement}
     */
    this.input = document.createElement('input');
    this.input.type = 'file';
    this.input.accept = ACCEPTED.join(',');
    this.element.append(text, this.input);

    this.#onFile = onFile;
    this.#onRefused = onRefused;
  }

  #onFile;
  #onRefused;

  #handleChange = () => {
    const [file] = this.input.files;
    if (file) this.offer(file);
    // Picking the same file again should load it again.
    this.input.value = '';
  };

  /**
   * Starts listening to the input.
   */
  connect() {
    this.input.addEventListener('change', this.#handleChange);
  }

  /**
   * Stops listening.
   */
  disconnect() {
    this.input.removeEventListener('change', this.#handleChange);
  }

  /**
   * Stops listening and removes the picker from the page.
   */
  dispose() {
    this.disconnect();
    this.element.remove();
  }

  /**
   * Opens a glTF or VRM file; anything else is refused with a message.
   *
   * @param {File} file - A file the user picked or dropped.
   */
  offer(file) {
    const name = file.name.toLowerCase();
    if (ACCEPTED.some((ending) => name.endsWith(ending))) this.#onFile(file);
    else {
      const endings = `${ACCEPTED.slice(0, -1).join(', ')} or ${ACCEPTED.at(-1)}`;
      this.#onRefused(`"${file.name}" is not a glTF or VRM file; open a ${endings} file`);
    }
  }
}
