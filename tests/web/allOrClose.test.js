// Loading side by side, all or none (web/src/face/allOrClose.js): what FacePipeline and PhotoTransfer load
// their networks with.
import { describe, expect, it } from 'vitest';

import { allOrClose } from '../../web/src/face/allOrClose.js';

/** A thing that loads after `ms` (or fails with `error`), and counts its close() calls. */
function loading(name, { ms = 0, error = null } = {}) {
  const thing = { name, closed: 0, async close() { this.closed += 1; } };
  const promise = new Promise((resolve, reject) => setTimeout(() => (error ? reject(error) : resolve(thing)), ms));
  return { thing, promise };
}

describe('allOrClose', () => {
  it('gives every thing in the order given, nulls kept, nothing closed', async () => {
    const slow = loading('slow', { ms: 20 });
    const fast = loading('fast');
    expect(await allOrClose([slow.promise, null, fast.promise])).toEqual([slow.thing, null, fast.thing]);
    expect(slow.thing.closed + fast.thing.closed).toBe(0);
  });

  it('closes what loaded when one fails, after the slower ones load too, and throws the first failure', async () => {
    const loaded = loading('loaded');
    const slow = loading('slow', { ms: 20 });
    const first = loading('first', { error: new Error('BlazeFace: could not load') });
    const second = loading('second', { ms: 5, error: new Error('FaceMesh: could not load') });
    await expect(allOrClose([loaded.promise, first.promise, slow.promise, second.promise, null]))
      .rejects.toThrow('BlazeFace: could not load');
    expect([loaded.thing.closed, slow.thing.closed]).toEqual([1, 1]);
  });
});
