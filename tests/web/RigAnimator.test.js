import { describe, expect, it } from 'vitest';
import { CharacterModel } from '../../web/src/stage/CharacterModel.js';
import { RigAnimator } from '../../web/src/stage/RigAnimator.js';
import { createCharacterRoot } from './fixtures.js';

const linear = (t) => t;

function setup(options) {
  const model = new CharacterModel(createCharacterRoot());
  return { model, animator: new RigAnimator(model, options) };
}

describe('RigAnimator', () => {
  it('interpolates from the current rig to the target over the duration', async () => {
    const { model, animator } = setup({ duration: 1, easing: linear });
    model.setRig({ browUp: 1 });
    const finished = animator.animateTo({ jawOpen: 0.8 });
    expect(animator.isAnimating).toBe(true);
    expect(animator.update(0.25)).toBe(true);
    expect(model.getRig().browUp).toBeCloseTo(0.75);
    expect(model.getRig().jawOpen).toBeCloseTo(0.2);
    animator.update(0.25);
    expect(model.getRig().browUp).toBeCloseTo(0.5);
    expect(model.getRig().jawOpen).toBeCloseTo(0.4);
    expect(animator.update(0.6)).toBe(false);
    expect(model.getRig()).toEqual({ browUp: 0, jawOpen: 0.8, smile: 0 });
    await expect(finished).resolves.toBe(true);
    expect(animator.isAnimating).toBe(false);
  });

  it('eases in and out by default: slow at both ends, halfway at half time', () => {
    const { model, animator } = setup({ duration: 1 });
    animator.animateTo({ smile: 1 });
    animator.update(0.1);
    const early = model.getRig().smile;
    expect(early).toBeGreaterThan(0);
    expect(early).toBeLessThan(0.1);
    animator.update(0.4);
    expect(model.getRig().smile).toBeCloseTo(0.5);
    animator.update(0.4);
    expect(model.getRig().smile).toBeGreaterThan(0.9);
  });

  it('ends exactly on the target whatever the easing does, and never leaves [0, 1]', () => {
    const overshoot = (t) => t * 1.5; // reaches 1.5 at the end
    const { model, animator } = setup({ duration: 1, easing: overshoot });
    animator.animateTo({ smile: 1 });
    animator.update(0.9); // eased 1.35: would be 1.35
    expect(model.getRig().smile).toBe(1);
    animator.update(0.1);
    expect(model.getRig().smile).toBe(1);
  });

  it('a new animation stops the running one and starts from where the model is', async () => {
    const { model, animator } = setup({ duration: 1, easing: linear });
    const first = animator.animateTo({ smile: 1 });
    animator.update(0.5);
    const second = animator.animateTo({ smile: 0 }, { duration: 2 });
    await expect(first).resolves.toBe(false);
    animator.update(1);
    expect(model.getRig().smile).toBeCloseTo(0.25);
    animator.update(1);
    await expect(second).resolves.toBe(true);
    expect(model.getRig().smile).toBe(0);
  });

  it('stop() leaves the model where it is', async () => {
    const { model, animator } = setup({ duration: 1, easing: linear });
    const finished = animator.animateTo({ jawOpen: 1 });
    animator.update(0.3);
    animator.stop();
    await expect(finished).resolves.toBe(false);
    expect(animator.update(1)).toBe(false);
    expect(model.getRig().jawOpen).toBeCloseTo(0.3);
  });

  it('a zero duration jumps at once', async () => {
    const { model, animator } = setup();
    await expect(animator.animateTo({ browUp: 0.6 }, { duration: 0 })).resolves.toBe(true);
    expect(model.getRig().browUp).toBe(0.6);
  });

  it('refuses a bad target before changing anything', () => {
    const { model, animator } = setup();
    expect(() => animator.animateTo({ wink: 1 })).toThrow(/^CharacterModel: unknown parameter "wink"/);
    expect(() => animator.animateTo({ smile: 2 })).toThrow(/^CharacterModel: parameter "smile" is 2, outside \[0, 1\]$/);
    expect(() => animator.animateTo({}, { duration: -1 })).toThrow(/^RigAnimator: duration must be >= 0 seconds/);
    expect(animator.isAnimating).toBe(false);
    expect(model.getRig()).toEqual({ browUp: 0, jawOpen: 0, smile: 0 });
  });

  it('ignores negative time steps', () => {
    const { model, animator } = setup({ duration: 1, easing: linear });
    animator.animateTo({ smile: 1 });
    animator.update(0.5);
    animator.update(-10);
    expect(model.getRig().smile).toBeCloseTo(0.5);
  });
});
