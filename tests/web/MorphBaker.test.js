import { Vector3 } from 'three';
import { describe, expect, it } from 'vitest';
import { MorphBaker } from '../../web/src/stage/MorphBaker.js';
import { createCharacterRoot } from './fixtures.js';

function faceOf(root) {
  return root.children[0];
}

/** Where three.js' own CPU path (used for raycasting, the same formula as its shader) puts each vertex. */
function referencePositions(mesh) {
  return Array.from({ length: mesh.geometry.attributes.position.count }, (_, index) =>
    mesh.getVertexPosition(index, new Vector3()).toArray(),
  );
}

function bakedPositions(mesh) {
  const attribute = mesh.geometry.attributes.position;
  return Array.from({ length: attribute.count }, (_, index) => [attribute.getX(index), attribute.getY(index), attribute.getZ(index)]);
}

describe('MorphBaker', () => {
  it.each([true, false])('bakes what three.js would draw (relative targets: %s)', (relative) => {
    const face = faceOf(createCharacterRoot());
    face.geometry.morphTargetsRelative = relative;
    face.morphTargetInfluences.splice(0, 3, 0.3, 0, 0.9);
    const expected = referencePositions(face);
    const baker = new MorphBaker(face);
    baker.update();
    expect(face.geometry.morphAttributes).toEqual({});
    const baked = bakedPositions(face);
    baked.flat().forEach((value, index) => expect(value).toBeCloseTo(expected.flat()[index], 6));
  });

  it('bakes normals with the same weights', () => {
    const face = faceOf(createCharacterRoot());
    face.morphTargetInfluences[1] = 0.5;
    new MorphBaker(face).update();
    // Target 1 moves vertex 1's normal by 0.25 * 2 along y; the shader normalizes later, as three.js does.
    const normal = face.geometry.attributes.normal;
    expect([normal.getX(1), normal.getY(1), normal.getZ(1)]).toEqual([0, 0.25, 1]);
    expect([normal.getX(0), normal.getY(0), normal.getZ(0)]).toEqual([0, 0, 1]);
  });

  it('follows later weight changes and keeps bounds that cover every target', () => {
    const face = faceOf(createCharacterRoot());
    const baker = new MorphBaker(face);
    baker.update();
    expect(bakedPositions(face)[2]).toEqual([0, 1, 0]);
    face.morphTargetInfluences[2] = 1;
    baker.update();
    expect(bakedPositions(face)[2]).toEqual([3, 1, 0.5]);
    expect(face.geometry.boundingBox.max.x).toBeGreaterThanOrEqual(3);
  });

  it('gives the morph targets back on dispose', () => {
    const face = faceOf(createCharacterRoot());
    const original = face.geometry.attributes.position;
    const targets = face.geometry.morphAttributes;
    const baker = new MorphBaker(face);
    face.morphTargetInfluences[0] = 1;
    baker.update();
    baker.dispose();
    expect(face.geometry.attributes.position).toBe(original);
    expect(face.geometry.morphAttributes).toBe(targets);
    expect(original.getX(0)).toBe(0);
  });
});
