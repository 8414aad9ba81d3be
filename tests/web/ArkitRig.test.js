import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { describe, expect, it } from 'vitest';
import { ArkitRig } from '../../web/src/rigs/ArkitRig.js';
import { CharacterModel } from '../../web/src/stage/CharacterModel.js';
import { createCharacterRoot } from './fixtures.js';

const repo = new URL('../../', import.meta.url);
const manifest = JSON.parse(readFileSync(fileURLToPath(new URL('models/manifest.json', repo)), 'utf8'));
const primary = manifest.characters.find((entry) => entry.role === 'primary');
const PRIMARY_CONTROLS = primary.parameters.map((parameter) => parameter.name);

// Apple's list (ARFaceAnchor.BlendShapeLocation), written out here so the mapping file cannot drift from it.
const APPLE = [
  'browDownLeft', 'browDownRight', 'browInnerUp', 'browOuterUpLeft', 'browOuterUpRight',
  'cheekPuff', 'cheekSquintLeft', 'cheekSquintRight',
  'eyeBlinkLeft', 'eyeBlinkRight', 'eyeLookDownLeft', 'eyeLookDownRight', 'eyeLookInLeft', 'eyeLookInRight',
  'eyeLookOutLeft', 'eyeLookOutRight', 'eyeLookUpLeft', 'eyeLookUpRight', 'eyeSquintLeft', 'eyeSquintRight',
  'eyeWideLeft', 'eyeWideRight',
  'jawForward', 'jawLeft', 'jawOpen', 'jawRight',
  'mouthClose', 'mouthDimpleLeft', 'mouthDimpleRight', 'mouthFrownLeft', 'mouthFrownRight', 'mouthFunnel',
  'mouthLeft', 'mouthLowerDownLeft', 'mouthLowerDownRight', 'mouthPressLeft', 'mouthPressRight', 'mouthPucker',
  'mouthRight', 'mouthRollLower', 'mouthRollUpper', 'mouthShrugLower', 'mouthShrugUpper', 'mouthSmileLeft',
  'mouthSmileRight', 'mouthStretchLeft', 'mouthStretchRight', 'mouthUpperUpLeft', 'mouthUpperUpRight',
  'noseSneerLeft', 'noseSneerRight', 'tongueOut',
];

// Which primary control moves which shape: the FACS unit each names (Mira's `_L` is the face's own left).
const EXPECTED = {
  browDown_L: ['browDownLeft'], browDown_R: ['browDownRight'],
  browInnerUp_L: ['browInnerUp'], browInnerUp_R: ['browInnerUp'],
  browOuterUp_L: ['browOuterUpLeft'], browOuterUp_R: ['browOuterUpRight'],
  eyeClose_L: ['eyeBlinkLeft'], eyeClose_R: ['eyeBlinkRight'],
  eyeSquint_L: ['eyeSquintLeft'], eyeSquint_R: ['eyeSquintRight'],
  eyeWide_L: ['eyeWideLeft'], eyeWide_R: ['eyeWideRight'],
  cheekRaise_L: ['cheekSquintLeft'], cheekRaise_R: ['cheekSquintRight'],
  noseWrinkle_L: ['noseSneerLeft'], noseWrinkle_R: ['noseSneerRight'],
  upperLipRaise_L: ['mouthUpperUpLeft'], upperLipRaise_R: ['mouthUpperUpRight'],
  lipCornerPull_L: ['mouthSmileLeft'], lipCornerPull_R: ['mouthSmileRight'],
  lipCornerDepress_L: ['mouthFrownLeft'], lipCornerDepress_R: ['mouthFrownRight'],
  lipStretch_L: ['mouthStretchLeft'], lipStretch_R: ['mouthStretchRight'],
  lipPucker: ['mouthPucker'],
  lipPress: ['mouthPressLeft', 'mouthPressRight'],
  lowerLipDepress: ['mouthLowerDownLeft', 'mouthLowerDownRight'],
  chinRaise: ['mouthShrugLower', 'mouthShrugUpper'],
  jawOpen: ['jawOpen'],
};

describe('ArkitRig', () => {
  it("names ARKit's 52 shapes as Apple spells them", () => {
    expect([...ArkitRig.SHAPES].sort()).toEqual([...APPLE].sort());
    expect(ArkitRig.PRIMARY).toBe(primary.name);
  });

  it('recognises the spellings files use, and nothing else', () => {
    for (const spelling of ['eyeBlinkLeft', 'EyeBlinkLeft', 'eyeBlink_L', 'eyeBlink_Left', 'eyeBlink.L',
      'blendShape1.eyeBlinkLeft', 'Head:eyeBlink_L', 'Wolf3D_Head.eyeBlinkLeft']) {
      expect(ArkitRig.shapeOf(spelling), spelling).toBe('eyeBlinkLeft');
    }
    expect(ArkitRig.shapeOf('mouthSmile_R')).toBe('mouthSmileRight');
    expect(ArkitRig.shapeOf('blendShape1.jawOpen')).toBe('jawOpen');
    expect(ArkitRig.shapeOf('mouthLeft')).toBe('mouthLeft');
    expect(ArkitRig.shapeOf('browInnerUp_L')).toBeNull(); // browInnerUp has no sides
    for (const other of ['Angry', 'Surprised', 'Sad', 'smile', 'eyeBlink', 'jaw', '', 'L']) {
      expect(ArkitRig.shapeOf(other), other).toBeNull();
    }
  });

  it('moves each shape from its own action unit of the primary, and only from it', () => {
    const arkit = ArkitRig.bind(APPLE);
    expect(arkit.shapes).toHaveLength(52);
    expect(new Set(Object.keys(EXPECTED))).toEqual(new Set(PRIMARY_CONTROLS));
    for (const control of PRIMARY_CONTROLS) {
      const rig = arkit.rigFromPrimary({ [control]: 1 });
      const moved = Object.keys(rig).filter((shape) => rig[shape] > 0).sort();
      expect(moved, control).toEqual([...EXPECTED[control]].sort());
    }
    const still = APPLE.filter((shape) => !Object.values(EXPECTED).flat().includes(shape));
    expect(arkit.drivenShapes.sort()).toEqual(APPLE.filter((shape) => !still.includes(shape)).sort());
    expect(still).toContain('tongueOut');
    expect(still).toHaveLength(21);
  });

  it('scales with the primary, averages the two inner brows and clips to [0, 1]', () => {
    const arkit = ArkitRig.bind(['browInnerUp', 'jawOpen', 'mouthShrugUpper', 'mouthSmileLeft']);
    expect(arkit.rigFromPrimary({ jawOpen: 0.3, browInnerUp_L: 0.8, chinRaise: 0.6 })).toEqual({
      browInnerUp: 0.4, jawOpen: 0.3, mouthShrugUpper: 0.3, mouthSmileLeft: 0,
    });
    expect(arkit.rigFromPrimary({ browInnerUp_L: 1, browInnerUp_R: 1 }).browInnerUp).toBe(1);
    expect(() => arkit.rigFromPrimary({ jawOpen: Number.NaN })).toThrow(/ArkitRig: the primary's "jawOpen" is NaN/);
  });

  it('binds the parameters a file spells, keeps its own names, and refuses a rig with no driven shape', () => {
    const arkit = ArkitRig.bind(['blendShape1.eyeBlink_L', 'blendShape1.eyeBlink_R', 'teeth.jawOpen', 'Angry']);
    expect([...arkit.bindings]).toEqual([
      ['blendShape1.eyeBlink_L', 'eyeBlinkLeft'], ['blendShape1.eyeBlink_R', 'eyeBlinkRight'],
      ['teeth.jawOpen', 'jawOpen'],
    ]);
    expect(arkit.rigFromPrimary({ eyeClose_L: 0.9, jawOpen: 0.2 })).toEqual({
      'blendShape1.eyeBlink_L': 0.9, 'blendShape1.eyeBlink_R': 0, 'teeth.jawOpen': 0.2,
    });
    expect(ArkitRig.bind(['Angry', 'Surprised', 'Sad'])).toBeNull(); // RobotExpressive's own morphs
    expect(ArkitRig.bind(['tongueOut', 'cheekPuff'])).toBeNull(); // ARKit names the primary does not drive
  });

  it('gives a rig a foreign character takes as it is', () => {
    const names = ['eyeBlinkLeft', 'mouthSmile_R', 'jawOpen'];
    const model = new CharacterModel(createCharacterRoot({ parameters: names, description: false }));
    const arkit = ArkitRig.bind(model.parameters.map((parameter) => parameter.name));
    model.setRig(arkit.rigFromPrimary({ eyeClose_L: 0.5, lipCornerPull_R: 0.75, jawOpen: 0.25 }));
    expect(model.getRig()).toEqual({ eyeBlinkLeft: 0.5, mouthSmile_R: 0.75, jawOpen: 0.25 });
  });
});
