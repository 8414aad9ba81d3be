/** File name endings the picker accepts: self-contained glTF (a .gltf only if its buffers are embedded). */
const ACCEPTED = ['.glb', '.gltf'];

/**
 * Lets the user open a glTF file of their own, with a file input or by dropping it on the page.
 */
export class ModelFilePicker {
  /**
   * @param {function(File): void} onFile - Called with each file the user picks or drops.
   * @param {function(string): void} onRefused - Called with a message when a dropped file is not glTF.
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
    text.textContent = 'Open a .glb with morph targets (or drop it on the page)';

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
  #dropTarget = null;

  #handleChange = () => {
    const [file] = this.input.files;
    if (file) this.#offer(file);
    // Picking the same file again should load it again.
    this.input.value = '';
  };

  #handleDragOver = (event) => {
    if (!event.dataTransfer?.types.includes('Files')) return;
    event.preventDefault();
    event.dataTransfer.dropEffect = 'copy';
    this.#dropTarget.classList.add('dragging-file');
  };

  #handleDragLeave = (event) => {
    if (event.relatedTarget === null) this.#dropTarget.classList.remove('dragging-file');
  };

  #handleDrop = (event) => {
    if (!event.dataTransfer?.files.length) return;
    event.preventDefault();
    this.#dropTarget.classList.remove('dragging-file');
    this.#offer(event.dataTransfer.files[0]);
  };

  /**
   * Starts listening to the input and to files dropped on `dropTarget`.
   *
   * @param {HTMLElement} dropTarget - Where files may be dropped (usually `document.body`).
   */
  connect(dropTarget) {
    if (this.#dropTarget) this.disconnect();
    this.#dropTarget = dropTarget;
    this.input.addEventListener('change', this.#handleChange);
    dropTarget.addEventListener('dragover', this.#handleDragOver);
    dropTarget.addEventListener('dragleave', this.#handleDragLeave);
    dropTarget.addEventListener('drop', this.#handleDrop);
  }

  /**
   * Stops listening.
   */
  disconnect() {
    if (!this.#dropTarget) return;
    this.input.removeEventListener('change', this.#handleChange);
    this.#dropTarget.removeEventListener('dragover', this.#handleDragOver);
    this.#dropTarget.removeEventListener('dragleave', this.#handleDragLeave);
    this.#dropTarget.removeEventListener('drop', this.#handleDrop);
    this.#dropTarget.classList.remove('dragging-file');
    this.#dropTarget = null;
  }

  /**
   * Stops listening and removes the picker from the page.
   */
  dispose() {
    this.disconnect();
    this.element.remove();
  }

  #offer(file) {
    const name = file.name.toLowerCase();
    if (ACCEPTED.some((ending) => name.endsWith(ending))) this.#onFile(file);
    else this.#onRefused(`"${file.name}" is not a glTF file; open a ${ACCEPTED.join(' or ')} file`);
  }
}
