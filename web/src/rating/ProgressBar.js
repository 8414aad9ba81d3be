/** A progress bar: how many of the rater's questions are answered. */
export class ProgressBar {
  constructor() {
    /**
     * The bar's element (a native `<progress>` with a text label for screen readers and phones).
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('div');
    this.element.className = 'rating-progress';
    this.#bar = document.createElement('progress');
    this.#label = document.createElement('span');
    this.element.append(this.#bar, this.#label);
  }

  #bar;
  #label;

  /**
   * @param {{done: number, total: number}} progress - From the API.
   */
  update({ done, total }) {
    this.#bar.max = Math.max(total, 1);
    this.#bar.value = done;
    this.#label.textContent = `${done} of ${total}`;
    this.element.dataset.done = String(done);
    this.element.dataset.total = String(total);
  }
}
