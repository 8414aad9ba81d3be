import { BufferAttribute, DynamicDrawUsage } from 'three';

/**
 * Applies a mesh's morph targets on the CPU: before each frame it writes `base + sum(weight * delta)`
 * into the mesh's own vertex attributes, and the GPU draws a plain mesh.
 *
 * three.js normally blends morph targets in the vertex shader, fetching every target of every vertex
 * from a texture. With software WebGL (SwiftShader, the only WebGL on a machine without a GPU) that
 * shader doubles the cost of a frame, while the same sums in JavaScript take about a millisecond: each
 * target is kept as the few vertices it moves, and only targets whose weight is not 0 are added. The
 * result is three.js' formula, so the picture is the same; the stage bakes for the viewer and the
 * renderer alike so both draw the same way.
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
    for (const [name, targets] of Object.entries(geometry.morphAttributes)) {
      const attribute = geometry.attributes[name];
      if (!attribute || targets.length === 0) continue;
      const base = toFloat32(attribute);
      const baked = new BufferAttribute(base.slice(), attribute.itemSize);
      baked.setUsage(DynamicDrawUsage);
      const deltas = targets.map((target) => sparseDelta(toFloat32(target), base, attribute.itemSize, geometry.morphTargetsRelative));
      this.#channels.push({ baked, base, deltas, itemSize: attribute.itemSize });
      this.#original.attributes[name] = attribute;
      geometry.setAttribute(name, baked);
    }
    geometry.morphAttributes = {};
    // Drops GPU state built for the morphing geometry (its morph texture), if any.
    geometry.dispose();
  }

  #original;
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
    for (const { baked, base, deltas, itemSize } of this.#channels) {
      const out = baked.array;
      out.set(base);
      weights.forEach((weight, index) => {
        if (weight === 0 || index >= deltas.length) return;
        const { vertices, values } = deltas[index];
        for (let k = 0; k < vertices.length; k += 1) {
          const at = vertices[k] * itemSize;
          for (let c = 0; c < itemSize; c += 1) out[at + c] += weight * values[k * itemSize + c];
        }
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

/**
 * The vertices a target moves and by how much. An absolute target (`morphTargetsRelative` false) becomes
 * its difference from the base: `base * (1 - sum(w)) + sum(w * target)` is `base + sum(w * (target - base))`.
 */
function sparseDelta(target, base, itemSize, relative) {
  const vertices = [];
  const values = [];
  for (let vertex = 0; vertex < target.length / itemSize; vertex += 1) {
    const delta = [];
    for (let c = 0; c < itemSize; c += 1) {
      const at = vertex * itemSize + c;
      delta.push(relative ? target[at] : target[at] - base[at]);
    }
    if (delta.some((value) => value !== 0)) {
      vertices.push(vertex);
      values.push(...delta);
    }
  }
  return { vertices: Uint32Array.from(vertices), values: Float32Array.from(values) };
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
