import { Box3, LoaderUtils, Vector3 } from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { RigSchema } from './RigSchema.js';
import { VrmExpressions } from './VrmExpressions.js';

/** Vertical field of view, in degrees, of the camera framed around a rig that brings no `view`. */
const FOREIGN_FOV = 30;

/** Margin around the bounding box when framing a rig that brings no `view`. */
const FOREIGN_FRAMING_MARGIN = 1.1;

/** Region given to controls derived from morph target names: a foreign rig says nothing about regions. */
const FOREIGN_REGION = 'morph targets';

/**
 * A character loaded from a glTF file, with its rig: the meshes that carry morph targets, the ordered rig
 * parameters, key poses and the camera view.
 *
 * An ExprGen character describes itself in `scene.extras.exprgen` (docs/character-format.md). Any other
 * glTF with morph targets (a "foreign" rig, e.g. three.js' RobotExpressive) still works: its parameters are
 * its morph target names, it has no key poses, and its view is framed from its bounding box. A VRM avatar
 * (1.0 or 0.x, read by `@pixiv/three-vrm`, which is fetched only for such a file) is rigged by its
 * expressions: its parameters are their names (`happy`, `blink`, `aa`, ...), and its view frames the meshes
 * with morph targets (its face, not its whole body).
 */
export class CharacterModel {
  /**
   * Loads a character from a URL or from the bytes of a .glb file. A URL is fetched once per page (the
   * viewer's panel and the stage its "Reads as" renders on load the same file; a failed fetch is tried
   * again).
   *
   * @param {string|ArrayBuffer} source - URL of a .glb/.gltf, or the contents of a .glb.
   * @returns {Promise<CharacterModel>}
   * @throws {Error} `CharacterModel: ...` when the file cannot be fetched, is not glTF, cannot be parsed, or
   *   holds no morph targets.
   */
  static async load(source) {
    const what = typeof source === 'string' ? source : 'the file';
    let bytes = source;
    let resourcePath = '';
    if (typeof source === 'string') {
      const url = new URL(source, globalThis.location?.href).href;
      try {
        bytes = await fetchOnce(url);
      } catch (error) {
        throw new Error(`CharacterModel: could not load ${what}: ${reason(error)}`, { cause: error });
      }
      resourcePath = LoaderUtils.extractUrlBase(url);
    }
    if (!looksLikeGltf(bytes)) {
      throw new Error(`CharacterModel: ${what} is not a glTF model (a .glb starts with the bytes "glTF", a .gltf `
        + 'is JSON); open a .glb, .gltf or .vrm file');
    }
    const loader = new GLTFLoader();
    const vrmExtension = vrmExtensionOf(bytes);
    let vrmModule = null;
    if (vrmExtension) {
      vrmModule = await import('@pixiv/three-vrm');
      loader.register((parser) => new vrmModule.VRMLoaderPlugin(parser));
    }
    let gltf;
    try {
      gltf = await loader.parseAsync(bytes, resourcePath);
    } catch (error) {
      const kind = vrmExtension ? ` (a VRM file, read by three-vrm)` : '';
      throw new Error(`CharacterModel: could not load ${what}${kind}: ${reason(error)}`, { cause: error });
    }
    const vrm = gltf.userData.vrm ?? null;
    if (vrmExtension && !vrm) {
      throw new Error(`CharacterModel: ${what} says it is a VRM (its ${vrmExtension} extension), but its `
        + 'avatar could not be read from it (three-vrm found no meta or humanoid)');
    }
    if (vrm?.meta?.metaVersion === '0') vrmModule.VRMUtils.rotateVRM0(vrm);
    return new CharacterModel(vrm ? vrm.scene : gltf.scene, { vrm });
  }

  /**
   * @param {Object3D} root - The character's scene graph, e.g. `gltf.scene`.
   * @param {{vrm?: ?import('@pixiv/three-vrm').VRM}} [options] - `vrm`: the avatar three-vrm read from the
   *   file (`gltf.userData.vrm`), whose expressions are the rig.
   * @throws {Error} `CharacterModel: ...` when no mesh has morph targets (a VRM: no expressions), or the
   *   description names a parameter that no mesh has a morph target for.
   */
  constructor(root, { vrm = null } = {}) {
    /**
     * The character's scene graph.
     *
     * @type {Object3D}
     */
    this.root = root;

    /**
     * The meshes that carry morph targets; a rig is applied to all of them.
     *
     * @type {Mesh[]}
     */
    this.morphMeshes = [];
    root.traverse((object) => {
      if (object.isMesh && object.morphTargetDictionary && object.morphTargetInfluences) {
        this.morphMeshes.push(object);
      }
    });

    /**
     * A VRM avatar's expressions, which are its rig; null for any other glTF.
     *
     * @type {?VrmExpressions}
     */
    this.vrm = vrm ? new VrmExpressions(vrm) : null;
    if (!this.vrm && this.morphMeshes.length === 0) {
      throw new Error('CharacterModel: the model has no mesh with morph targets, so there is nothing to rig');
    }

    const description = this.vrm ? null : root.userData.exprgen ?? null;

    /**
     * The character's own description (`scene.extras.exprgen`), or null for a foreign rig.
     *
     * @type {?Object}
     */
    this.description = description;

    /**
     * The rig parameters, in rig order: `{name, region, au?, description?}`.
     *
     * @type {Array<{name: string, region: string, au?: string, description?: string}>}
     */
    this.parameters = this.vrm?.parameters ?? description?.parameters ?? this.#parametersFromMorphTargets();

    /**
     * Animator-style poses `{name, class, intensity, rig}`; empty for a foreign rig.
     *
     * @type {Array<{name: string, class: string, intensity: number, rig: Object<string, number>}>}
     */
    this.keyPoses = description?.keyPoses ?? [];

    /**
     * The camera the viewer and the renderer use: `{target: [x, y, z], distance, fov}`.
     *
     * @type {{target: number[], distance: number, fov: number}}
     */
    this.view = description?.view ?? this.#viewFromBounds();

    /**
     * The rule for this character's rigs.
     *
     * @type {RigSchema}
     */
    this.schema = new RigSchema(this.parameters.map((parameter) => parameter.name));

    for (const name of this.vrm ? [] : this.schema.parameterNames) {
      if (!this.morphMeshes.some((mesh) => name in mesh.morphTargetDictionary)) {
        throw new Error(`CharacterModel: parameter "${name}" has no morph target of that name on any mesh`);
      }
    }
  }

  /**
   * The character's name: from its description, else the root node's name.
   *
   * @type {string}
   */
  get name() {
    return this.description?.name ?? this.root.name;
  }

  /**
   * Applies a rig: each parameter's value becomes the weight of the morph target of that name on every
   * mesh that has it (a VRM: of the expression of that name). Missing parameters are 0.
   *
   * @param {Object<string, number>} rig - Parameter name to value in [0, 1].
   * @throws {Error} `CharacterModel: ...` for an unknown parameter or a value that is not a number in [0, 1];
   *   the model is left unchanged.
   */
  setRig(rig) {
    const full = this.schema.normalize(rig, 'CharacterModel');
    if (this.vrm) {
      this.vrm.set(full);
      return;
    }
    for (const mesh of this.morphMeshes) {
      const dictionary = mesh.morphTargetDictionary;
      for (const [name, value] of Object.entries(full)) {
        const index = dictionary[name];
        if (index !== undefined) mesh.morphTargetInfluences[index] = value;
      }
    }
  }

  /**
   * The rig the model shows, read back from the morph target weights.
   *
   * @returns {Object<string, number>} Every parameter, in rig order.
   */
  getRig() {
    if (this.vrm) return this.vrm.get();
    const rig = {};
    for (const name of this.schema.parameterNames) {
      const mesh = this.morphMeshes.find((candidate) => name in candidate.morphTargetDictionary);
      rig[name] = mesh.morphTargetInfluences[mesh.morphTargetDictionary[name]];
    }
    return rig;
  }

  /**
   * The morph target weights a rig gives: the rig itself for a glTF (its parameters are its morph targets), the
   * weights three-vrm's expression binds give for a VRM. What the model shows is left as it is.
   *
   * @param {Object<string, number>} rig - Parameter name to value in [0, 1] (missing: 0).
   * @returns {Object<string, number>} Morph target name to weight.
   * @throws {Error} `CharacterModel: ...` for a rig setRig() would refuse.
   */
  morphWeightsOf(rig) {
    const full = this.schema.normalize(rig, 'CharacterModel');
    return this.vrm ? this.vrm.morphWeights(full, this.morphMeshes) : full;
  }

  /**
   * Frees the geometries, materials and textures of the model.
   */
  dispose() {
    this.root.traverse((object) => {
      if (!object.isMesh) return;
      object.geometry.dispose();
      for (const material of [object.material].flat()) {
        for (const value of Object.values(material)) {
          if (value?.isTexture) value.dispose();
        }
        material.dispose();
      }
    });
  }

  #parametersFromMorphTargets() {
    const names = [];
    for (const mesh of this.morphMeshes) {
      const byIndex = Object.entries(mesh.morphTargetDictionary).sort((a, b) => a[1] - b[1]);
      for (const [name] of byIndex) {
        if (!names.includes(name)) names.push(name);
      }
    }
    return names.map((name) => ({ name, region: FOREIGN_REGION }));
  }

  #viewFromBounds() {
    this.root.updateWorldMatrix(true, true);
    // Geometry bounds (not `precise`): they include how far the morph targets reach, so no pose leaves the frame.
    // A VRM frames its face: the meshes its expressions move, not a whole body.
    const framed = this.vrm && this.morphMeshes.length ? this.morphMeshes : [this.root];
    const box = new Box3();
    for (const object of framed) box.expandByObject(object);
    const size = box.getSize(new Vector3());
    const halfFov = (FOREIGN_FOV / 2) * (Math.PI / 180);
    // Far enough that the front face of the box fits the (square) view, plus half its depth.
    const halfExtent = (Math.max(size.x, size.y) / 2) * FOREIGN_FRAMING_MARGIN;
    const distance = halfExtent / Math.tan(halfFov) + size.z / 2;
    if (!(distance > 0)) throw new Error('CharacterModel: the model has no extent to frame');
    return { target: box.getCenter(new Vector3()).toArray(), distance, fov: FOREIGN_FOV };
  }
}

/** Whether `bytes` can be glTF at all: a .glb's first four bytes, or text that opens a JSON object (a .gltf). */
function looksLikeGltf(bytes) {
  if (bytes.byteLength >= 4 && new DataView(bytes).getUint32(0, true) === GLB_MAGIC) return true;
  const head = new TextDecoder().decode(new Uint8Array(bytes, 0, Math.min(bytes.byteLength, 256)));
  return head.replace(/^\uFEFF/, '').trimStart().startsWith('{');
}

/**
 * The VRM extension a glTF's JSON declares (`VRMC_vrm` for VRM 1.0, `VRM` for 0.x), or null; read from the
 * bytes before parsing, so three-vrm is fetched only for VRM files.
 */
function vrmExtensionOf(bytes) {
  const view = new DataView(bytes);
  let json = null;
  try {
    if (bytes.byteLength >= 20 && view.getUint32(0, true) === GLB_MAGIC) {
      const length = view.getUint32(12, true);
      if (view.getUint32(16, true) === GLB_JSON_CHUNK) json = new TextDecoder().decode(new Uint8Array(bytes, 20, length));
    } else {
      json = new TextDecoder().decode(new Uint8Array(bytes));
    }
    const used = JSON.parse(json)?.extensionsUsed ?? [];
    return ['VRMC_vrm', 'VRM'].find((name) => used.includes(name)) ?? null;
  } catch {
    return null;  // not glTF: the loader says what is wrong
  }
}

/** The bytes of every character file fetched by URL, by absolute URL (a promise while being fetched). */
const FETCHED = new Map();

/** The bytes at `url`, fetched at the first call; a fetch that fails is forgotten, so the next call tries again. */
function fetchOnce(url) {
  if (!FETCHED.has(url)) {
    const bytes = fetch(url).then((response) => {
      if (!response.ok) throw new Error(`${response.status} ${response.statusText}`.trim());
      return response.arrayBuffer();
    });
    bytes.catch(() => FETCHED.delete(url));
    FETCHED.set(url, bytes);
  }
  return FETCHED.get(url);
}

/** "glTF", the first four bytes of a .glb. */
const GLB_MAGIC = 0x46546c67;

/** "JSON", the type of a .glb's first chunk. */
const GLB_JSON_CHUNK = 0x4e4f534a;

function reason(error) {
  return error instanceof Error ? error.message : String(error);
}
