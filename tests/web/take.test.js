// Takes (web/src/take/): a recorded performance as JSON, and as an animation added to a character's .glb that
// the Khronos validator accepts and three.js' GLTFLoader plays as a morph-target clip.
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';

import { validateBytes } from 'gltf-validator';
import { AnimationMixer } from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { describe, expect, it } from 'vitest';

import { addMorphAnimation } from '../../web/src/take/addMorphAnimation.js';
import { Take } from '../../web/src/take/Take.js';

const repo = new URL('../../', import.meta.url);
const manifest = JSON.parse(readFileSync(new URL('models/manifest.json', repo), 'utf8'));
const ROBOT = new URL('../shared/assets/third-party/RobotExpressive.glb', repo);

const bytesOf = (url) => new Uint8Array(readFileSync(fileURLToPath(url)));
const parametersOf = (name) => manifest.characters.find((entry) => entry.name === name).parameters.map((p) => p.name);

/** A take of Mira and Bolt over three frames: jawOpen rises, Bolt's first parameter falls. */
function threeFrames() {
  const mira = parametersOf('mira');
  const bolt = parametersOf('bolt');
  const take = new Take({ mira, bolt }, manifest.classes);
  const expression = (joy) => ({ ...Object.fromEntries(manifest.classes.map((name) => [name, 0])), joy, neutral: 1 - joy });
  [[100.0, 0.0], [100.1, 0.5], [100.25, 1.0]].forEach(([seconds, value]) => {
    take.add(seconds, expression(value), { mira: { jawOpen: value }, bolt: { [bolt[0]]: 1 - value } });
  });
  return take;
}

/** The accessor's floats, read from the GLB's binary chunk. */
function floats(glb, json, index) {
  const accessor = json.accessors[index];
  const view = json.bufferViews[accessor.bufferView];
  const jsonLength = new DataView(glb.buffer, glb.byteOffset).getUint32(12, true);
  const binStart = 20 + jsonLength + 8;
  return Array.from(new Float32Array(glb.slice(binStart + view.byteOffset, binStart + view.byteOffset + view.byteLength).buffer));
}

function jsonOf(glb) {
  const length = new DataView(glb.buffer, glb.byteOffset).getUint32(12, true);
  return JSON.parse(new TextDecoder().decode(glb.subarray(20, 20 + length)));
}

describe('Take', () => {
  it('keeps each frame: times from the first frame, probabilities in class order, rigs in parameter order', () => {
    const take = threeFrames();
    expect(take.frameCount).toBe(3);
    expect(take.duration).toBeCloseTo(0.25, 9);
    const json = take.toJSON();
    expect(json.format).toBe('exprgen-take');
    expect(json.version).toBe(1);
    expect(json.times.map((time) => Number(time.toFixed(9)))).toEqual([0, 0.1, 0.25]);
    expect(json.expressions.classes).toEqual(manifest.classes);
    expect(json.expressions.values[1][manifest.classes.indexOf('joy')]).toBe(0.5);
    expect(json.characters.mira.parameters).toEqual(parametersOf('mira'));
    const jaw = parametersOf('mira').indexOf('jawOpen');
    expect(json.characters.mira.values.map((frame) => frame[jaw])).toEqual([0, 0.5, 1]);
    expect(json.characters.mira.values[2].filter((value) => value !== 0)).toEqual([1]);
    expect(json.characters.bolt.values.map((frame) => frame[0])).toEqual([1, 0.5, 0]);
  });

  it('gives one character as morph-target weights over time', () => {
    const animation = threeFrames().animation('mira', 'take 1');
    expect(animation.name).toBe('take 1');
    expect(Array.from(animation.times)).toEqual(Array.from(Float32Array.from([0, 0.1, 0.25])));
    expect(Object.keys(animation.weights)).toEqual(parametersOf('mira'));
    expect(Array.from(animation.weights.jawOpen)).toEqual([0, 0.5, 1]);
  });

  it('refuses a frame not after the last, a frame without a character, and an unknown character', () => {
    const take = threeFrames();
    expect(() => take.add(100.25, {}, { mira: {}, bolt: {} })).toThrow('Take: a frame at 100.25 s is not after the last one');
    expect(() => take.add(101, {}, { mira: {} })).toThrow('Take: the frame has no rig for bolt');
    expect(take.frameCount).toBe(3);
    expect(() => take.animation('finn', 'x')).toThrow('Take: no character "finn" in the take; it has mira, bolt');
  });
});

describe('addMorphAnimation', () => {
  const mira = bytesOf(new URL('models/characters/mira.glb', repo));

  it('adds a clip the Khronos validator accepts, keeping the file as it was', async () => {
    const glb = addMorphAnimation(mira, threeFrames().animation('mira', 'take 1'));
    const report = await validateBytes(glb, { maxIssues: 50 });
    expect(report.issues.messages.filter((message) => message.severity === 0)).toEqual([]);
    expect(report.issues.numErrors).toBe(0);

    const before = jsonOf(mira);
    const after = jsonOf(glb);
    expect(after.meshes).toEqual(before.meshes);
    expect(after.scenes).toEqual(before.scenes);
    expect(after.accessors.slice(0, before.accessors.length)).toEqual(before.accessors);
    // The original binary data, byte for byte, before the animation's.
    const binOf = (bytes, json) => bytes.subarray(20 + new DataView(bytes.buffer, bytes.byteOffset).getUint32(12, true) + 8)
      .subarray(0, json.buffers[0].byteLength);
    expect(Buffer.from(binOf(glb, after).subarray(0, before.buffers[0].byteLength)).equals(Buffer.from(binOf(mira, before)))).toBe(true);

    const [animation] = after.animations;
    expect(animation.name).toBe('take 1');
    const face = after.nodes.findIndex((node) => node.name === 'face');
    expect(animation.channels).toEqual([{ sampler: 0, target: { node: face, path: 'weights' } }]);
    const sampler = animation.samplers[0];
    expect(sampler.interpolation).toBe('LINEAR');
    expect(floats(glb, after, sampler.input)).toEqual(Array.from(Float32Array.from([0, 0.1, 0.25])));
    const names = after.meshes[after.nodes[face].mesh].extras.targetNames;
    const weights = floats(glb, after, sampler.output);
    expect(weights).toHaveLength(3 * names.length);
    const jaw = names.indexOf('jawOpen');
    expect([0, 1, 2].map((frame) => weights[frame * names.length + jaw])).toEqual([0, 0.5, 1]);
    expect(weights.filter((value) => value !== 0)).toEqual([0.5, 1]);
  });

  it('plays in three.js: the mixer sets the morph targets between frames', async () => {
    const glb = addMorphAnimation(mira, threeFrames().animation('mira', 'take 1'));
    const gltf = await new GLTFLoader().parseAsync(glb.buffer.slice(glb.byteOffset, glb.byteOffset + glb.byteLength), '');
    const [clip] = gltf.animations;
    expect(clip.name).toBe('take 1');
    expect(clip.duration).toBeCloseTo(0.25, 6);
    const face = gltf.scene.getObjectByName('face');
    const mixer = new AnimationMixer(gltf.scene);
    mixer.clipAction(clip).play();
    mixer.setTime(0.05); // halfway between the first two frames
    expect(face.morphTargetInfluences[face.morphTargetDictionary.jawOpen]).toBeCloseTo(0.25, 5);
    mixer.setTime(0.2); // two thirds of the way from 0.5 at 0.1 s to 1 at 0.25 s
    expect(face.morphTargetInfluences[face.morphTargetDictionary.jawOpen]).toBeCloseTo(0.5 + (0.5 * 2) / 3, 5);
  });

  it('animates a rig it has never seen by its target names, next to its own animations', async () => {
    const robot = bytesOf(ROBOT);
    const glb = addMorphAnimation(robot, { name: 'surprise', times: [0, 1], weights: { Surprised: [0, 1] } });
    // The file has issues of its own (the validator finds errors in it as it comes); the animation adds none.
    const issues = async (bytes) => (await validateBytes(bytes, { maxIssues: 500 })).issues.messages
      .filter((message) => message.severity === 0).map(({ code, pointer }) => `${code} ${pointer}`);
    expect(await issues(glb)).toEqual(await issues(robot));
    const json = jsonOf(glb);
    const count = jsonOf(robot).animations.length;
    expect(json.animations).toHaveLength(count + 1);
    expect(json.animations.at(-1).name).toBe('surprise');
    const head = json.nodes.findIndex((node) => json.meshes[node.mesh]?.extras?.targetNames?.includes('Surprised'));
    expect(json.animations.at(-1).channels).toEqual([{ sampler: 0, target: { node: head, path: 'weights' } }]);
  });

  it('says what is wrong with a file or an animation it cannot use', () => {
    const animation = { name: 'x', times: [0, 1], weights: { jawOpen: [0, 1] } };
    expect(() => addMorphAnimation(new TextEncoder().encode('not a glb at all'), animation)).toThrow(
      'addMorphAnimation: not a binary glTF 2.0 file (.glb)',
    );
    expect(() => addMorphAnimation(mira, { ...animation, times: [] })).toThrow('addMorphAnimation: the animation has no frames');
    expect(() => addMorphAnimation(mira, { ...animation, times: [0, 0] })).toThrow(
      'addMorphAnimation: times must increase; frame 1 is at 0 s, after 0 s',
    );
    expect(() => addMorphAnimation(mira, { ...animation, weights: { jawOpen: [1] } })).toThrow(
      'addMorphAnimation: "jawOpen" has 1 weights for 2 frames',
    );
  });
});
