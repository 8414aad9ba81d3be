import { RigSchema } from './stage/RigSchema.js';

/**
 * `models/manifest.json`: the one description of the models that clients read (docs/character-format.md):
 * the characters, and the networks the exports add. Loading validates it, so a broken manifest fails here
 * with a message naming the bad entry instead of somewhere later with an undefined.
 */
export class Manifest {
  /**
   * Where the app finds the manifest: the server (and vite's dev server) serve `models/` at `/models/`.
   *
   * @type {string}
   */
  static DEFAULT_URL = '/models/manifest.json';

  /**
   * Fetches and validates a manifest.
   *
   * @param {string} [url=Manifest.DEFAULT_URL] - Where the manifest is; character files resolve against it.
   * @returns {Promise<Manifest>}
   * @throws {Error} `Manifest: ...` when it cannot be fetched, is not JSON, or is not a valid manifest.
   */
  static async load(url = Manifest.DEFAULT_URL) {
    const absolute = new URL(url, globalThis.location?.href).href;
    let response;
    try {
      response = await fetch(absolute);
    } catch (error) {
      throw new Error(`Manifest: could not fetch ${url}: ${error.message}`, { cause: error });
    }
    if (!response.ok) {
      throw new Error(`Manifest: could not fetch ${url}: HTTP ${response.status} ${response.statusText}`.trim());
    }
    let json;
    try {
      json = await response.json();
    } catch (error) {
      throw new Error(`Manifest: ${url} is not valid JSON: ${error.message}`, { cause: error });
    }
    return new Manifest(json, absolute);
  }

  /**
   * @param {Object} json - The parsed manifest.
   * @param {string|null} url - Absolute URL of the manifest; character and network files resolve against it.
   *   null for a manifest that came without one (its JSON alone): fileUrl() then fails.
   * @throws {Error} `Manifest: ...` naming the first problem.
   */
  constructor(json, url) {
    expectObject(json, 'the manifest');
    expectStringList(json.classes, 'classes');

    /**
     * Absolute URL of the manifest; null when it came without one.
     *
     * @type {string|null}
     */
    this.url = url;

    /**
     * The expression classes, in their canonical order.
     *
     * @type {string[]}
     */
    this.classes = [...json.classes];

    if (!Array.isArray(json.characters) || json.characters.length === 0) {
      throw new Error('Manifest: characters must be a non-empty array');
    }
    json.characters.forEach((entry, index) => validateCharacter(entry, `characters[${index}]`, this.classes));
    const names = json.characters.map((entry) => entry.name);
    const repeated = names.find((name, index) => names.indexOf(name) !== index);
    if (repeated !== undefined) throw new Error(`Manifest: character "${repeated}" is listed twice`);

    /**
     * The characters, in manifest order.
     *
     * @type {Object[]}
     */
    this.characters = json.characters;

    // A manifest that only `exprgen characters build` wrote has no networks yet.
    const networks = json.networks ?? [];
    if (!Array.isArray(networks)) throw new Error('Manifest: networks must be an array');
    networks.forEach((entry, index) => validateNetwork(entry, `networks[${index}]`));
    const networkNames = networks.map((entry) => entry.name);
    const repeatedNetwork = networkNames.find((name, index) => networkNames.indexOf(name) !== index);
    if (repeatedNetwork !== undefined) throw new Error(`Manifest: network "${repeatedNetwork}" is listed twice`);

    /**
     * The networks, in manifest order: each with a `name`; an ONNX network also with its `file`, `inputs`
     * and `outputs` (`{name, shape}` each); and whatever its export adds.
     *
     * @type {Object[]}
     */
    this.networks = networks;
  }

  /**
   * The characters' names, in manifest order.
   *
   * @type {string[]}
   */
  get names() {
    return this.characters.map((entry) => entry.name);
  }

  /**
   * The entry of one character.
   *
   * @param {string} name - The character's name.
   * @returns {Object}
   * @throws {Error} `Manifest: unknown character ...` listing the known ones.
   */
  character(name) {
    const entry = this.characters.find((candidate) => candidate.name === name);
    if (!entry) {
      throw new Error(`Manifest: unknown character "${name}"; known characters: ${this.names.join(', ')}`);
    }
    return entry;
  }

  /**
   * The entry of one network.
   *
   * @param {string} name - The network's name, e.g. "transfer".
   * @returns {Object}
   * @throws {Error} `Manifest: no network ...` listing the networks it has.
   */
  network(name) {
    const entry = this.networks.find((candidate) => candidate.name === name);
    if (!entry) {
      const listed = this.networks.map((candidate) => candidate.name).join(', ') || 'none';
      throw new Error(`Manifest: no network "${name}" in the manifest; it lists ${listed}`);
    }
    return entry;
  }

  /**
   * The absolute URL of a character's glTF file or a network's ONNX file.
   *
   * @param {Object} entry - A character or network entry of this manifest.
   * @returns {string}
   * @throws {Error} `Manifest: ...` when the manifest has no URL.
   */
  fileUrl(entry) {
    if (this.url === null) {
      throw new Error(
        `Manifest: cannot resolve ${entry.file}: the manifest has no URL; give the constructor one or use `
        + 'Manifest.load()',
      );
    }
    return new URL(entry.file, this.url).href;
  }
}

function validateCharacter(entry, where, classes) {
  expectObject(entry, where);
  for (const key of ['name', 'title', 'file']) expectString(entry[key], `${where}.${key}`);
  where = `character "${entry.name}"`;
  if (!Array.isArray(entry.parameters) || entry.parameters.length === 0) {
    throw new Error(`Manifest: ${where}.parameters must be a non-empty array`);
  }
  entry.parameters.forEach((parameter, index) => {
    expectObject(parameter, `${where}.parameters[${index}]`);
    expectString(parameter.name, `${where}.parameters[${index}].name`);
    expectString(parameter.region, `${where}.parameters[${index}].region`);
  });
  const parameterNames = entry.parameters.map((parameter) => parameter.name);
  const repeated = parameterNames.find((name, index) => parameterNames.indexOf(name) !== index);
  if (repeated !== undefined) throw new Error(`Manifest: ${where} lists parameter "${repeated}" twice`);

  const schema = new RigSchema(parameterNames);
  if (!Array.isArray(entry.keyPoses)) throw new Error(`Manifest: ${where}.keyPoses must be an array`);
  entry.keyPoses.forEach((pose, index) => {
    const at = `${where}.keyPoses[${index}]`;
    expectObject(pose, at);
    expectString(pose.name, `${at}.name`);
    if (!classes.includes(pose.class)) {
      throw new Error(`Manifest: ${at}.class is ${JSON.stringify(pose.class)}, not one of ${classes.join(', ')}`);
    }
    schema.normalize(pose.rig, `Manifest: ${at}.rig`);
  });

  expectObject(entry.view, `${where}.view`);
  const { target, distance, fov } = entry.view;
  if (!Array.isArray(target) || target.length !== 3 || !target.every(Number.isFinite)) {
    throw new Error(`Manifest: ${where}.view.target must be three numbers`);
  }
  if (!(Number.isFinite(distance) && distance > 0)) {
    throw new Error(`Manifest: ${where}.view.distance must be a positive number`);
  }
  if (!(Number.isFinite(fov) && fov > 0 && fov < 180)) {
    throw new Error(`Manifest: ${where}.view.fov must be degrees between 0 and 180`);
  }
}

function validateNetwork(entry, where) {
  expectObject(entry, where);
  expectString(entry.name, `${where}.name`);
  where = `network "${entry.name}"`;
  // An entry without a file is calibration data that a method reads (the geometric baseline's).
  if (entry.file === undefined) return;
  expectString(entry.file, `${where}.file`);
  for (const key of ['inputs', 'outputs']) {
    if (!Array.isArray(entry[key]) || entry[key].length === 0) {
      throw new Error(`Manifest: ${where}.${key} must be a non-empty array`);
    }
    entry[key].forEach((tensor, index) => {
      const at = `${where}.${key}[${index}]`;
      expectObject(tensor, at);
      expectString(tensor.name, `${at}.name`);
      if (!Array.isArray(tensor.shape) || !tensor.shape.every(isDimension)) {
        throw new Error(`Manifest: ${at}.shape must be an array of positive integers and dimension names`);
      }
    });
  }
}

/** A tensor dimension: a size, or the name of a free one ("batch"). */
function isDimension(size) {
  return (Number.isInteger(size) && size > 0) || (typeof size === 'string' && size !== '');
}

function expectObject(value, where) {
  if (value === null || typeof value !== 'object' || Array.isArray(value)) {
    throw new Error(`Manifest: ${where} must be an object`);
  }
}

function expectString(value, where) {
  if (typeof value !== 'string' || value === '') throw new Error(`Manifest: ${where} must be a non-empty string`);
}

function expectStringList(value, where) {
  if (!Array.isArray(value) || value.length === 0 || !value.every((item) => typeof item === 'string' && item)) {
    throw new Error(`Manifest: ${where} must be a non-empty array of strings`);
  }
}
