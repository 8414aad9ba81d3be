import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { describe, expect, it } from 'vitest';
import { PoseMap } from '../../web/src/rigs/PoseMap.js';

const repo = new URL('../../', import.meta.url);
const manifest = JSON.parse(readFileSync(fileURLToPath(new URL('models/manifest.json', repo)), 'utf8'));
const primary = manifest.characters.find((entry) => entry.role === 'primary');
const keyPose = (name) => primary.keyPoses.find((pose) => pose.name === name).rig;

// RobotExpressive's own morphs, posed as a user would: one morph per expression it has.
const ROBOT = ['Angry', 'Surprised', 'Sad'];
const POSES = { anger: { Angry: 1 }, surprise: { Surprised: 1 }, sadness: { Sad: 0.8 } };

describe('PoseMap', () => {
  it('gives each posed expression its pose, fainter key poses fainter, the rest at rest', () => {
    const map = PoseMap.fit({ primary, parameters: ROBOT, poses: POSES });
    expect(map.classes).toEqual(['anger', 'surprise', 'sadness']);
    const at = (name) => map.rigFromPrimary(keyPose(name));
    for (const [pose, parameter, value] of [['anger-3', 'Angry', 1], ['surprise-3', 'Surprised', 1], ['sadness-3', 'Sad', 0.8]]) {
      const rig = at(pose);
      expect(rig[parameter], pose).toBeCloseTo(value, 1);
      for (const other of ROBOT.filter((name) => name !== parameter)) expect(rig[other], `${pose} ${other}`).toBeLessThan(0.1);
    }
    expect(at('anger-1').Angry).toBeGreaterThan(0.2);
    expect(at('anger-1').Angry).toBeLessThan(at('anger-3').Angry - 0.3);
    for (const unposed of ['joy-3', 'disgust-3', 'fear-3', 'neutral-1']) {
      for (const [name, value] of Object.entries(at(unposed))) expect(value, `${unposed} ${name}`).toBeLessThan(0.15);
    }
    expect(map.rigFromPrimary({})).toEqual({ Angry: 0, Surprised: 0, Sad: 0 });
  });

  it('follows the primary between its poses, and clips to [0, 1]', () => {
    const map = PoseMap.fit({ primary, parameters: ROBOT, poses: POSES });
    const half = Object.fromEntries(Object.entries(keyPose('surprise-3')).map(([name, value]) => [name, value / 2]));
    expect(map.rigFromPrimary(half).Surprised).toBeCloseTo(map.rigFromPrimary(keyPose('surprise-3')).Surprised / 2, 6);
    const doubled = Object.fromEntries(primary.parameters.map(({ name }) => [name, 1]));
    for (const value of Object.values(map.rigFromPrimary(doubled))) {
      expect(value).toBeGreaterThanOrEqual(0);
      expect(value).toBeLessThanOrEqual(1);
    }
  });

  it('is saved as its poses and loads back to the same map, for the same rig only', () => {
    const map = PoseMap.fit({ primary, parameters: ROBOT, poses: POSES });
    const saved = JSON.parse(JSON.stringify(map));
    expect(saved).toEqual({ format: 'exprgen-pose-map/1', primary: primary.name, parameters: ROBOT, poses: POSES });
    const loaded = PoseMap.fromJSON(saved, { primary, parameters: ROBOT });
    expect(loaded.rigFromPrimary(keyPose('anger-2'))).toEqual(map.rigFromPrimary(keyPose('anger-2')));
    expect(() => PoseMap.fromJSON(saved, { primary, parameters: ['Angry', 'Happy'] }))
      .toThrow('PoseMap: this map is for another rig (it has Surprised, Sad; it lacks Happy)');
    expect(() => PoseMap.fromJSON({ ...saved, primary: 'bruno' }, { primary, parameters: ROBOT }))
      .toThrow('PoseMap: this map reads "bruno"\'s rig, not mira\'s');
    expect(() => PoseMap.fromJSON({ rigs: [] }, { primary, parameters: ROBOT })).toThrow(/not a saved pose map/);
  });

  it('refuses poses it cannot use, naming what is wrong', () => {
    const fit = (poses) => () => PoseMap.fit({ primary, parameters: ROBOT, poses });
    expect(fit({})).toThrow('PoseMap: pose the character for at least one expression first');
    expect(fit({ happiness: { Angry: 1 } })).toThrow(/"happiness" is not an expression of mira's; expressions: anger, disgust/);
    expect(fit({ joy: { Smile: 1 } })).toThrow(/the pose for joy names "Smile", which this character does not have; its parameters: Angry, Surprised, Sad/);
    expect(fit({ joy: { Angry: 2 } })).toThrow(/the pose for joy gives "Angry" 2, not a number in \[0, 1\]/);
    expect(fit({ joy: [1] })).toThrow(/the pose for joy must be an object/);
  });
});
