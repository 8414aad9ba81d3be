import { readFileSync } from 'node:fs';
import { afterEach, describe, expect, it, vi } from 'vitest';
import { Manifest } from '../../web/src/Manifest.js';

const URL_BASE = 'http://exprgen.test/models/manifest.json';
const committed = JSON.parse(readFileSync(new URL('../../models/manifest.json', import.meta.url), 'utf8'));

function manifestJson() {
  return {
    version: 1,
    classes: ['joy', 'sadness'],
    characters: [
      {
        name: 'tiny',
        title: 'Tiny',
        file: 'characters/tiny.glb',
        role: 'primary',
        parameters: [
          { name: 'smile', region: 'mouth' },
          { name: 'frown', region: 'mouth' },
        ],
        keyPoses: [{ name: 'joy-1', class: 'joy', intensity: 0.5, rig: { smile: 0.5 } }],
        view: { target: [0, 0, 0], distance: 5, fov: 30 },
      },
    ],
    networks: [
      {
        name: 'reader',
        file: 'reader.onnx',
        inputs: [{ name: 'input', shape: ['batch', 1, 48, 48] }],
        outputs: [{ name: 'logits', shape: ['batch', 2] }],
      },
      { name: 'calibration', features: ['mouthOpen'] },
    ],
  };
}

function broken(change) {
  const json = manifestJson();
  change(json, json.characters[0], json.networks[0]);
  return () => new Manifest(json, URL_BASE);
}

describe('Manifest', () => {
  afterEach(() => vi.unstubAllGlobals());

  it('accepts the committed models/manifest.json', () => {
    const manifest = new Manifest(committed, URL_BASE);
    expect(manifest.names).toEqual(committed.characters.map((entry) => entry.name));
    expect(manifest.primary).toBe(manifest.characters.find((entry) => entry.role === 'primary'));
    expect(manifest.primary.name).toBe('mira');
    expect(manifest.classes).toEqual(['anger', 'disgust', 'fear', 'joy', 'neutral', 'sadness', 'surprise']);
    expect(manifest.networks.map((entry) => entry.name)).toEqual(committed.networks.map((entry) => entry.name));
  });

  it('finds characters and resolves their files against its own URL', () => {
    const manifest = new Manifest(manifestJson(), URL_BASE);
    expect(manifest.character('tiny').title).toBe('Tiny');
    expect(manifest.fileUrl(manifest.character('tiny'))).toBe('http://exprgen.test/models/characters/tiny.glb');
  });

  it('finds networks and resolves their files against its own URL', () => {
    const manifest = new Manifest(manifestJson(), URL_BASE);
    expect(manifest.networks.map((entry) => entry.name)).toEqual(['reader', 'calibration']);
    expect(manifest.fileUrl(manifest.network('reader'))).toBe('http://exprgen.test/models/reader.onnx');
    expect(manifest.network('calibration').features).toEqual(['mouthOpen']);
  });

  it('names the networks it has when asked for another', () => {
    const manifest = new Manifest(manifestJson(), URL_BASE);
    expect(() => manifest.network('transfer')).toThrow(
      'Manifest: no network "transfer" in the manifest; it lists reader, calibration',
    );
    const json = manifestJson();
    delete json.networks;
    const bare = new Manifest(json, URL_BASE);
    expect(bare.networks).toEqual([]);
    expect(() => bare.network('transfer')).toThrow('Manifest: no network "transfer" in the manifest; it lists none');
  });

  it('cannot resolve files without its own URL', () => {
    const manifest = new Manifest(manifestJson(), null);
    expect(manifest.network('reader').file).toBe('reader.onnx');
    expect(() => manifest.fileUrl(manifest.network('reader'))).toThrow(
      'Manifest: cannot resolve reader.onnx: the manifest has no URL; give the constructor one or use Manifest.load()',
    );
  });

  it('names the known characters when asked for an unknown one', () => {
    const manifest = new Manifest(manifestJson(), URL_BASE);
    expect(() => manifest.character('nobody')).toThrow('Manifest: unknown character "nobody"; known characters: tiny');
  });

  it.each([
    ['not an object', () => new Manifest([], URL_BASE), 'Manifest: the manifest: must be object (manifest.schema.json)'],
    ['another version', broken((json) => (json.version = 2)), 'Manifest: version: must be equal to constant (manifest.schema.json)'],
    ['no classes', broken((json) => delete json.classes), 'Manifest: the manifest lists no classes'],
    ['no characters', broken((json) => (json.characters = [])), 'Manifest: the manifest lists no characters'],
    ['a nameless character', broken((_, entry) => delete entry.name), "Manifest: characters[0]: must have required property 'name' (manifest.schema.json)"],
    ['no file', broken((_, entry) => (entry.file = '')), 'Manifest: characters[0].file: must NOT have fewer than 1 characters (manifest.schema.json)'],
    ['a character twice', broken((json, entry) => json.characters.push(entry)), 'Manifest: character "tiny" is listed twice'],
    ['no parameters', broken((_, entry) => (entry.parameters = [])), 'Manifest: characters[0].parameters: must NOT have fewer than 1 items (manifest.schema.json)'],
    [
      'a parameter twice',
      broken((_, entry) => entry.parameters.push({ name: 'smile', region: 'mouth' })),
      'Manifest: character "tiny" lists parameter "smile" twice',
    ],
    [
      'a parameter without region',
      broken((_, entry) => delete entry.parameters[1].region),
      "Manifest: characters[0].parameters[1]: must have required property 'region' (manifest.schema.json)",
    ],
    [
      'a key pose of an unknown class',
      broken((_, entry) => (entry.keyPoses[0].class = 'glee')),
      'Manifest: character "tiny".keyPoses[0].class is "glee", not one of joy, sadness',
    ],
    [
      'a key pose with an unknown parameter',
      broken((_, entry) => (entry.keyPoses[0].rig = { grin: 1 })),
      'Manifest: character "tiny".keyPoses[0].rig: unknown parameter "grin"; known parameters: smile, frown',
    ],
    [
      'a key pose outside [0, 1]',
      broken((_, entry) => (entry.keyPoses[0].rig = { smile: 3 })),
      'Manifest: characters[0].keyPoses[0].rig.smile: must be <= 1 (manifest.schema.json)',
    ],
    ['a view without target', broken((_, entry) => (entry.view.target = [0, 0])), 'Manifest: characters[0].view.target: must NOT have fewer than 3 items (manifest.schema.json)'],
    ['a view at distance 0', broken((_, entry) => (entry.view.distance = 0)), 'Manifest: characters[0].view.distance: must be > 0 (manifest.schema.json)'],
    ['a view with fov 180', broken((_, entry) => (entry.view.fov = 180)), 'Manifest: characters[0].view.fov: must be < 180 (manifest.schema.json)'],
    ['networks that are no array', broken((json) => (json.networks = {})), 'Manifest: networks: must be array (manifest.schema.json)'],
    [
      'a nameless network',
      broken((_, __, network) => delete network.name),
      "Manifest: networks[0]: must have required property 'name' (manifest.schema.json)",
    ],
    [
      'a network twice',
      broken((json, _, network) => json.networks.push(network)),
      'Manifest: network "reader" is listed twice',
    ],
    [
      'an empty file name',
      broken((_, __, network) => (network.file = '')),
      'Manifest: networks[0].file: must NOT have fewer than 1 characters (manifest.schema.json)',
    ],
    [
      'a network file without inputs',
      broken((_, __, network) => delete network.inputs),
      "Manifest: networks[0]: must have required property 'inputs' (manifest.schema.json)",
    ],
    [
      'a nameless output',
      broken((_, __, network) => delete network.outputs[0].name),
      "Manifest: networks[0].outputs[0]: must have required property 'name' (manifest.schema.json)",
    ],
    [
      'a dimension of 0',
      broken((_, __, network) => (network.inputs[0].shape = ['batch', 0, 48, 48])),
      'Manifest: networks[0].inputs[0].shape[1]: must be >= 1 (manifest.schema.json)',
    ],
  ])('refuses a manifest with %s', (_, make, message) => {
    expect(make).toThrow(message);
  });

  it('load() fetches and validates', async () => {
    vi.stubGlobal('fetch', vi.fn(async () => new Response(JSON.stringify(manifestJson()), { status: 200 })));
    const manifest = await Manifest.load(URL_BASE);
    expect(fetch).toHaveBeenCalledWith(URL_BASE);
    expect(manifest.names).toEqual(['tiny']);
  });

  it('load() says when the server answers with an error', async () => {
    vi.stubGlobal('fetch', vi.fn(async () => new Response('missing', { status: 404, statusText: 'Not Found' })));
    await expect(Manifest.load(URL_BASE)).rejects.toThrow(`Manifest: could not fetch ${URL_BASE}: HTTP 404 Not Found`);
  });

  it('load() says when the answer is not JSON', async () => {
    vi.stubGlobal('fetch', vi.fn(async () => new Response('<html>', { status: 200 })));
    await expect(Manifest.load(URL_BASE)).rejects.toThrow(`Manifest: ${URL_BASE} is not valid JSON`);
  });

  it('load() says when the network fails', async () => {
    vi.stubGlobal('fetch', vi.fn(async () => Promise.reject(new TypeError('fetch failed'))));
    await expect(Manifest.load(URL_BASE)).rejects.toThrow(`Manifest: could not fetch ${URL_BASE}: fetch failed`);
  });
});
