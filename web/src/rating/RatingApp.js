import { ProgressBar } from './ProgressBar.js';
import { RatingApi } from './RatingApi.js';
import { TaskView } from './TaskView.js';

/**
 * The rater's page: consent, instructions, the questions one by one with a progress bar, then the
 * completion code and the platform's redirect (or a polite ending for a rater screened out).
 * The study and the platform's parameters come from the link (`?study=1&PROLIFIC_PID=...`).
 */
export class RatingApp {
  /**
   * @param {{search: string, navigate?: (url: string) => void, redirectDelayMs?: number}} options - The page's
   *   query string; how to leave the page (default: `location.assign`), and after how long.
   */
  constructor({ search, navigate = (url) => window.location.assign(url), redirectDelayMs = 3000 }) {
    const { studyId, params } = RatingApi.parseLink(search);
    /** @type {Object<string, string>} The platform's parameters from the link. */
    this.params = params;
    /** @type {?RatingApi} */
    this.api = Number.isInteger(studyId) && studyId > 0 ? new RatingApi(studyId) : null;
    /** @type {ProgressBar} */
    this.progress = new ProgressBar();
    /**
     * Settles when the page has shown its first screen.
     *
     * @type {Promise<void>}
     */
    this.ready = Promise.resolve();
    this.#navigate = navigate;
    this.#redirectDelayMs = redirectDelayMs;
    this.#taskView = new TaskView((path) => this.api.imageUrl(path));
    this.#onAnswer = (event) => this.#answer(event.detail.value);
  }

  #navigate;
  #redirectDelayMs;
  #taskView;
  #onAnswer;
  #root = null;
  #screen = null;
  #task = null;
  #redirectTimer = null;

  /**
   * Builds the page inside `root` and shows the consent screen.
   *
   * @param {HTMLElement} root - The page's container.
   */
  connect(root) {
    this.#root = root;
    this.#screen = document.createElement('div');
    this.#screen.className = 'rating-screen';
    root.append(this.progress.element, this.#screen);
    this.progress.element.hidden = true;
    this.#taskView.addEventListener('answer', this.#onAnswer);
    this.#taskView.connect(root.ownerDocument);
    this.ready = this.#showConsent();
  }

  /** Stops listening and cancels a pending redirect. */
  disconnect() {
    this.#taskView.removeEventListener('answer', this.#onAnswer);
    this.#taskView.disconnect();
    clearTimeout(this.#redirectTimer);
  }

  /** Disconnects and empties the page. */
  dispose() {
    this.disconnect();
    this.#taskView.dispose();
    this.#root?.replaceChildren();
  }

  async #showConsent() {
    if (!this.api) {
      this.#message('This link is incomplete: it names no study. Please use the link your platform gave you.');
      return;
    }
    let study;
    try {
      study = await this.api.study();
    } catch (error) {
      this.#message(`This study cannot be opened: ${error.message.replace('RatingApi: ', '')}`);
      return;
    }
    if (study.notice && !this.api.hasSession(this.params)) { // paused or closed: no new participant
      this.#message(study.notice);
      return;
    }
    const title = document.createElement('h1');
    title.textContent = study.title;
    const text = document.createElement('p');
    text.className = 'rating-consent';
    text.textContent = study.consent_text;
    const agree = this.#button('I agree, continue', 'agree');
    agree.addEventListener('click', () => this.#start(study), { once: true });
    this.#screen.replaceChildren(title, text, agree);
  }

  async #start(study) {
    let started;
    try {
      started = await this.api.start(this.params);
    } catch (error) {
      this.#message(error.message.replace('RatingApi: ', ''));
      return;
    }
    if (started.preview) {
      this.#message('This is a preview. Accept the HIT to take part.');
      return;
    }
    const heading = document.createElement('h1');
    heading.textContent = 'Instructions';
    const text = document.createElement('p');
    text.textContent = study.instructions;
    const keys = document.createElement('p');
    keys.className = 'rating-hint';
    keys.textContent = 'Tip: the number keys pick an answer (1 for the first button, and so on).';
    const begin = this.#button('Begin', 'begin');
    begin.addEventListener('click', () => this.#advance(this.api.next()), { once: true });
    this.#screen.replaceChildren(heading, text, keys, begin);
  }

  async #advance(stepPromise) {
    let step;
    try {
      step = await stepPromise;
      if (step.task) await this.#taskView.show(step.task);
    } catch (error) {
      this.#message(error.message.replace('RatingApi: ', ''), true);
      return;
    }
    if (step.task) {
      this.#screen.replaceChildren(this.#taskView.element);
      this.#task = step.task;
    } else {
      this.#finish(step.finish);
    }
    // After the screen changed: the bar's count always matches what is on screen.
    this.progress.element.hidden = false;
    this.progress.update(step.progress);
  }

  #answer(value) {
    if (!this.#task) return;
    const task = this.#task;
    this.#task = null;
    this.#advance(this.api.answer(task, value).then((reply) => reply.next));
  }

  #finish(finish) {
    const heading = document.createElement('h1');
    heading.textContent = finish.status === 'completed' ? 'Done' : 'Thank you';
    const text = document.createElement('p');
    text.textContent = finish.message;
    const parts = [heading, text];
    if (finish.completion_code) {
      const code = document.createElement('p');
      code.className = 'rating-code';
      code.innerHTML = 'Your completion code: <strong></strong>';
      code.querySelector('strong').textContent = finish.completion_code;
      parts.push(code);
    }
    if (finish.redirect) {
      const note = document.createElement('p');
      note.className = 'rating-hint';
      note.textContent = 'Taking you back to your platform...';
      parts.push(note);
      this.#redirectTimer = setTimeout(() => this.#redirect(finish.redirect), this.#redirectDelayMs);
    }
    this.#screen.replaceChildren(...parts);
    this.#screen.dataset.finished = finish.status;
  }

  #redirect({ url, method, fields }) {
    if (method === 'GET') {
      this.#navigate(url);
      return;
    }
    // Mechanical Turk takes the answer as a form POST to its externalSubmit.
    const form = document.createElement('form');
    form.method = 'POST';
    form.action = url;
    for (const [name, value] of Object.entries(fields)) {
      const input = document.createElement('input');
      input.type = 'hidden';
      input.name = name;
      input.value = value;
      form.append(input);
    }
    this.#root.append(form);
    form.submit();
  }

  #message(text, retry = false) {
    const paragraph = document.createElement('p');
    paragraph.className = 'rating-message';
    paragraph.textContent = text;
    const parts = [paragraph];
    if (retry) {
      const again = this.#button('Try again', 'retry');
      again.addEventListener('click', () => this.#advance(this.api.next()), { once: true });
      parts.push(again);
    }
    this.#screen.replaceChildren(...parts);
  }

  #button(text, name) {
    const button = document.createElement('button');
    button.type = 'button';
    button.className = 'rating-primary';
    button.dataset.action = name;
    button.textContent = text;
    return button;
  }
}
