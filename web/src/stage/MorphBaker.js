import { BufferAttribute, DynamicDrawUsage } from 'three';

/**
 * Applies a mesh's morph targets on the CPU: before each frame it writes `base + sum(weight * delta)`
 * into the mesh's own vertex attributes, and the GPU draws a plain mesh.
 *
 * three.js normally blends morph targets in the vertex shader, fetching every target of every vertex
 * from a texture. With software WebGL (SwiftShader, the only WebGL on a machine without a GPU) that
 * shader doubles the cost of a frame, while the same sums in JavaScript take a millisecond and only
 * touch the targets whose weight is not 0. The result is the formula three.js' shader uses, so the
 * picture is the same; the stage bakes for the viewer and the renderer alike so both draw the same way.
 */
export class MorphBaker {
  /**
   * Takes over the morph targets of `mesh`; {@link MorphBaker#dispose} gives them back.
   *
   * @param {Mesh} mesh - A mesh with `geometry.morphAttributes` and `morphTargetInfluences`.
   */
  constructor(mesh) {
    /**
     * The mesh whose morph targets are baked.
     *
     * @type {Mesh}
     */
    this.mesh = mesh;

    const geometry = mesh.geometry;
    // Bounds that include every target's reach (three.js accounts for morph targets here), so frustum
    // culling stays right once the targets are no longer on the geometry.
    geometry.computeBoundingBox();
    geometry.computeBoundingSphere();

    this.#original = { attributes: {}, morphAttributes: geometry.morphAttributes };
    this.#relative = geometry.morphTargetsRelative;
    for (const [name, targets] of Object.entries(geometry.morphAttributes)) {
      const attribute = geometry.attributes[name];
      if (!attribute || targets.length === 0) continue;
      const baked = new BufferAttribute(new Float32Array(attribute.count * attribute.itemSize), attribute.itemSize);
      baked.setUsage(DynamicDrawUsage);
      this.#channels.push({ name, baked, base: toFloat32(attribute), targets: targets.map(toFloat32) });
      this.#original.attributes[name] = attribute;
      geometry.setAttribute(name, baked);
    }
    geometry.morphAttributes = {};
    // Drops GPU state built for the morphing geometry (its morph texture), if any.
    geometry.dispose();
  }

  #original;
  #relative;
  #channels = [];
  #bakedWeights = null;

  /**
   * Bakes the current `morphTargetInfluences` into the vertex attributes, if they changed since the
   * last bake.
   */
  update() {
    const weights = this.mesh.morphTargetInfluences;
    if (this.#bakedWeights && weights.every((weight, index) => weight === this.#bakedWeights[index])) return;
    this.#bakedWeights = [...weights];
    // three.js: relative targets add to the base; absolute ones replace a share of it.
    const baseWeight = this.#relative ? 1 : 1 - weights.reduce((sum, weight) => sum + weight, 0);
    for (const { baked, base, targets } of this.#channels) {
      const out = baked.array;
      for (let i = 0; i < out.length; i += 1) out[i] = base[i] * baseWeight;
      weights.forEach((weight, index) => {
        if (weight === 0 || index >= targets.length) return;
        const delta = targets[index];
        for (let i = 0; i < out.length; i += 1) out[i] += weight * delta[i];
      });
      baked.needsUpdate = true;
    }
  }

  /**
   * Gives the mesh its morph targets and original attributes back.
   */
  dispose() {
    const geometry = this.mesh.geometry;
    for (const [name, attribute] of Object.entries(this.#original.attributes)) geometry.setAttribute(name, attribute);
    geometry.morphAttributes = this.#original.morphAttributes;
    geometry.dispose();
    this.#channels = [];
  }
}

/** The components of an attribute as floats: interleaved, normalized or integer storage all read the same. */
function toFloat32(attribute) {
  if (attribute.array instanceof Float32Array && !attribute.isInterleavedBufferAttribute) {
    return attribute.array.slice(0, attribute.count * attribute.itemSize);
  }
  const values = new Float32Array(attribute.count * attribute.itemSize);
  for (let i = 0; i < attribute.count; i += 1) {
    for (let c = 0; c < attribute.itemSize; c += 1) values[i * attribute.itemSize + c] = attribute.getComponent(i, c);
  }
  return values;
}
