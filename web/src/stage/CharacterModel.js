import { Box3, Vector3 } from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { RigSchema } from './RigSchema.js';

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
 * its morph target names, it has no key poses, and its view is framed from its bounding box.
 */
export class CharacterModel {
  /**
   * Loads a character from a URL or from the bytes of a .glb file.
   *
   * @param {string|ArrayBuffer} source - URL of a .glb/.gltf, or the contents of a .glb.
   * @returns {Promise<CharacterModel>}
   * @throws {Error} `CharacterModel: ...` when the file cannot be fetched or parsed, or holds no morph targets.
   */
  static async load(source) {
    const loader = new GLTFLoader();
    let gltf;
    try {
      gltf = typeof source === 'string' ? await loader.loadAsync(source) : await loader.parseAsync(source, '');
    } catch (error) {
      const what = typeof source === 'string' ? source : 'the file';
      throw new Error(`CharacterModel: could not load ${what}: ${reason(error)}`, { cause: error });
    }
    return new CharacterModel(gltf.scene);
  }

  /**
   * @param {Object3D} root - The character's scene graph, e.g. `gltf.scene`.
   * @throws {Error} `CharacterModel: ...` when no mesh has morph targets, or the description names a
   *   parameter that no mesh has a morph target for.
   */
  constructor(root) {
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
    if (this.morphMeshes.length === 0) {
      throw new Error('CharacterModel: the model has no mesh with morph targets, so there is nothing to rig');
    }

    const description = root.userData.exprgen ?? null;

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
    this.parameters = description ? description.parameters : this.#parametersFromMorphTargets();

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

    for (const name of this.schema.parameterNames) {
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
   * mesh that has it. Missing parameters are 0.
   *
   * @param {Object<string, number>} rig - Parameter name to value in [0, 1].
   * @throws {Error} `CharacterModel: ...` for an unknown parameter or a value that is not a number in [0, 1];
   *   the model is left unchanged.
   */
  setRig(rig) {
    const full = this.schema.normalize(rig, 'CharacterModel');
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
    const rig = {};
    for (const name of this.schema.parameterNames) {
      const mesh = this.morphMeshes.find((candidate) => name in candidate.morphTargetDictionary);
      rig[name] = mesh.morphTargetInfluences[mesh.morphTargetDictionary[name]];
    }
    return rig;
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
    const box = new Box3().setFromObject(this.root);
    const size = box.getSize(new Vector3());
    const halfFov = (FOREIGN_FOV / 2) * (Math.PI / 180);
    // Far enough that the front face of the box fits the (square) view, plus half its depth.
    const halfExtent = (Math.max(size.x, size.y) / 2) * FOREIGN_FRAMING_MARGIN;
    const distance = halfExtent / Math.tan(halfFov) + size.z / 2;
    if (!(distance > 0)) throw new Error('CharacterModel: the model has no extent to frame');
    return { target: box.getCenter(new Vector3()).toArray(), distance, fov: FOREIGN_FOV };
  }
}

function reason(error) {
  return error instanceof Error ? error.message : String(error);
}
