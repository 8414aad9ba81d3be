import validateShape from 'virtual:exprgen-manifest-validator';
import { RigSchema } from './stage/RigSchema.js';

// The validator of the schema that Python's writers and the server check too, compiled when the app is built
// (web/build/manifestValidatorPlugin.js).

/**
 * `models/manifest.json`: the one description of the models that clients read (docs/character-format.md):
 * the characters, and the networks the exports add. Loading validates it against
 * `core/exprgen_core/manifest.schema.json`, and then what a schema cannot say (classes and characters present,
 * key poses of known classes and parameters, no name twice), so a broken manifest fails here with a message
 * naming the bad entry instead of somewhere later with an undefined.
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
    if (!validateShape(json)) {
      const [error] = validateShape.errors;
      throw new Error(`Manifest: ${schemaPath(error.instancePath)}: ${error.message} (manifest.schema.json)`);
    }
    if (!Array.isArray(json.classes)) throw new Error('Manifest: the manifest lists no classes');

    /**
     * Absolute URL of the manifest; null when it came without one.
     *
     * @type {string|null}
     */
    this.url = url;

    /**
     * The manifest's format version.
     *
     * @type {number}
     */
    this.version = json.version;

    /**
     * The expression classes, in their canonical order.
     *
     * @type {string[]}
     */
    this.classes = [...json.classes];

    if (!json.characters?.length) throw new Error('Manifest: the manifest lists no characters');
    json.characters.forEach((entry) => validateCharacter(entry, this.classes));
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
   * The manifest as JSON again, for `new Manifest(json, url)` elsewhere (a worker: no second fetch).
   *
   * @returns {{version: number, classes: string[], characters: Object[], networks: Object[]}}
   */
  toJSON() {
    const { version, classes, characters, networks } = this;
    return { version, classes, characters, networks };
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
   * The primary character's entry (the one whose rig the others are made from), or undefined if none is.
   *
   * @type {Object|undefined}
   */
  get primary() {
    return this.characters.find((entry) => entry.role === 'primary');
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

/** `/characters/0/view/fov` as `characters[0].view.fov`; the root as `the manifest`. */
function schemaPath(pointer) {
  if (pointer === '') return 'the manifest';
  return pointer.slice(1).split('/').map((part) => part.replaceAll('~1', '/').replaceAll('~0', '~'))
    .map((part, index) => (/^\d+$/.test(part) ? `[${part}]` : `${index ? '.' : ''}${part}`)).join('');
}

function validateCharacter(entry, classes) {
  const where = `character "${entry.name}"`;
  const parameterNames = entry.parameters.map((parameter) => parameter.name);
  const repeated = parameterNames.find((name, index) => parameterNames.indexOf(name) !== index);
  if (repeated !== undefined) throw new Error(`Manifest: ${where} lists parameter "${repeated}" twice`);

  const rigs = new RigSchema(parameterNames);
  entry.keyPoses.forEach((pose, index) => {
    const at = `${where}.keyPoses[${index}]`;
    if (!classes.includes(pose.class)) {
      throw new Error(`Manifest: ${at}.class is ${JSON.stringify(pose.class)}, not one of ${classes.join(', ')}`);
    }
    rigs.normalize(pose.rig, `Manifest: ${at}.rig`);
  });
}
