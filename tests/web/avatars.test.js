// The sample avatars (models/avatars): valid glTF 2.0 (Khronos validator), and the VRM files load in
// @pixiv/three-vrm with the expressions and humanoid the generator gave them.
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { VRMLoaderPlugin } from '@pixiv/three-vrm';
import { describe, expect, it } from 'vitest';
import { validateBytes } from 'gltf-validator';
import arkit from '../../core/exprgen_core/arkit.json';

const avatarsDir = fileURLToPath(new URL('../../models/avatars/', import.meta.url));
const FILES = ['arkit-head.glb', 'mira.vrm', 'mira-vrm0.vrm'];

function arrayBufferOf(name) {
  const buffer = readFileSync(`${avatarsDir}${name}`);
  return buffer.buffer.slice(buffer.byteOffset, buffer.byteOffset + buffer.byteLength);
}

async function load(name, withVrm) {
  const loader = new GLTFLoader();
  if (withVrm) loader.register((parser) => new VRMLoaderPlugin(parser));
  return loader.parseAsync(arrayBufferOf(name), '');
}

function faceOf(gltf) {
  let face = null;
  gltf.scene.traverse((object) => {
    if (object.isMesh && object.name === 'face') face = object;
  });
  return face;
}

describe('sample avatars', () => {
  for (const name of FILES) {
    it(`${name} has no validator errors and is under 2 MiB`, async () => {
      const bytes = new Uint8Array(readFileSync(`${avatarsDir}${name}`));
      expect(bytes.byteLength).toBeLessThan(2 * 1024 * 1024);
      const report = await validateBytes(bytes, { maxIssues: 50 });
      expect(report.issues.messages.filter((m) => m.severity === 0)).toEqual([]);
      expect(report.issues.numErrors).toBe(0);
    });
  }

  it('the ARKit head names its morph targets as ARKit does and carries no ExprGen description', async () => {
    const gltf = await load('arkit-head.glb', false);
    expect(gltf.scene.userData.exprgen).toBeUndefined();
    const meshes = [];
    gltf.scene.traverse((object) => {
      if (object.isMesh && object.morphTargetDictionary) meshes.push(object);
    });
    const head = meshes.find((mesh) => mesh.name === 'head');
    expect(Object.keys(head.morphTargetDictionary)).toEqual(Object.keys(arkit.shapes));
    const eyes = meshes.find((mesh) => mesh.name === 'eyes');
    expect(Object.keys(eyes.morphTargetDictionary).sort()).toEqual(
      Object.keys(arkit.shapes).filter((shape) => shape.startsWith('eyeLook')).sort(),
    );
  });

  for (const name of ['mira.vrm', 'mira-vrm0.vrm']) {
    it(`${name} loads in three-vrm with its expressions and humanoid`, async () => {
      const gltf = await load(name, true);
      const { vrm } = gltf.userData;
      expect(vrm).toBeDefined();
      expect(gltf.scene.userData.exprgen).toBeUndefined();
      expect(vrm.meta.metaVersion).toBe(name === 'mira.vrm' ? '1' : '0');
      expect(vrm.humanoid.getNormalizedBoneNode('head')).toBeTruthy();
      const manager = vrm.expressionManager;
      for (const expression of ['happy', 'angry', 'sad', 'relaxed', 'surprised', 'neutral', 'blink', 'blinkLeft',
        'blinkRight', 'aa', 'ih', 'ou', 'ee', 'oh', 'disgust', 'fear']) {
        expect(manager.getExpression(expression), expression).toBeTruthy();
      }

      // happy at 1 sets the face's morph targets to the binds' weights, everything else stays at 0.
      const face = faceOf(gltf);
      const json = gltf.parser.json;
      const extension = json.extensions.VRMC_vrm ?? json.extensions.VRM;
      const binds = extension.expressions
        ? extension.expressions.preset.happy.morphTargetBinds.map((b) => [b.index, b.weight])
        : extension.blendShapeMaster.blendShapeGroups.find((g) => g.presetName === 'joy').binds
          .map((b) => [b.index, b.weight / 100]);
      expect(binds.length).toBeGreaterThan(0);
      const expected = new Array(face.morphTargetInfluences.length).fill(0);
      for (const [index, weight] of binds) expected[index] = weight;
      manager.setValue('happy', 1);
      manager.update();
      face.morphTargetInfluences.forEach((value, index) => expect(value).toBeCloseTo(expected[index], 5));
    });
  }
});
