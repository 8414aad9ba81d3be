import { BufferAttribute, BufferGeometry, Group, Mesh, MeshStandardMaterial } from 'three';

/**
 * A tiny character in memory, shaped like what GLTFLoader makes of an ExprGen GLB: a `face` mesh with one
 * morph target per parameter (relative, as in glTF) and the description in `userData.exprgen`.
 *
 * @param {{parameters?: string[], description?: boolean}} [options] - Parameter names; whether to attach
 *   the ExprGen description (false: a foreign rig).
 * @returns {Group}
 */
export function createCharacterRoot({ parameters = ['browUp', 'jawOpen', 'smile'], description = true } = {}) {
  const geometry = new BufferGeometry();
  const positions = new Float32Array([0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0]);
  geometry.setAttribute('position', new BufferAttribute(positions, 3));
  geometry.setAttribute('normal', new BufferAttribute(new Float32Array(12).fill(0).map((_, i) => (i % 3 === 2 ? 1 : 0)), 3));
  geometry.setIndex([0, 1, 2, 2, 1, 3]);
  geometry.morphTargetsRelative = true;
  geometry.morphAttributes.position = parameters.map((_, target) => {
    // Target k moves vertex k % 4 by (k + 1) along x and 0.5 along z.
    const delta = new Float32Array(12);
    delta[(target % 4) * 3] = target + 1;
    delta[(target % 4) * 3 + 2] = 0.5;
    return new BufferAttribute(delta, 3);
  });
  geometry.morphAttributes.normal = parameters.map((_, target) => {
    const delta = new Float32Array(12);
    delta[(target % 4) * 3 + 1] = 0.25 * (target + 1);
    return new BufferAttribute(delta, 3);
  });
  const face = new Mesh(geometry, new MeshStandardMaterial({ vertexColors: false }));
  face.name = 'face';
  face.updateMorphTargets();
  face.morphTargetDictionary = Object.fromEntries(parameters.map((name, index) => [name, index]));
  const root = new Group();
  root.add(face);
  if (description) {
    root.userData.exprgen = {
      name: 'tiny',
      title: 'Tiny',
      role: 'primary',
      parameters: parameters.map((name, index) => ({ name, region: index < 1 ? 'brow' : 'mouth', au: `AU${index}` })),
      keyPoses: [{ name: 'joy-1', class: 'joy', intensity: 0.4, rig: { [parameters.at(-1)]: 0.4 } }],
      view: { target: [0, 0.5, 0], distance: 4, fov: 30 },
    };
  }
  return root;
}
