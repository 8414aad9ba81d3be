const GLB_MAGIC = 0x46546c67; // "glTF"
const JSON_CHUNK = 0x4e4f534a; // "JSON"
const BIN_CHUNK = 0x004e4942; // "BIN\0"
const FLOAT = 5126; // glTF componentType FLOAT

/**
 * @typedef {Object} MorphAnimation
 * @property {string} name - The animation's name (a clip in three.js, an action in Blender).
 * @property {Float32Array|number[]} times - Seconds from the start, increasing, one per frame.
 * @property {Object<string, Float32Array|number[]>} weights - Morph target name to its weight at each
 *   frame; a target without an entry stays at 0.
 */

/**
 * A copy of a .glb with one more animation: the weights of its named morph targets over time, linearly
 * interpolated between frames, on every node whose mesh has morph targets. The file's own content (meshes,
 * materials, its own animations, extras) stays as it was, its binary data byte for byte; the animation's data
 * goes after it in the binary chunk.
 *
 * Morph targets are matched by name, through `mesh.extras.targetNames` (the convention three.js, Blender and
 * ExprGen's characters follow).
 *
 * @param {ArrayBuffer|Uint8Array} glb - The .glb file.
 * @param {MorphAnimation} animation
 * @returns {Uint8Array} The new .glb file.
 * @throws {Error} `addMorphAnimation: ...` for a file that is not a binary glTF 2.0, a mesh whose morph
 *   targets have no names, times that are not increasing, or weights of another length than the times.
 */
export function addMorphAnimation(glb, { name, times, weights }) {
  const { json, bin } = readGlb(glb);
  const frames = times.length;
  if (frames === 0) throw new Error('addMorphAnimation: the animation has no frames');
  for (let i = 1; i < frames; i += 1) {
    if (!(times[i] > times[i - 1])) {
      throw new Error(`addMorphAnimation: times must increase; frame ${i} is at ${times[i]} s, after ${
        times[i - 1]} s`);
    }
  }
  for (const [target, values] of Object.entries(weights)) {
    if (values.length !== frames) {
      throw new Error(`addMorphAnimation: "${target}" has ${values.length} weights for ${frames} frames`);
    }
  }

  const animated = (json.nodes ?? []).flatMap((node, index) => {
    const mesh = json.meshes?.[node.mesh];
    const targets = mesh?.primitives?.[0]?.targets?.length ?? 0;
    if (targets === 0) return [];
    const names = mesh.extras?.targetNames;
    if (!Array.isArray(names) || names.length !== targets) {
      throw new Error(`addMorphAnimation: mesh "${mesh.name ?? node.mesh}" has ${targets} morph targets without `
        + 'names (mesh.extras.targetNames), so the weights cannot be matched to them');
    }
    return [{ node: index, names }];
  });
  if (animated.length === 0) throw new Error('addMorphAnimation: no node of the file has a mesh with morph targets');

  // The new data: the times, then each node's weights, frame after frame (glTF's layout for `weights`).
  const arrays = [Float32Array.from(times)];
  for (const { names } of animated) {
    const output = new Float32Array(frames * names.length);
    names.forEach((target, t) => {
      const values = weights[target];
      if (values) for (let f = 0; f < frames; f += 1) output[f * names.length + t] = values[f];
    });
    arrays.push(output);
  }

  json.bufferViews ??= [];
  json.accessors ??= [];
  let offset = align4(bin.length);
  const accessors = arrays.map((array, index) => {
    json.bufferViews.push({ buffer: 0, byteOffset: offset, byteLength: array.byteLength });
    const accessor = {
      bufferView: json.bufferViews.length - 1,
      componentType: FLOAT,
      count: array.length,
      type: 'SCALAR',
    };
    // glTF requires the bounds of an animation's input.
    if (index === 0) Object.assign(accessor, { min: [array[0]], max: [array[frames - 1]] });
    json.accessors.push(accessor);
    offset = align4(offset + array.byteLength);
    return json.accessors.length - 1;
  });
  const newBin = new Uint8Array(offset);
  newBin.set(bin);
  let position = align4(bin.length);
  for (const array of arrays) {
    newBin.set(new Uint8Array(array.buffer, array.byteOffset, array.byteLength), position);
    position = align4(position + array.byteLength);
  }
  json.buffers[0].byteLength = newBin.length;

  json.animations ??= [];
  json.animations.push({
    name,
    samplers: animated.map((_, k) => ({ input: accessors[0], output: accessors[k + 1], interpolation: 'LINEAR' })),
    channels: animated.map(({ node }, k) => ({ sampler: k, target: { node, path: 'weights' } })),
  });
  return writeGlb(json, newBin);
}

/** The JSON and binary chunks of a .glb whose first buffer is its binary chunk. */
function readGlb(glb) {
  const bytes = glb instanceof Uint8Array ? glb : new Uint8Array(glb);
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  if (bytes.length < 20 || view.getUint32(0, true) !== GLB_MAGIC || view.getUint32(4, true) !== 2) {
    throw new Error('addMorphAnimation: not a binary glTF 2.0 file (.glb)');
  }
  const length = Math.min(view.getUint32(8, true), bytes.length);
  let json = null;
  let bin = null;
  for (let at = 12; at + 8 <= length;) {
    const chunkLength = view.getUint32(at, true);
    const type = view.getUint32(at + 4, true);
    const data = bytes.subarray(at + 8, at + 8 + chunkLength);
    if (type === JSON_CHUNK && json === null) json = JSON.parse(new TextDecoder().decode(data));
    else if (type === BIN_CHUNK && bin === null) bin = data;
    at += 8 + align4(chunkLength);
  }
  if (json === null) throw new Error('addMorphAnimation: the .glb has no JSON chunk');
  if (bin === null || !json.buffers?.[0] || json.buffers[0].uri !== undefined) {
    throw new Error('addMorphAnimation: the .glb keeps its data outside its binary chunk, which this does not '
      + 'rewrite; export it as a single .glb');
  }
  return { json, bin: bin.subarray(0, json.buffers[0].byteLength) };
}

/** A .glb of a JSON chunk (padded with spaces) and a binary chunk (padded with zeros). */
function writeGlb(json, bin) {
  const text = new TextEncoder().encode(JSON.stringify(json));
  const jsonLength = align4(text.length);
  const binLength = align4(bin.length);
  const total = 12 + 8 + jsonLength + 8 + binLength;
  const bytes = new Uint8Array(total);
  const view = new DataView(bytes.buffer);
  view.setUint32(0, GLB_MAGIC, true);
  view.setUint32(4, 2, true);
  view.setUint32(8, total, true);
  view.setUint32(12, jsonLength, true);
  view.setUint32(16, JSON_CHUNK, true);
  bytes.set(text, 20);
  bytes.fill(0x20, 20 + text.length, 20 + jsonLength);
  const binAt = 20 + jsonLength;
  view.setUint32(binAt, binLength, true);
  view.setUint32(binAt + 4, BIN_CHUNK, true);
  bytes.set(bin, binAt + 8);
  return bytes;
}

function align4(value) {
  return Math.ceil(value / 4) * 4;
}
