/**
 * Files dropped anywhere on a target (the page's body): each is handed to `onFile`, and the target carries
 * the class `dragging-file` while a file is dragged over it.
 */
export class FileDrop {
  /**
   * @param {function(File): void} onFile - Called with the first file of each drop.
   */
  constructor(onFile) {
    this.#onFile = onFile;
  }

  #onFile;
  #target = null;

  #handleDragOver = (event) => {
    if (!event.dataTransfer?.types.includes('Files')) return;
    event.preventDefault();
    event.dataTransfer.dropEffect = 'copy';
    this.#target.classList.add('dragging-file');
  };

  #handleDragLeave = (event) => {
    if (event.relatedTarget === null) this.#target.classList.remove('dragging-file');
  };

  #handleDrop = (event) => {
    if (!event.dataTransfer?.files.length) return;
    event.preventDefault();
    this.#target.classList.remove('dragging-file');
    this.#onFile(event.dataTransfer.files[0]);
  };

  /**
   * Starts listening for files dropped on `target`.
   *
   * @param {HTMLElement} target - Where files may be dropped (usually `document.body`).
   */
  connect(target) {
    if (this.#target) this.disconnect();
    this.#target = target;
    target.addEventListener('dragover', this.#handleDragOver);
    target.addEventListener('dragleave', this.#handleDragLeave);
    target.addEventListener('drop', this.#handleDrop);
  }

  /**
   * Stops listening.
   */
  disconnect() {
    if (!this.#target) return;
    this.#target.removeEventListener('dragover', this.#handleDragOver);
    this.#target.removeEventListener('dragleave', this.#handleDragLeave);
    this.#target.removeEventListener('drop', this.#handleDrop);
    this.#target.classList.remove('dragging-file');
    this.#target = null;
  }

  /**
   * Same as {@link FileDrop#disconnect}: the drop target owns no element.
   */
  dispose() {
    this.disconnect();
  }
}
