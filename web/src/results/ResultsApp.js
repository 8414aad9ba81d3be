import { AccuracyChart } from './AccuracyChart.js';
import { AccuracyTable } from './AccuracyTable.js';
import { ClosenessChart } from './ClosenessChart.js';
import { ConfusionChart } from './ConfusionChart.js';
import { FigureDownload } from './FigureDownload.js';
import { ResultsReading } from './ResultsReading.js';

const TOKEN_KEY = 'exprgen-admin-token';
const GROUPINGS = Object.freeze([
  ['known', 'its known label'],
  ['majority', "the raters' majority label of the person"],
]);
const METHOD_SERIES = AccuracyChart.SERIES.filter((series) => series.key !== 'human');

/**
 * The results page of a study (`results.html?study=1[&by=majority]`), for its researchers: asks for the admin
 * token (kept for the tab, or on this device when asked to), then draws the paper's figures (Table 2's
 * accuracy per class, Fig. 6's confusion, Fig. 8's closeness with intervals, Krippendorff's alpha), each with a
 * short reading, or says what it needs when it cannot be drawn; each figure downloads as SVG or PNG, the
 * answers as CSV or JSON.
 */
export class ResultsApp {
  /**
   * @param {{search: string}} options - The page's query string.
   */
  constructor({ search }) {
    const query = new URLSearchParams(search);
    /** @type {number} */
    this.studyId = Number(query.get('study'));
    /**
     * How each stimulus is classed: `known` (its photo's label) or `majority` (what most raters saw).
     *
     * @type {'known'|'majority'}
     */
    this.by = query.get('by') === 'majority' ? 'majority' : 'known';
    /**
     * Settles when the page shows results or says why not.
     *
     * @type {Promise<void>}
     */
    this.ready = Promise.resolve();
    this.#onSubmit = (event) => {
      event.preventDefault();
      this.#keepToken(this.#tokenInput.value, this.#remember.checked);
      this.ready = this.#load();
    };
    this.#onForget = () => {
      this.#keepToken('', false);
      this.#tokenInput.value = '';
      this.#show(this.#paragraph('The admin token is forgotten on this device.'));
    };
    this.#onGrouping = (event) => {
      this.by = event.target.value;
      const url = new URL(window.location.href);
      url.searchParams.set('by', this.by);
      window.history.replaceState(null, '', url);
      this.ready = this.#load();
    };
    this.#onClick = (event) => {
      const link = event.target.closest('[data-export], [data-figure]');
      if (!link) return;
      event.preventDefault();
      if (link.dataset.export) this.#downloadExport(link.dataset.export);
      else this.#downloadFigure(link);
    };
  }

  #onSubmit;
  #onForget;
  #onGrouping;
  #onClick;
  #root = null;
  #form = null;
  #tokenInput = null;
  #remember = null;
  #forget = null;
  #grouping = null;
  #output = null;
  /** @type {Map<string, FigureDownload>} */
  #figures = new Map();

  /**
   * Builds the page in `root` and loads the results if a token is known.
   *
   * @param {HTMLElement} root - The page's container.
   */
  connect(root) {
    this.#root = root;
    this.#form = document.createElement('form');
    this.#form.className = 'results-token';
    const label = Object.assign(document.createElement('label'), { textContent: 'Admin token ' });
    this.#tokenInput = Object.assign(document.createElement('input'), { type: 'password', name: 'token',
      autocomplete: 'current-password', required: true });
    this.#tokenInput.value = localStorage.getItem(TOKEN_KEY) ?? sessionStorage.getItem(TOKEN_KEY) ?? '';
    label.append(this.#tokenInput);
    const rememberLabel = document.createElement('label');
    this.#remember = Object.assign(document.createElement('input'), { type: 'checkbox', name: 'remember',
      checked: localStorage.getItem(TOKEN_KEY) !== null });
    rememberLabel.append(this.#remember, ' Remember on this device');
    const show = Object.assign(document.createElement('button'), { type: 'submit', textContent: 'Show results' });
    this.#forget = Object.assign(document.createElement('button'), { type: 'button', textContent: 'Forget token' });
    this.#form.append(label, rememberLabel, show, this.#forget);

    this.#grouping = document.createElement('fieldset');
    this.#grouping.className = 'results-grouping';
    this.#grouping.append(Object.assign(document.createElement('legend'), { textContent: 'Class each stimulus by' }));
    for (const [value, text] of GROUPINGS) {
      const option = document.createElement('label');
      const radio = Object.assign(document.createElement('input'), { type: 'radio', name: 'by', value,
        checked: value === this.by });
      option.append(radio, ` ${text}`);
      this.#grouping.append(option);
    }
    this.#output = document.createElement('div');
    root.append(this.#form, this.#grouping, this.#output);
    this.#form.addEventListener('submit', this.#onSubmit);
    this.#forget.addEventListener('click', this.#onForget);
    this.#grouping.addEventListener('change', this.#onGrouping);
    this.#output.addEventListener('click', this.#onClick);
    if (this.#tokenInput.value) this.ready = this.#load();
  }

  /** Removes the listeners. */
  disconnect() {
    this.#form?.removeEventListener('submit', this.#onSubmit);
    this.#forget?.removeEventListener('click', this.#onForget);
    this.#grouping?.removeEventListener('change', this.#onGrouping);
    this.#output?.removeEventListener('click', this.#onClick);
  }

  /** Disconnects and empties the page. */
  dispose() {
    this.disconnect();
    this.#figures.clear();
    this.#root?.replaceChildren();
  }

  #keepToken(token, remember) {
    localStorage.removeItem(TOKEN_KEY);
    sessionStorage.removeItem(TOKEN_KEY);
    if (token) (remember ? localStorage : sessionStorage).setItem(TOKEN_KEY, token);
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
      results = await (await this.#fetch(`/api/studies/${this.studyId}/results?by=${this.by}`)).json();
    } catch (error) {
      this.#show(this.#paragraph(error.message.replace('ResultsApp: ', '')));
      return;
    }
    this.#figures.clear();
    const { notes } = results;
    const grouping = GROUPINGS.find(([value]) => value === results.grouping.by)[1];
    const summary = this.#paragraph(`${results.raters} raters, ${results.responses} answers. Each stimulus is `
      + `classed by ${grouping}: ${results.grouping.classed} of the ${results.grouping.stimuli} answered stimuli have `
      + `a class${results.grouping.ties ? ` (${results.grouping.ties} people tie between two labels)` : ''}.`);
    summary.className = 'results-summary';
    const exports = document.createElement('p');
    for (const format of ['csv', 'json']) {
      const link = Object.assign(document.createElement('a'), { href: '#', textContent: `Download answers (${format.toUpperCase()})` });
      link.dataset.export = format;
      exports.append(link, ' ');
    }
    const accuracy = notes.accuracy ? [this.#note(notes.accuracy)] : [
      this.#figure('accuracy', AccuracyChart.draw(results), AccuracyChart.SERIES),
      AccuracyTable.draw(results), this.#reading(ResultsReading.accuracy(results))];
    const confusion = notes.confusion ? [this.#note(notes.confusion)] : (() => {
      const pair = document.createElement('div');
      pair.className = 'results-pair';
      for (const series of METHOD_SERIES) {
        pair.append(this.#figure(`confusion-${series.key}`,
          ConfusionChart.draw(results.classes, results.confusion.counts[series.key], series.key)));
      }
      return [pair, this.#reading(ResultsReading.confusion(results))];
    })();
    const closeness = notes.closeness ? [this.#note(notes.closeness)] : [
      this.#figure('closeness', ClosenessChart.draw(results), METHOD_SERIES),
      this.#reading(ResultsReading.closeness(results))];
    const alpha = notes.alpha ? [this.#note(notes.alpha)] : [this.#reading(ResultsReading.alpha(results))];
    alpha[0].classList.add('results-alpha');
    this.#show(summary, exports,
      this.#heading('Recognition accuracy (Table 2)'), ...accuracy,
      this.#heading('Person vs. character (Fig. 6)'), ...confusion,
      this.#heading('Closeness (Fig. 8)'), ...closeness,
      this.#heading("Agreement between raters (Krippendorff's alpha)"), ...alpha);
  }

  /** The figure with its SVG and PNG download links; `legend` is written into the files. */
  #figure(name, figure, legend = []) {
    this.#figures.set(name, new FigureDownload(figure, legend));
    const links = document.createElement('p');
    links.className = 'results-figure-downloads';
    for (const format of ['svg', 'png']) {
      const link = Object.assign(document.createElement('a'), { href: '#', textContent: format.toUpperCase() });
      Object.assign(link.dataset, { figure: name, format });
      links.append(link, ' ');
    }
    const wrapper = document.createElement('div');
    wrapper.className = 'results-figure';
    wrapper.append(figure, links);
    return wrapper;
  }

  async #downloadFigure(link) {
    const { figure, format } = link.dataset;
    try {
      await this.#figures.get(figure).save(format, `study-${this.studyId}-${figure}-by-${this.by}`);
    } catch (error) {
      this.#output.prepend(this.#paragraph(error.message));
    }
  }

  async #downloadExport(format) {
    try {
      const blob = await (await this.#fetch(`/api/studies/${this.studyId}/responses.${format}`)).blob();
      FigureDownload.saveBlob(blob, `study-${this.studyId}-responses.${format}`);
    } catch (error) {
      this.#output.prepend(this.#paragraph(error.message.replace('ResultsApp: ', '')));
    }
  }

  #heading(text) {
    return Object.assign(document.createElement('h2'), { textContent: text });
  }

  #reading(text) {
    return Object.assign(this.#paragraph(text), { className: 'results-reading' });
  }

  #note(text) {
    return Object.assign(this.#paragraph(text), { className: 'results-note' });
  }

  #paragraph(text) {
    return Object.assign(document.createElement('p'), { textContent: text });
  }

  #show(...parts) {
    this.#output.replaceChildren(...parts);
  }
}
