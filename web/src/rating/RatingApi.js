/** Reading the page's study link, and retrying network failures with the same idempotency key. */
const PLATFORM_PARAMS = [
  'PROLIFIC_PID', 'STUDY_ID', 'SESSION_ID', 'workerId', 'assignmentId', 'hitId', 'turkSubmitTo', 'participant',
];

/** Pauses between retries of a request that got no answer (a dropped connection, a server restart). */
const RETRY_DELAYS_MS = [250, 1000, 3000];

/**
 * The rating API of one study, for one rater: starts the session, asks for tasks, sends answers.
 * Answers carry an idempotency key, and a request that got no reply is sent again with the same key, so a
 * flaky connection never stores an answer twice.
 */
export class RatingApi {
  /**
   * @param {number} studyId - The study, from the link's `study` parameter.
   * @param {{fetch?: typeof fetch, storage?: Storage, origin?: string}} [options] - Injected for tests.
   */
  constructor(studyId, { fetch: fetchImpl = globalThis.fetch.bind(globalThis), storage = globalThis.sessionStorage,
    origin = '' } = {}) {
    if (!Number.isInteger(studyId) || studyId < 1) throw new Error(`RatingApi: bad study id ${studyId}`);
    /** @type {number} */
    this.studyId = studyId;
    /**
     * The rater's token once the session started (the session key, kept in sessionStorage, so a reload
     * continues).
     *
     * @type {?string}
     */
    this.token = null;
    this.#fetch = fetchImpl;
    this.#storage = storage;
    this.#origin = origin;
  }

  #fetch;
  #storage;
  #origin;

  /**
   * The study id and platform parameters of a study link.
   *
   * @param {string} search - `location.search`.
   * @returns {{studyId: number, params: Object<string, string>}}
   */
  static parseLink(search) {
    const query = new URLSearchParams(search);
    const studyId = Number(query.get('study'));
    const params = {};
    for (const name of PLATFORM_PARAMS) {
      if (query.has(name)) params[name] = query.get(name);
    }
    return { studyId, params };
  }

  /**
   * What a rater may read of the study before joining: title, instructions, consent text.
   *
   * @returns {Promise<{id: number, title: string, instructions: string, consent_text: string}>}
   */
  study() {
    return this.#request('GET', `/api/studies/${this.studyId}/public`);
  }

  /**
   * Joins the study (the rater consented), or resumes the session this tab already started. The session key
   * is drawn here and kept in sessionStorage before it is sent: it becomes the rater token, so a reload, or a
   * start whose reply was lost, sends the same key again and the server resumes that session.
   *
   * @param {Object<string, string>} params - The platform's parameters, as in the link.
   * @returns {Promise<{preview: boolean, resumed: boolean}>}
   */
  async start(params) {
    const storageKey = this.#sessionStorageKey(params);
    const sessionKey = this.#storage?.getItem(storageKey) ?? RatingApi.drawSessionKey();
    this.#storage?.setItem(storageKey, sessionKey);
    const reply = await this.#request('POST', `/api/studies/${this.studyId}/sessions`,
      { consent: true, ...params, session_key: sessionKey });
    if (!reply.preview) this.token = reply.token;
    return { preview: reply.preview, resumed: Boolean(reply.resumed) };
  }

  /**
   * Whether this tab started a session with these parameters (a reload, which a paused study lets go on).
   *
   * @param {Object<string, string>} params - The platform's parameters, as in the link.
   * @returns {boolean}
   */
  hasSession(params) {
    return (this.#storage?.getItem(this.#sessionStorageKey(params)) ?? null) !== null;
  }

  #sessionStorageKey(params) {
    return `exprgen-rater-${this.studyId}-${JSON.stringify(params)}`;
  }

  /**
   * A new session key: 32 random bytes, base64url (43 characters), as the server expects.
   *
   * @returns {string}
   */
  static drawSessionKey() {
    const bytes = crypto.getRandomValues(new Uint8Array(32));
    return btoa(String.fromCharCode(...bytes)).replaceAll('+', '-').replaceAll('/', '_').replace(/=+$/, '');
  }

  /**
   * The current question, or the ending.
   *
   * @returns {Promise<{task: ?Object, progress: {done: number, total: number}, finish: ?Object}>}
   */
  next() {
    return this.#request('POST', '/api/tasks/next');
  }

  /**
   * Answers a task; the reply carries the next step.
   *
   * @param {Object} task - The task being answered.
   * @param {string|number} value - An expression label, or a closeness score 1-5.
   * @returns {Promise<{accepted: boolean, next: Object}>}
   */
  answer(task, value) {
    const body = { idempotency_key: crypto.randomUUID().replaceAll('-', ''), kind: task.kind };
    if (task.kind === 'attention') body.check_index = task.check_index;
    else body.assignment_id = task.assignment_id;
    if (task.kind === 'closeness') body.closeness = value;
    else body.label = value;
    return this.#request('POST', '/api/answers', body);
  }

  /**
   * An image of the rater's own task, as an object URL (the request needs the rater's token).
   *
   * @param {string} path - From the task's `images`.
   * @returns {Promise<string>} Revoke it with URL.revokeObjectURL when done.
   */
  async imageUrl(path) {
    const response = await this.#send('GET', path);
    if (!response.ok) throw new Error(`RatingApi: image ${path} answered ${response.status}`);
    return URL.createObjectURL(await response.blob());
  }

  async #request(method, path, body) {
    const response = await this.#send(method, path, body);
    const reply = await response.json().catch(() => ({}));
    if (!response.ok) {
      const detail = Array.isArray(reply.detail) ? reply.detail.map((d) => d.msg).join('; ') : reply.detail;
      const error = new Error(`RatingApi: ${detail ?? `the server answered ${response.status}`}`);
      error.status = response.status;
      throw error;
    }
    return reply;
  }

  async #send(method, path, body) {
    const headers = { Accept: 'application/json' };
    if (this.token) headers['X-Rater-Token'] = this.token;
    if (body !== undefined) headers['Content-Type'] = 'application/json';
    const init = { method, headers, body: body === undefined ? undefined : JSON.stringify(body) };
    for (let attempt = 0; ; attempt += 1) {
      try {
        return await this.#fetch(`${this.#origin}${path}`, init);
      } catch (error) {
        if (attempt >= RETRY_DELAYS_MS.length) {
          throw new Error(`RatingApi: the server cannot be reached (${error.message}); check your connection`);
        }
        await new Promise((resolve) => setTimeout(resolve, RETRY_DELAYS_MS[attempt]));
      }
    }
  }
}
