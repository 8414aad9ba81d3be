import * as ort from 'onnxruntime-web';

import { alignedCrop, cropMatrix, equalizeHistogram } from '../face/align.js';
import { FEATURES, geometricFeatures } from '../face/geometry.js';
import { Manifest } from '../Manifest.js';

// Where Node's scripts (benchmarks/rig_smoothing.mjs) have imported it from.
export { mostLikely } from './mostLikely.js';

/**
 * @typedef {Object} ExpressionTransferOptions
 * @property {Manifest|Object|null} [manifest=null] - The manifest, or its parsed JSON; null: fetched from
 *   Manifest.DEFAULT_URL.
 * @property {string|Uint8Array|ArrayBuffer|null} [transferModel=null] - The transfer ONNX file: URL, file path
 *   under Node, or bytes; null: the manifest's `transfer` file, resolved against the manifest's URL (a
 *   manifest given as JSON has none, so give the model with it).
 * @property {string|Uint8Array|ArrayBuffer|null} [scnnModel=null] - The SCNN ONNX file, likewise.
 */

/**
 * @typedef {Object} Transfer
 * @property {Object<string, number>} expression - Class to probability, in the manifest's class order.
 * @property {Object<string, Object<string, number>>} rigs - Character to rig (parameter to value in [0, 1],
 *   in the character's parameter order), for every character the transfer network drives.
 */

/**
 * @typedef {Object} Perception
 * @property {Object<string, number>} expression - Class to probability, in the manifest's class order.
 */

const DEFAULTS = {
  manifest: null,
  transferModel: null,
  scnnModel: null,
};

/**
 * @typedef {Object} RigOutput
 * @property {string} character
 * @property {string} output - The transfer network's output name ("rig_mira").
 * @property {string[]} parameters - The character's parameters, in the output's order.
 */

const RETRAIN = 'run `exprgen train all` to export the networks again';

/**
 * The expression transfer in the browser: an aligned face crop and the face's landmarks to expression
 * probabilities and a rig for each character, and the SCNN's reading of a crop, with the numbers of Python's
 * TransferNetworks (training/exprgen/transfer/runtime.py). Both networks read what the manifest describes:
 * the 48x48 gray crop, histogram-equalized here as Pillow's ImageOps.equalize does, scaled to [0, 1], NCHW;
 * the transfer network also the face's geometric features (face/geometry.js) from the landmarks its entry
 * names, which the primary character's rig follows; the SCNN also the same character's crop at rest, which
 * it reads the crop against.
 *
 * ```js
 * const transfer = await ExpressionTransfer.create({ manifest });
 * const face = await pipeline.detect(file); // FacePipeline with its default crop and `landmarks: true`
 * const { expression, rigs } = await transfer.transfer(face.crop, face.landmarks);
 * animator.animateTo(rigs.mira);
 * await transfer.close();
 * ```
 *
 * create() loads the transfer network only; the SCNN loads at the first perceive() or perceiveRender(), so a
 * page's first rigs do not wait for (nor download) a network that only its readouts need.
 *
 * onnxruntime-web is configured through `ort.env` by the page (threads, WASM paths).
 */
export class ExpressionTransfer {
  /**
   * @param {ExpressionTransferOptions} [options]
   * @returns {Promise<ExpressionTransfer>}
   * @throws {Error} `ExpressionTransfer: ...` for a bad option, a manifest without well-formed transfer and
   *   scnn networks, or a transfer network that cannot be loaded (the SCNN's file is first read by perceive());
   *   `Manifest: ...` when the manifest is invalid.
   */
  static async create(options = {}) {
    const unknown = Object.keys(options).filter((key) => !(key in DEFAULTS));
    if (unknown.length > 0) throw new Error(`ExpressionTransfer: unknown option ${unknown.join(', ')}`);
    const settings = { ...DEFAULTS, ...options };
    const given = settings.manifest;
    let manifest;
    if (given === null) manifest = await Manifest.load();
    else if (given instanceof Manifest) manifest = given;
    else manifest = new Manifest(given, null);

    const transfer = describeTransfer(manifest);
    const scnn = describeScnn(manifest, transfer.size);
    // Both sources are checked now, so that a missing option fails here rather than at the first readout.
    const transferSource = modelSource(manifest, transfer.entry, settings.transferModel, 'transferModel');
    scnn.source = modelSource(manifest, scnn.entry, settings.scnnModel, 'scnnModel');
    transfer.session = await loadSession(transfer.entry, transferSource);
    return new ExpressionTransfer(manifest, transfer, scnn);
  }

  /**
   * Use ExpressionTransfer.create().
   *
   * @param {Manifest} manifest
   * @param {Object} transfer - The transfer network: its manifest entry, session, input name, crop size and
   *   rig outputs.
   * @param {Object} scnn - The SCNN: its manifest entry, model source (loaded at the first perceive()) and
   *   input name.
   */
  constructor(manifest, transfer, scnn) {
    /** The manifest the networks are described by. @type {Manifest} */
    this.manifest = manifest;
    /** Side of the crop both networks read, from the manifest (48). @type {number} */
    this.cropSize = transfer.size;
    /** The characters the transfer network drives, in its output order. @type {string[]} */
    this.characters = transfer.rigs.map((rig) => rig.character);
    /**
     * The expressiveness transfer() takes, `[lowest, highest]` (1 is the trained strength). @type {number[]}
     */
    this.expressivenessRange = [...transfer.expressiveness.range];
    this.#transfer = transfer;
    this.#scnn = scnn;
  }

  #transfer;
  #scnn;
  /** The SCNN's session as it loads, shared by every readout; null before the first and after a failure. */
  #scnnLoading = null;
  #closed = false;

  /**
   * The expression of a face and every character's rig for it.
   *
   * @param {import('../face/align.js').Crop} crop - The face pipeline's aligned crop: 48x48 gray, not
   *   equalized (FacePipeline's defaults).
   * @param {number[][]} landmarks - The same face's 468 face-mesh landmarks, `[x, y, z]` in any one pixel
   *   frame (FacePipeline's with its `landmarks` option).
   * @param {{expressiveness?: number}} [options] - `expressiveness` (default 1, the trained strength):
   *   multiplies the primary's rig, clipped to its range, before the secondaries are made from it; within
   *   expressivenessRange.
   * @returns {Promise<Transfer>}
   * @throws {Error} `ExpressionTransfer: ...` for a crop of another size or colour, landmarks that are not
   *   the face mesh's, an expressiveness out of range, or after close().
   */
  async transfer(crop, landmarks, { expressiveness = 1 } = {}) {
    this.#open('transfer');
    const { session, input, geometry, rigs } = this.#transfer;
    const [low, high] = this.expressivenessRange;
    if (!(typeof expressiveness === 'number' && expressiveness >= low && expressiveness <= high)) {
      throw new Error(
        `ExpressionTransfer: expressiveness must be a number from ${low} to ${high} (1 is the trained strength), `
        + `not ${JSON.stringify(expressiveness)}`,
      );
    }
    const outputs = await session.run({
      [input]: this.#tensor(crop, 'transfer'),
      [geometry.input]: geometryTensor(landmarks, geometry.landmarks),
      [this.#transfer.expressiveness.input]: new ort.Tensor('float32', new Float32Array([expressiveness]), [1, 1]),
    });
    return {
      expression: this.#probabilities(outputs.expression.data),
      rigs: Object.fromEntries(rigs.map(({ character, output, parameters }) => {
        const values = outputs[output].data;
        return [character, Object.fromEntries(parameters.map((name, index) => [name, values[index]]))];
      })),
    };
  }

  /**
   * How the SCNN reads a crop: the expression a character's render shows. The SCNN reads it against the same
   * character at rest (the manifest's scnn entry describes both crops).
   *
   * @param {import('../face/align.js').Crop} crop - 48x48 gray, not equalized.
   * @param {string|import('../face/align.js').Crop} rest - A character the manifest's scnn entry has a rest
   *   crop of (`"mira"`), or the character's own rest-pose crop, aligned as `crop` is.
   * @returns {Promise<Perception>}
   * @throws {Error} `ExpressionTransfer: ...` for a crop of another size or colour, a character without a rest
   *   crop, an SCNN that cannot be loaded (the next call tries again), or after close().
   */
  async perceive(crop, rest) {
    this.#open('perceive');
    const image = this.#pixels(crop, 'perceive');
    const reference = typeof rest === 'string' ? this.#restCrop(rest) : this.#pixels(rest, 'perceive');
    const size = this.cropSize;
    const pair = new Float32Array(2 * size * size);
    pair.set(image);
    pair.set(reference, size * size);
    const session = await this.#scnnSession();
    this.#open('perceive');
    const { logits } = await session.run({ [this.#scnn.input]: new ort.Tensor('float32', pair, [1, 2, size, size]) });
    const largest = Math.max(...logits.data);
    const exponentials = Array.from(logits.data, (logit) => Math.exp(logit - largest));
    const total = exponentials.reduce((sum, value) => sum + value, 0);
    return { expression: this.#probabilities(exponentials.map((value) => value / total)) };
  }

  /**
   * How the SCNN reads a render of a shipped character: cropped as its training images were (the character's
   * rest keypoints from the manifest, scaled to the render) and read against its rest crop. What
   * `exprgen perceive RENDER --character NAME` gives for the same render.
   *
   * @param {import('../face/warp.js').RGBImage} render - A square render in the character's view, RGB (3
   *   bytes a pixel), top row first; the SCNN was trained on 128x128 renders, and reads other sizes less
   *   surely.
   * @param {string} character - A character the manifest's scnn entry has rest keypoints and a rest crop of.
   * @returns {Promise<Perception>}
   * @throws {Error} `ExpressionTransfer: ...` for a render that is not square RGB, a character the SCNN has no
   *   rest pose of, an SCNN that cannot be loaded (the next call tries again), or after close().
   */
  async perceiveRender(render, character) {
    const { data, width, height } = render ?? {};
    if (!(data?.length === width * height * 3) || width !== height || width < 1) {
      throw new Error(`ExpressionTransfer: perceiveRender() needs a square RGB render (3 bytes a pixel), got `
        + `${width}x${height} with ${data?.length ?? 'no'} bytes`);
    }
    const keypoints = this.#scnn.keypoints[character];
    if (keypoints === undefined) {
      throw new Error(
        `ExpressionTransfer: perceiveRender() has no rest keypoints of ${JSON.stringify(character)}; known: `
        + `${Object.keys(this.#scnn.keypoints).join(', ') || 'none'}; ${RETRAIN}`,
      );
    }
    const matrix = cropMatrix(keypoints.map(([x, y]) => [x * width, y * width]), this.cropSize);
    return this.perceive(alignedCrop(render, matrix, this.cropSize, true, false), character);
  }

  /**
   * Releases the networks; transfer() and perceive() fail after this.
   *
   * @returns {Promise<void>}
   */
  async close() {
    const { session } = this.#transfer;
    const scnn = this.#scnnLoading;
    this.#closed = true;
    this.#transfer.session = null;
    this.#scnnLoading = null;
    // An SCNN still loading is released once it has loaded; one that failed has nothing to release.
    await Promise.all([session?.release(), scnn?.then((loaded) => loaded.release(), () => {})]);
  }

  #open(method) {
    if (this.#closed) throw new Error(`ExpressionTransfer: ${method}() after close()`);
  }

  /** The SCNN's session: loaded at the first readout, once for all of them, and again after a failed load. */
  #scnnSession() {
    if (!this.#scnnLoading) {
      const loading = loadSession(this.#scnn.entry, this.#scnn.source, 'perceive() tries again at its next call');
      this.#scnnLoading = loading;
      loading.catch(() => {
        if (this.#scnnLoading === loading) this.#scnnLoading = null;
      });
    }
    return this.#scnnLoading;
  }

  /** The network input of one crop: equalized, pixel / 255, (1, 1, size, size). */
  #tensor(crop, method) {
    const size = this.cropSize;
    return new ort.Tensor('float32', this.#pixels(crop, method), [1, 1, size, size]);
  }

  /** A shipped character's rest crop from the scnn entry's `restCrops`, as network pixels. */
  #restCrop(character) {
    const size = this.cropSize;
    const encoded = this.#scnn.rests[character];
    if (encoded === undefined) {
      throw new Error(
        `ExpressionTransfer: perceive() has no rest crop of ${JSON.stringify(character)}; known: `
        + `${Object.keys(this.#scnn.rests).join(', ')}. Pass that character's own rest-pose crop instead`,
      );
    }
    const data = Uint8Array.from(atob(encoded), (char) => char.charCodeAt(0));
    return this.#pixels({ data, width: size, height: size, channels: 1 }, 'perceive');
  }

  /** One crop's network pixels: checked, equalized, pixel / 255. */
  #pixels(crop, method) {
    const size = this.cropSize;
    const { data, width, height, channels } = crop ?? {};
    const fits = data instanceof Uint8Array && data.length === size * size;
    if (!fits || width !== size || height !== size || channels !== 1) {
      const got = data instanceof Uint8Array ? `${width}x${height} with ${channels} channels` : 'no Uint8Array data';
      throw new Error(
        `ExpressionTransfer: ${method}() needs a ${size}x${size} gray crop, as FacePipeline makes with its default `
        + `cropSize and grayscale; got ${got}`,
      );
    }
    return Float32Array.from(equalizeHistogram(crop).data, (level) => level / 255);
  }

  #probabilities(values) {
    return Object.fromEntries(this.manifest.classes.map((name, index) => [name, values[index]]));
  }
}

/**
 * The manifest's transfer network, checked against the characters and classes it serves.
 *
 * @returns {{entry: Object, input: string, size: number, geometry: {input: string, landmarks: Object<string,
 *   number>}, rigs: RigOutput[]}}
 */
function describeTransfer(manifest) {
  const entry = findNetwork(manifest, 'transfer');
  const { input, size } = describeInput(entry, 3);
  const geometry = describeGeometry(entry);
  const expressiveness = describeExpressiveness(entry);
  expectClassOutput(manifest, entry, 'expression');
  const rigs = entry.outputs.filter((output) => 'character' in output).map((output) => {
    const { name, character, parameters, shape } = output;
    const known = manifest.characters.find((candidate) => candidate.name === character);
    if (!known) {
      throw new Error(
        `ExpressionTransfer: the transfer network drives character ${JSON.stringify(character)}, which the `
        + `manifest does not list; ${RETRAIN}`,
      );
    }
    const expected = known.parameters.map((parameter) => parameter.name);
    const sameOrder = Array.isArray(parameters) && parameters.join('\n') === expected.join('\n');
    if (!sameOrder || shape.at(-1) !== expected.length) {
      throw new Error(
        `ExpressionTransfer: the transfer network's output "${name}" does not list ${character}'s parameters in `
        + `the manifest's order (the character changed after training); ${RETRAIN}`,
      );
    }
    return { character, output: name, parameters: expected };
  });
  if (rigs.length === 0) {
    throw new Error(`ExpressionTransfer: the transfer network has no rig outputs (with a character); ${RETRAIN}`);
  }
  return { entry, input, size, geometry, expressiveness, rigs };
}

/**
 * The manifest's SCNN, checked to read the transfer network's crops, each stacked with a rest crop.
 *
 * @returns {{entry: Object, input: string, rests: Object<string, string>, keypoints: Object<string, number[][]>}}
 */
function describeScnn(manifest, size) {
  const entry = findNetwork(manifest, 'scnn');
  const input = describeInput(entry, 1, 2);
  if (input.size !== size) {
    throw new Error(
      `ExpressionTransfer: the scnn network reads ${input.size}x${input.size} crops, the transfer network `
      + `${size}x${size}; ${RETRAIN}`,
    );
  }
  expectClassOutput(manifest, entry, 'logits');
  return { entry, input: input.input, rests: entry.restCrops ?? {}, keypoints: entry.restKeypoints ?? {} };
}

function findNetwork(manifest, name) {
  let entry;
  try {
    entry = manifest.network(name);
  } catch (error) {
    throw new Error(
      `ExpressionTransfer: the manifest lists no ${name} network; run \`exprgen train all\` (it exports the `
      + 'transfer and scnn networks into models/)',
      { cause: error },
    );
  }
  if (entry.file === undefined) {
    throw new Error(`ExpressionTransfer: the manifest's ${name} entry names no ONNX file; ${RETRAIN}`);
  }
  return entry;
}

/** The first of `count` inputs: `channels` gray square crops stacked, (batch, channels, size, size). */
function describeInput(entry, count, channels = 1) {
  const shape = entry.inputs[0].shape;
  const square = entry.inputs.length === count && shape.length === 4 && shape[1] === channels
    && Number.isInteger(shape[2]) && shape[2] === shape[3];
  if (!square) {
    const what = count === 1 ? 'one input' : `${count} inputs, the first`;
    throw new Error(
      `ExpressionTransfer: the ${entry.name} network must have ${what} of (batch, ${channels}, size, size) `
      + 'gray crops, '
      + `not ${JSON.stringify(entry.inputs.map((input) => input.shape))}; ${RETRAIN}`,
    );
  }
  return { input: entry.inputs[0].name, size: shape[2] };
}

/** The transfer network's third input: one number a face, with its range. */
function describeExpressiveness(entry) {
  const { name, shape, range } = entry.inputs[2];
  const valid = Array.isArray(shape) && shape.length === 2 && shape[1] === 1 && Array.isArray(range)
    && range.length === 2 && range.every(Number.isFinite) && range[0] < 1 && range[1] > 1;
  if (!valid) {
    throw new Error(
      `ExpressionTransfer: the transfer network's input "${name}" must be the expressiveness, (batch, 1) with a `
      + `range around 1, not ${JSON.stringify(entry.inputs[2])}; ${RETRAIN}`,
    );
  }
  return { input: name, range };
}

/** The transfer network's second input: the features of face/geometry.js from the landmarks it names. */
function describeGeometry(entry) {
  const { name, shape, features, landmarks } = entry.inputs[1];
  const same = Array.isArray(features) && features.join('\n') === FEATURES.join('\n')
    && shape.length === 2 && shape[1] === FEATURES.length;
  if (!same) {
    throw new Error(
      `ExpressionTransfer: the transfer network's input "${name}" must be the geometric features `
      + `${FEATURES.join(', ')} (face/geometry.js), not ${JSON.stringify(features)}; ${RETRAIN}`,
    );
  }
  const indices = Object.values(landmarks ?? {});
  if (indices.length === 0 || !indices.every((index) => Number.isInteger(index) && index >= 0)) {
    throw new Error(
      `ExpressionTransfer: the transfer network's input "${name}" must name its face-mesh landmarks (name to `
      + `index); ${RETRAIN}`,
    );
  }
  return { input: name, landmarks };
}

/** The (1, features) geometry input of one face's face-mesh landmarks. */
function geometryTensor(landmarks, named) {
  const largest = Math.max(...Object.values(named));
  const usable = Array.isArray(landmarks) && landmarks.length > largest
    && landmarks.every((point) => Array.isArray(point) && Number.isFinite(point[0]) && Number.isFinite(point[1]));
  if (!usable) {
    const got = Array.isArray(landmarks) ? `${landmarks.length} points` : String(landmarks);
    throw new Error(
      'ExpressionTransfer: transfer() needs the face\'s face-mesh landmarks, 468 [x, y, z] points, as '
      + `FacePipeline gives with its \`landmarks\` option; got ${got}`,
    );
  }
  const points = Object.fromEntries(Object.entries(named).map(([name, index]) => [name, landmarks[index]]));
  const features = geometricFeatures(points);
  return new ort.Tensor('float32', Float32Array.from(features), [1, features.length]);
}

/** An output of (batch, classes) in the manifest's class order. */
function expectClassOutput(manifest, entry, name) {
  const output = entry.outputs.find((candidate) => candidate.name === name);
  if (!output || output.shape.length !== 2 || output.shape[1] !== manifest.classes.length) {
    throw new Error(
      `ExpressionTransfer: the ${entry.name} network must have an output "${name}" of (batch, `
      + `${manifest.classes.length}), one per class; ${RETRAIN}`,
    );
  }
  if (!Array.isArray(entry.classes) || entry.classes.join('\n') !== manifest.classes.join('\n')) {
    throw new Error(
      `ExpressionTransfer: the ${entry.name} network's classes ${JSON.stringify(entry.classes)} are not the `
      + `manifest's (${manifest.classes.join(', ')}); ${RETRAIN}`,
    );
  }
}

/** What onnxruntime loads a network from: the option's model, or the manifest's file beside the manifest. */
function modelSource(manifest, entry, model, option) {
  if (model === null && manifest.url === null) {
    throw new Error(
      `ExpressionTransfer: ${option} is needed with a manifest given as JSON (it has no URL to find `
      + `${entry.file} from); pass the model or a Manifest`,
    );
  }
  return model ?? manifest.fileUrl(entry);
}

/** A network's session; `retry`, where given, says when a failed load is tried again. */
async function loadSession(entry, source, retry = null) {
  try {
    return await ort.InferenceSession.create(source);
  } catch (error) {
    const when = retry === null ? '' : ` (${retry})`;
    throw new Error(`ExpressionTransfer: could not load the ${entry.name} network${when}: ${error.message}`, {
      cause: error,
    });
  }
}
