// The 1€ filter (web/src/face/OneEuroFilter.js) and the rig smoother built on it: jitter goes, a change of
// expression still comes through.
import { describe, expect, it } from 'vitest';

import { OneEuroFilter } from '../../web/src/face/OneEuroFilter.js';
import { RigSmoother } from '../../web/src/face/RigSmoother.js';

/** A value holding at 0.5 with noise of ±amplitude, frame after frame (a fixed pseudo-random sequence). */
function noisy(count, amplitude, seed = 1) {
  let state = seed;
  return Array.from({ length: count }, () => {
    state = (state * 1103515245 + 12345) % 2147483648;
    return 0.5 + amplitude * (2 * (state / 2147483648) - 1);
  });
}

const meanChange = (series) => series.slice(1).reduce((total, value, k) => total + Math.abs(value - series[k]), 0)
  / (series.length - 1);

describe('OneEuroFilter', () => {
  it('passes the first sample through and holds a constant', () => {
    const filter = new OneEuroFilter();
    expect(filter.filter(0.3, 10)).toBe(0.3);
    for (let k = 1; k < 20; k += 1) expect(filter.filter(0.3, 10 + k / 10)).toBeCloseTo(0.3, 12);
  });

  it('removes most of the jitter of a still value', () => {
    const filter = new OneEuroFilter({ minCutoff: 1, beta: 0 });
    const input = noisy(100, 0.05);
    const output = input.map((value, k) => filter.filter(value, k / 10));
    expect(meanChange(output)).toBeLessThan(meanChange(input) / 3);
  });

  it('follows a step faster as beta rises, and more slowly as minCutoff falls', () => {
    // Frames until the output is within 10% of a step from 0 to 1 at 10 frames a second.
    const lag = (options) => {
      const filter = new OneEuroFilter(options);
      for (let k = 0; k < 10; k += 1) filter.filter(0, k / 10);
      for (let k = 10; k < 100; k += 1) if (filter.filter(1, k / 10) >= 0.9) return k - 9;
      return Infinity;
    };
    expect(lag({ minCutoff: 1, beta: 0 })).toBeGreaterThan(lag({ minCutoff: 1, beta: 2 }));
    expect(lag({ minCutoff: 0.5, beta: 0 })).toBeGreaterThan(lag({ minCutoff: 1, beta: 0 }));
    expect(lag({ minCutoff: 1, beta: 2 })).toBeLessThanOrEqual(3);
  });

  it('takes frames at any rate, by their time; a frame not after the last returns the last output', () => {
    const steady = new OneEuroFilter({ minCutoff: 1, beta: 0 });
    const uneven = new OneEuroFilter({ minCutoff: 1, beta: 0 });
    steady.filter(0, 0);
    uneven.filter(0, 0);
    // Ten frames 0.1 s apart or five 0.2 s apart: after the same second, nearly the same output.
    for (let k = 1; k <= 10; k += 1) steady.filter(1, k / 10);
    for (let k = 1; k <= 5; k += 1) uneven.filter(1, k / 5);
    expect(Math.abs(steady.filter(1, 1.0) - uneven.filter(1, 1.0))).toBeLessThan(0.05);
    expect(uneven.filter(0, 0.5)).toBe(uneven.filter(1, 1.0));
  });

  it('starts again after reset()', () => {
    const filter = new OneEuroFilter();
    filter.filter(0, 0);
    filter.reset();
    expect(filter.filter(1, 0.1)).toBe(1);
  });

  it('refuses options it does not know, and cutoffs that are not positive', () => {
    expect(() => new OneEuroFilter({ cutoff: 1 })).toThrow('OneEuroFilter: unknown option cutoff');
    expect(() => new OneEuroFilter({ minCutoff: 0 })).toThrow('OneEuroFilter: minCutoff and derivativeCutoff must be above 0');
    expect(() => new OneEuroFilter({ beta: -1 })).toThrow('beta at least 0');
  });
});

describe('RigSmoother', () => {
  it('smooths every character\'s parameters apart, keeping them in [0, 1]', () => {
    const smoother = new RigSmoother();
    const jaw = noisy(60, 0.5, 7).map((value) => Math.min(1, Math.max(0, value)));
    const outputs = jaw.map((value, k) => smoother.smooth({ mira: { jawOpen: value, smile: 1 }, bolt: { jawOpen: 1 - value } }, k / 10));
    expect(Object.keys(outputs[0])).toEqual(['mira', 'bolt']);
    expect(Object.keys(outputs[0].mira)).toEqual(['jawOpen', 'smile']);
    const mira = outputs.map((rigs) => rigs.mira.jawOpen);
    const bolt = outputs.map((rigs) => rigs.bolt.jawOpen);
    expect(meanChange(mira)).toBeLessThan(meanChange(jaw) * 0.8);
    for (const value of [...mira, ...bolt]) expect(value >= 0 && value <= 1).toBe(true);
    outputs.forEach((rigs) => expect(rigs.mira.smile).toBe(1));
    // Bolt's filter is its own: its values mirror Mira's.
    mira.forEach((value, k) => expect(bolt[k]).toBeCloseTo(1 - value, 9));
  });

  it('forgets the past on reset()', () => {
    const smoother = new RigSmoother();
    smoother.smooth({ mira: { jawOpen: 0 } }, 0);
    smoother.reset();
    expect(smoother.smooth({ mira: { jawOpen: 1 } }, 0.1)).toEqual({ mira: { jawOpen: 1 } });
  });

  it('checks its options at once', () => {
    expect(() => new RigSmoother({ minCutoff: -1 })).toThrow('OneEuroFilter: minCutoff and derivativeCutoff must be above 0');
  });
});
