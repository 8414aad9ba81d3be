import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { describe, expect, it } from 'vitest';
import { VrmRig } from '../../web/src/rigs/VrmRig.js';

const repo = new URL('../../', import.meta.url);
const manifest = JSON.parse(readFileSync(fileURLToPath(new URL('models/manifest.json', repo)), 'utf8'));
const primary = manifest.characters.find((entry) => entry.role === 'primary');
const keyPose = (name) => primary.keyPoses.find((pose) => pose.name === name).rig;

// What VRoid exports, in VRM 1.0 names (three-vrm gives 0.x files the same), without custom expressions.
const PRESETS = ['neutral', 'happy', 'angry', 'sad', 'relaxed', 'surprised', 'aa', 'ih', 'ou', 'ee', 'oh', 'blink',
  'blinkLeft', 'blinkRight', 'lookUp', 'lookDown', 'lookLeft', 'lookRight'];
const EMOTIONS = { anger: 'angry', joy: 'happy', sadness: 'sad', surprise: 'surprised' };

describe('VrmRig', () => {
  it('gives each class\'s strongest key pose its expression, and nothing else', () => {
    const vrm = VrmRig.bind(PRESETS, primary);
    expect(vrm.primary).toBe('mira');
    expect(vrm.classes).toEqual(['anger', 'disgust', 'fear', 'joy', 'sadness', 'surprise']);
    expect(vrm.ownMoves).toEqual(['blinkLeft', 'blinkRight', 'aa', 'ou']);
    for (const [name, expression] of Object.entries(EMOTIONS)) {
      const rig = vrm.rigFromPrimary(keyPose(`${name}-3`));
      expect(rig[expression], name).toBeCloseTo(1, 2);
      for (const other of Object.values(EMOTIONS).filter((value) => value !== expression)) {
        expect(rig[other], `${name} ${other}`).toBeLessThan(0.05);
      }
      // The pose's own open jaw and lids are the expression's: no extra aa or blink on top of it.
      for (const own of vrm.ownMoves) expect(rig[own], `${name} ${own}`).toBeLessThan(0.05);
      expect(Object.keys(rig).sort()).toEqual([...PRESETS].sort());
    }
    const faint = vrm.rigFromPrimary(keyPose('joy-1')).happy;
    expect(faint).toBeGreaterThan(0.2);
    expect(faint).toBeLessThan(0.6);
  });

  it('shows disgust and fear by custom expressions of those names, else by a blend of presets', () => {
    const blended = VrmRig.bind(PRESETS, primary).rigFromPrimary(keyPose('disgust-3'));
    expect(blended.angry).toBeCloseTo(0.5, 2);
    expect(blended.sad).toBeCloseTo(0.5, 2);
    const fear = VrmRig.bind(PRESETS, primary).rigFromPrimary(keyPose('fear-3'));
    expect(fear.surprised).toBeCloseTo(0.6, 2);
    expect(fear.sad).toBeCloseTo(0.4, 2);
    const custom = VrmRig.bind([...PRESETS, 'disgust', 'fear'], primary).rigFromPrimary(keyPose('disgust-3'));
    expect(custom.disgust).toBeCloseTo(1, 2);
    expect(custom.angry).toBeLessThan(0.05);
  });

  it('gives the primary\'s blink and jaw beside her expressions to the avatar\'s own blink and mouth', () => {
    const vrm = VrmRig.bind(PRESETS, primary);
    const rig = vrm.rigFromPrimary({ eyeClose_L: 1, jawOpen: 0.6 });
    expect(rig.blinkLeft).toBeCloseTo(1, 2);
    expect(rig.sad).toBeLessThan(0.05);
    expect(rig.blinkRight).toBeLessThan(0.05);
    expect(rig.aa).toBeCloseTo(0.6, 2);
    expect(vrm.rigFromPrimary({})).toEqual(Object.fromEntries(PRESETS.map((name) => [name, 0])));
    // An avatar with one blink for both eyes gets their mean.
    const oneBlink = VrmRig.bind(['happy', 'blink'], primary);
    expect(oneBlink.ownMoves).toEqual(['blink']);
    expect(oneBlink.rigFromPrimary({ eyeClose_L: 1, eyeClose_R: 1 }).blink).toBeCloseTo(1, 2);
  });

  it('binds nothing for an avatar with none of the expressions it drives, and refuses bad input', () => {
    expect(VrmRig.bind(['lookUp', 'myCustomSmirk'], primary)).toBeNull();
    expect(() => VrmRig.bind(PRESETS, { ...primary, name: 'finn' })).toThrow(/^VrmRig: the mapping reads mira's rig, not finn's$/);
    const vrm = VrmRig.bind(PRESETS, primary);
    expect(() => vrm.rigFromPrimary({ jawOpen: Number.NaN })).toThrow(/^VrmRig: the primary's "jawOpen" is NaN, not a finite number$/);
  });
});
