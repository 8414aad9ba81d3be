import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { BoxGeometry, Group, Mesh, MeshStandardMaterial, PerspectiveCamera, Vector3 } from 'three';
import { describe, expect, it } from 'vitest';
import { CharacterModel } from '../../web/src/stage/CharacterModel.js';
import { createCharacterRoot } from './fixtures.js';

const repo = new URL('../../', import.meta.url);
const ROBOT = new URL('../shared/assets/third-party/RobotExpressive.glb', repo);

function bytesOf(url) {
  const buffer = readFileSync(fileURLToPath(url));
  return buffer.buffer.slice(buffer.byteOffset, buffer.byteOffset + buffer.byteLength);
}

describe('CharacterModel', () => {
  it('reads parameters, key poses and view from the ExprGen description', () => {
    const model = new CharacterModel(createCharacterRoot());
    expect(model.name).toBe('tiny');
    expect(model.parameters.map((parameter) => parameter.name)).toEqual(['browUp', 'jawOpen', 'smile']);
    expect(model.keyPoses.map((pose) => pose.name)).toEqual(['joy-1']);
    expect(model.view).toEqual({ target: [0, 0.5, 0], distance: 4, fov: 30 });
  });

  it('applies a rig as morph target weights, missing parameters at 0', () => {
    const model = new CharacterModel(createCharacterRoot());
    model.setRig({ browUp: 0.2, smile: 1 });
    const [face] = model.morphMeshes;
    expect(face.morphTargetInfluences).toEqual([0.2, 0, 1]);
    expect(model.getRig()).toEqual({ browUp: 0.2, jawOpen: 0, smile: 1 });
    model.setRig({ jawOpen: 0.5 });
    expect(model.getRig()).toEqual({ browUp: 0, jawOpen: 0.5, smile: 0 });
  });

  it('applies a rig to every mesh that has the target, by name', () => {
    const root = createCharacterRoot();
    // A second mesh whose dictionary lists the same names in another order.
    const other = createCharacterRoot({ parameters: ['smile', 'browUp'], description: false }).children[0];
    root.add(other);
    const model = new CharacterModel(root);
    model.setRig({ smile: 0.75, browUp: 0.25 });
    expect(other.morphTargetInfluences).toEqual([0.75, 0.25]);
  });

  it.each([
    [{ grin: 0.5 }, /^CharacterModel: unknown parameter "grin"; known parameters: browUp, jawOpen, smile$/],
    [{ jawOpen: 1.5 }, /^CharacterModel: parameter "jawOpen" is 1.5, outside \[0, 1\]$/],
    [{ jawOpen: -0.1 }, /^CharacterModel: parameter "jawOpen" is -0.1, outside \[0, 1\]$/],
    [{ jawOpen: '0.5' }, /^CharacterModel: parameter "jawOpen" must be a number in \[0, 1\], got "0.5"$/],
    [{ jawOpen: Number.NaN }, /^CharacterModel: parameter "jawOpen" must be a number in \[0, 1\], got NaN$/],
    [{ jawOpen: null }, /^CharacterModel: parameter "jawOpen" must be a number in \[0, 1\], got null$/],
    [[0.5], /^CharacterModel: a rig must be an object of parameter name to value, got an array$/],
    [null, /^CharacterModel: a rig must be an object of parameter name to value, got null$/],
  ])('refuses the rig %j with a clear error and leaves the model as it was', (rig, message) => {
    const model = new CharacterModel(createCharacterRoot());
    model.setRig({ smile: 0.3 });
    expect(() => model.setRig(rig)).toThrow(message);
    expect(model.getRig()).toEqual({ browUp: 0, jawOpen: 0, smile: 0.3 });
  });

  it('refuses a model without morph targets', () => {
    const root = new Group();
    root.add(new Mesh(new BoxGeometry(), new MeshStandardMaterial()));
    expect(() => new CharacterModel(root)).toThrow(/^CharacterModel: the model has no mesh with morph targets/);
  });

  it('refuses a description that names a parameter no mesh can show', () => {
    const root = createCharacterRoot();
    root.userData.exprgen.parameters.push({ name: 'earWiggle', region: 'ear' });
    expect(() => new CharacterModel(root)).toThrow('CharacterModel: parameter "earWiggle" has no morph target');
  });

  it('derives controls from morph target names and frames a foreign rig from its bounds', () => {
    const model = new CharacterModel(createCharacterRoot({ description: false }));
    expect(model.description).toBeNull();
    expect(model.parameters).toEqual([
      { name: 'browUp', region: 'morph targets' },
      { name: 'jawOpen', region: 'morph targets' },
      { name: 'smile', region: 'morph targets' },
    ]);
    expect(model.keyPoses).toEqual([]);
    // Every vertex, at rest and with each target at full weight, is in the picture of the view's camera.
    const face = model.morphMeshes[0];
    const { target, distance, fov } = model.view;
    const camera = new PerspectiveCamera(fov, 1, distance / 100, distance * 10);
    camera.position.set(target[0], target[1], target[2] + distance);
    camera.lookAt(new Vector3().fromArray(target));
    camera.updateMatrixWorld();
    for (let pose = -1; pose < 3; pose += 1) {
      face.morphTargetInfluences.fill(0);
      if (pose >= 0) face.morphTargetInfluences[pose] = 1;
      for (let index = 0; index < 4; index += 1) {
        const { x, y } = face.getVertexPosition(index, new Vector3()).project(camera);
        expect(Math.max(Math.abs(x), Math.abs(y))).toBeLessThan(1);
      }
    }
  });

  it('loads RobotExpressive, a rig it has never seen: controls from its morph targets, no key poses', async () => {
    const model = await CharacterModel.load(bytesOf(ROBOT));
    expect(model.parameters.map((parameter) => parameter.name)).toEqual(['Angry', 'Surprised', 'Sad']);
    expect(model.morphMeshes.length).toBe(3);
    expect(model.keyPoses).toEqual([]);
    expect(model.view.distance).toBeGreaterThan(0);
    model.setRig({ Surprised: 1 });
    for (const mesh of model.morphMeshes) expect(mesh.morphTargetInfluences[mesh.morphTargetDictionary.Surprised]).toBe(1);
  });

  it('loads the primary character with its own description', async () => {
    const model = await CharacterModel.load(bytesOf(new URL('models/characters/mira.glb', repo)));
    expect(model.name).toBe('mira');
    expect(model.parameters.length).toBeGreaterThanOrEqual(20);
    expect(model.keyPoses.length).toBeGreaterThanOrEqual(21);
    for (const pose of model.keyPoses) expect(() => model.setRig(pose.rig)).not.toThrow();
  });

  it('says what went wrong with a corrupt file', async () => {
    const garbage = new TextEncoder().encode('glTF but not really').buffer;
    await expect(CharacterModel.load(garbage)).rejects.toThrow(/^CharacterModel: could not load the file: /);
  });

  it.each([
    ['text', new TextEncoder().encode('not a glb').buffer],
    ['a PNG', Uint8Array.of(0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0, 0, 0, 13).buffer],
    ['nothing', new ArrayBuffer(0)],
  ])('says that a file of %s is not a glTF model, and what to open', async (_kind, bytes) => {
    await expect(CharacterModel.load(bytes)).rejects.toThrow(
      'CharacterModel: the file is not a glTF model (a .glb starts with the bytes "glTF", a .gltf is JSON); '
      + 'open a .glb, .gltf or .vrm file');
  });

  it('rigs a VRM avatar by its expressions, 1.0 and 0.x alike, and frames its face', async () => {
    const [vrm1, vrm0] = await Promise.all(['mira.vrm', 'mira-vrm0.vrm']
      .map((file) => CharacterModel.load(bytesOf(new URL(`models/avatars/${file}`, repo)))));
    for (const model of [vrm1, vrm0]) {
      const names = model.parameters.map((parameter) => parameter.name);
      expect(names).toEqual(expect.arrayContaining(['happy', 'angry', 'sad', 'surprised', 'blinkLeft', 'aa', 'disgust', 'fear']));
      expect(model.keyPoses).toEqual([]);
      expect(() => model.setRig({ grin: 1 })).toThrow(/^CharacterModel: unknown parameter "grin"; known parameters: /);
      model.setRig({ happy: 1 });
      expect(model.getRig().happy).toBe(1);
      expect(model.getRig().sad).toBe(0);
      const [face] = model.morphMeshes;
      expect(face.morphTargetInfluences.some((weight) => weight > 0)).toBe(true);
      model.setRig({});
      expect(face.morphTargetInfluences.every((weight) => weight === 0)).toBe(true);
    }
    expect([vrm1.vrm.isVrm0, vrm0.vrm.isVrm0]).toEqual([false, true]);
    // The 0.x file faces -Z; turned as three-vrm turns it, it stands where the 1.0 file does.
    expect(vrm0.view.target[0]).toBeCloseTo(vrm1.view.target[0], 5);
    expect(vrm0.view.target[2]).toBeCloseTo(vrm1.view.target[2], 5);
    // The view frames the face (0.27 m tall), not the avatar's whole height.
    expect(vrm1.view.distance).toBeLessThan(1.5);
  });

  it('says what is wrong with a file that claims to be a VRM but holds no avatar', async () => {
    const bytes = new Uint8Array(bytesOf(new URL('models/avatars/mira.vrm', repo)));
    const view = new DataView(bytes.buffer);
    const length = view.getUint32(12, true);
    const json = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + length)));
    delete json.extensions.VRMC_vrm.humanoid;
    bytes.set(new TextEncoder().encode(JSON.stringify(json).padEnd(length, ' ')), 20);
    await expect(CharacterModel.load(bytes.buffer)).rejects.toThrow('CharacterModel: the file says it is a VRM (its '
      + 'VRMC_vrm extension), but its avatar could not be read from it (three-vrm found no meta or humanoid)');
  });
});
