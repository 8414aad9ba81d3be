import { describe, expect, test } from 'vitest';
import { RatingApi } from '../../web/src/rating/RatingApi.js';

/** A fake fetch: answers from `replies` in turn (an Error is thrown as a network failure); records calls. */
function fakeFetch(replies) {
  const calls = [];
  const fetch = async (url, init) => {
    calls.push({ url, ...init, body: init.body === undefined ? undefined : JSON.parse(init.body) });
    const reply = replies.shift();
    if (reply instanceof Error) throw reply;
    return new Response(JSON.stringify(reply.body), { status: reply.status ?? 200 });
  };
  return { fetch, calls };
}

function memoryStorage() {
  const items = new Map();
  return { getItem: (key) => items.get(key) ?? null, setItem: (key, value) => items.set(key, value) };
}

describe('RatingApi', () => {
  test('reads the study and only the platform parameters from a link', () => {
    const link = RatingApi.parseLink('?study=4&PROLIFIC_PID=p1&STUDY_ID=s&SESSION_ID=x&utm_source=mail');
    expect(link).toEqual({ studyId: 4, params: { PROLIFIC_PID: 'p1', STUDY_ID: 's', SESSION_ID: 'x' } });
    expect(() => new RatingApi(0)).toThrow('RatingApi: bad study id 0');
  });

  test('draws a session key once per tab: a reload resumes the session with it', async () => {
    const { fetch, calls } = fakeFetch([
      { status: 201, body: { preview: false, token: 'unused' } },
      { status: 200, body: { preview: false, resumed: true, token: 'unused' } },
      { body: { task: null, progress: { done: 0, total: 0 }, finish: {} } }]);
    const storage = memoryStorage();
    const api = new RatingApi(4, { fetch, storage });
    expect(await api.start({ PROLIFIC_PID: 'p1' })).toEqual({ preview: false, resumed: false });
    const key = calls[0].body.session_key;
    expect(key).toMatch(/^[A-Za-z0-9_-]{43}$/);
    expect(calls[0].body).toEqual({ consent: true, PROLIFIC_PID: 'p1', session_key: key });
    const again = new RatingApi(4, { fetch, storage });
    expect(again.hasSession({ PROLIFIC_PID: 'p1' })).toBe(true); // what lets a reload past a paused study
    expect(again.hasSession({ PROLIFIC_PID: 'p2' })).toBe(false);
    expect(new RatingApi(5, { fetch, storage }).hasSession({ PROLIFIC_PID: 'p1' })).toBe(false);
    expect(await again.start({ PROLIFIC_PID: 'p1' })).toEqual({ preview: false, resumed: true });
    expect(calls[1].body.session_key).toBe(key);
    await again.next();
    expect(calls[2].headers['X-Rater-Token']).toBe('unused');
    expect(RatingApi.drawSessionKey()).not.toBe(RatingApi.drawSessionKey());
  });

  test('a start whose reply was lost is sent again with the same key', async () => {
    const { fetch, calls } = fakeFetch([new TypeError('network down'), { status: 201, body: { preview: false, token: 't' } }]);
    const api = new RatingApi(2, { fetch, storage: memoryStorage() });
    await api.start({ participant: 'p9' });
    expect(calls).toHaveLength(2);
    expect(calls[1].body.session_key).toBe(calls[0].body.session_key);
    expect(api.token).toBe('t');
  });

  test('answers carry the right fields, and a retry after a network failure keeps the key', async () => {
    const { fetch, calls } = fakeFetch([new TypeError('network down'), { body: { accepted: true, next: {} } },
      { body: { accepted: true, next: {} } }]);
    const api = new RatingApi(1, { fetch, storage: memoryStorage() });
    await api.answer({ kind: 'closeness', assignment_id: 7 }, 4);
    expect(calls).toHaveLength(2);
    expect(calls[0].body).toEqual(calls[1].body);
    expect(calls[1].body).toMatchObject({ kind: 'closeness', assignment_id: 7, closeness: 4 });
    expect(calls[1].body.idempotency_key).toMatch(/^[0-9a-f]{32}$/);
    await api.answer({ kind: 'attention', check_index: 0 }, 'joy');
    expect(calls[2].body).toMatchObject({ kind: 'attention', check_index: 0, label: 'joy' });
    expect(calls[2].body.idempotency_key).not.toBe(calls[1].body.idempotency_key);
  });

  test('says what the server refused', async () => {
    const { fetch } = fakeFetch([{ status: 409, body: { detail: 'This session has ended; no more answers are taken.' } },
      { status: 422, body: { detail: [{ msg: 'first problem' }, { msg: 'second' }] } }]);
    const api = new RatingApi(1, { fetch, storage: memoryStorage() });
    await expect(api.next()).rejects.toThrow('RatingApi: This session has ended');
    await expect(api.next()).rejects.toThrow('RatingApi: first problem; second');
  });
});
