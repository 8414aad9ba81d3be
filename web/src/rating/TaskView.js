/**
 * One question on screen: its images, its prompt, one button per option. Keys 1-9 pick the option of that
 * number. Fires `answer` (detail `{value}`) once per question; `show` replaces the question. The questions of
 * one assignment show the same two images, so each is loaded once per assignment and freed when the next
 * assignment comes.
 */
export class TaskView extends EventTarget {
  /**
   * @param {(path: string) => Promise<string>} loadImage - Turns a task's image path into an object URL.
   */
  constructor(loadImage) {
    super();
    /**
     * The view's element.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('section');
    this.element.className = 'rating-task';
    this.#loadImage = loadImage;
    this.#onKey = (event) => this.#key(event);
    this.#onClick = (event) => {
      const button = event.target.closest('button[data-index]');
      if (button) this.#choose(this.#options[Number(button.dataset.index)]);
    };
  }

  #loadImage;
  #onKey;
  #onClick;
  #document = null;
  #options = [];
  #answered = false;
  #assignmentId = null;
  #objectUrls = new Map(); // image path -> object URL, for the assignment being shown

  /**
   * Starts listening for clicks and the keyboard shortcuts.
   *
   * @param {Document} document - Where the keys are typed.
   */
  connect(document) {
    this.#document = document;
    document.addEventListener('keydown', this.#onKey);
    this.element.addEventListener('click', this.#onClick);
  }

  /** Stops listening for clicks and keys. */
  disconnect() {
    this.#document?.removeEventListener('keydown', this.#onKey);
    this.element.removeEventListener('click', this.#onClick);
    this.#document = null;
  }

  /** Stops listening and frees the images. */
  dispose() {
    this.disconnect();
    this.#freeImages();
    this.element.replaceChildren();
  }

  /**
   * Shows a task (from the API); resolves once its images are on screen.
   *
   * @param {{kind: string, prompt: string, images: Object<string, string>, options: Array<string|number>}} task
   */
  async show(task) {
    if (task.assignment_id !== this.#assignmentId) this.#freeImages();
    this.#assignmentId = task.assignment_id ?? null;
    this.#answered = false;
    this.#options = task.options;
    const figures = document.createElement('div');
    figures.className = 'rating-images';
    const roles = Object.keys(task.images);
    const urls = await Promise.all(roles.map((role) => this.#image(task.images[role])));
    roles.forEach((role, index) => {
      const figure = document.createElement('figure');
      const image = document.createElement('img');
      image.src = urls[index];
      image.alt = role === 'human' ? 'the person' : 'the character';
      image.dataset.role = role;
      const caption = document.createElement('figcaption');
      caption.textContent = role === 'human' ? 'Person' : 'Character';
      figure.append(image, caption);
      figures.append(figure);
    });
    const prompt = document.createElement('h2');
    prompt.textContent = task.prompt;
    const buttons = document.createElement('div');
    buttons.className = 'rating-options';
    task.options.forEach((option, index) => {
      const button = document.createElement('button');
      button.type = 'button';
      button.dataset.value = String(option);
      button.dataset.index = String(index);
      const key = document.createElement('kbd');
      key.textContent = String(index + 1);
      button.append(key, ` ${option}`);
      buttons.append(button);
    });
    this.element.replaceChildren(...(roles.length ? [figures] : []), prompt, buttons);
    this.element.dataset.kind = task.kind;
  }

  #key(event) {
    if (event.altKey || event.ctrlKey || event.metaKey) return;
    const index = Number(event.key) - 1;
    if (Number.isInteger(index) && index >= 0 && index < this.#options.length) {
      event.preventDefault();
      this.#choose(this.#options[index]);
    }
  }

  #choose(value) {
    if (this.#answered) return;
    this.#answered = true;
    for (const button of this.element.querySelectorAll('button')) button.disabled = true;
    this.dispatchEvent(new CustomEvent('answer', { detail: { value } }));
  }

  async #image(path) {
    if (!this.#objectUrls.has(path)) this.#objectUrls.set(path, await this.#loadImage(path));
    return this.#objectUrls.get(path);
  }

  #freeImages() {
    for (const url of this.#objectUrls.values()) URL.revokeObjectURL(url);
    this.#objectUrls.clear();
    this.#assignmentId = null;
  }
}
