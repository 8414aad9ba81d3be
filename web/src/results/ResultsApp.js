import { AccuracyChart } from './AccuracyChart.js';
import { ClosenessChart } from './ClosenessChart.js';
import { ConfusionChart } from './ConfusionChart.js';

const TOKEN_KEY = 'exprgen-admin-token';

/**
 * The results page of a study (`results.html?study=1`), for its researchers: asks for the admin token,
 * then draws accuracy, confusion and closeness, lists the agreement, and offers the CSV and JSON exports.
 */
export class ResultsApp {
  /**
   * @param {{search: string}} options - The page's query string.
   */
  constructor({ search }) {
    /** @type {number} */
    this.studyId = Number(new URLSearchParams(search).get('study'));
    /**
     * Settles when the page shows results or says why not.
     *
     * @type {Promise<void>}
     */
    this.ready = Promise.resolve();
    this.#onSubmit = (event) => {
      event.preventDefault();
      sessionStorage.setItem(TOKEN_KEY, this.#tokenInput.value);
      this.ready = this.#load();
    };
    this.#onDownload = (event) => {
      const link = event.target.closest('a[data-export]');
      if (!link) return;
      event.preventDefault();
      this.#download(link.dataset.export);
    };
  }

  #onSubmit;
  #onDownload;
  #root = null;
  #form = null;
  #tokenInput = null;
  #output = null;

  /**
   * Builds the page in `root` and loads the results if a token is known.
   *
   * @param {HTMLElement} root - The page's container.
   */
  connect(root) {
    this.#root = root;
    this.#form = document.createElement('form');
    this.#form.className = 'results-token';
    this.#tokenInput = document.createElement('input');
    this.#tokenInput.type = 'password';
    this.#tokenInput.placeholder = 'admin token';
    this.#tokenInput.value = sessionStorage.getItem(TOKEN_KEY) ?? '';
    const show = document.createElement('button');
    show.textContent = 'Show results';
    this.#form.append(this.#tokenInput, show);
    this.#output = document.createElement('div');
    root.append(this.#form, this.#output);
    this.#form.addEventListener('submit', this.#onSubmit);
    this.#output.addEventListener('click', this.#onDownload);
    if (this.#tokenInput.value) this.ready = this.#load();
  }

  /** Removes the listeners. */
  disconnect() {
    this.#form?.removeEventListener('submit', this.#onSubmit);
    this.#output?.removeEventListener('click', this.#onDownload);
  }

  /** Disconnects and empties the page. */
  dispose() {
    this.disconnect();
    this.#root?.replaceChildren();
  }

  async #fetch(path) {
    const response = await fetch(path, { headers: { Authorization: `Bearer ${this.#tokenInput.value}` } });
    if (!response.ok) {
      const reply = await response.json().catch(() => ({}));
      throw new Error(`ResultsApp: ${reply.detail ?? `the server answered ${response.status}`}`);
    }
    return response;
  }

  async #load() {
    if (!Number.isInteger(this.studyId) || this.studyId < 1) {
      this.#show(this.#paragraph('Add ?study=ID to the address.'));
      return;
    }
    let results;
    try {
      results = await (await this.#fetch(`/api/studies/${this.studyId}/results`)).json();
    } catch (error) {
      this.#show(this.#paragraph(error.message.replace('ResultsApp: ', '')));
      return;
    }
    const heading = (text) => Object.assign(document.createElement('h2'), { textContent: text });
    const alpha = (value) => (value === null ? 'undefined' : value.toFixed(3));
    const agreement = this.#paragraph(`Krippendorff's alpha: person's expression ${alpha(results.alpha.human_label)}, `
      + `character's expression ${alpha(results.alpha.character_label)}, closeness (ordinal) `
      + `${alpha(results.alpha.closeness)}. ${results.raters} raters, ${results.responses} answers.`);
    agreement.className = 'results-alpha';
    const exports = document.createElement('p');
    for (const format of ['csv', 'json']) {
      const link = Object.assign(document.createElement('a'), { href: '#', textContent: `Download ${format.toUpperCase()}` });
      link.dataset.export = format;
      exports.append(link, ' ');
    }
    const confusion = document.createElement('div');
    confusion.className = 'results-pair';
    for (const method of ['exprgen', 'geometric']) {
      confusion.append(ConfusionChart.draw(results.classes, results.confusion.counts[method], method));
    }
    this.#show(agreement, exports, heading('Recognition accuracy'), AccuracyChart.draw(results),
      heading('Person vs. character'), confusion, heading('Closeness'), ClosenessChart.draw(results));
  }

  async #download(format) {
    try {
      const blob = await (await this.#fetch(`/api/studies/${this.studyId}/responses.${format}`)).blob();
      const url = URL.createObjectURL(blob);
      const link = Object.assign(document.createElement('a'), { href: url,
        download: `study-${this.studyId}-responses.${format}` });
      link.click();
      URL.revokeObjectURL(url);
    } catch (error) {
      this.#output.prepend(this.#paragraph(error.message.replace('ResultsApp: ', '')));
    }
  }

  #paragraph(text) {
    return Object.assign(document.createElement('p'), { textContent: text });
  }

  #show(...parts) {
    this.#output.replaceChildren(...parts);
  }
}
