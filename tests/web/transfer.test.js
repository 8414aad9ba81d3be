// The browser's expression transfer (web/src/transfer/) against Python's (training/exprgen/transfer/runtime.py)
// on the same crops: tests/python/transfer_reference.py picks the crops and writes their bytes and its
// results; this runs ExpressionTransfer on the very same bytes under Node (onnxruntime-web, WASM backend).
import { spawnSync } from 'node:child_process';
import { copyFileSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';

import * as ort from 'onnxruntime-web';
import { afterAll, beforeAll, describe, expect, it, vi } from 'vitest';

import { Manifest } from '../../web/src/Manifest.js';
import { FEATURES, geometricFeatures } from '../../web/src/face/geometry.js';
import { ExpressionTransfer } from '../../web/src/transfer/ExpressionTransfer.js';
import { PhotoTransfer } from '../../web/src/transfer/PhotoTransfer.js';

const ROOT = fileURLToPath(new URL('../..', import.meta.url));
// The models both languages run: the committed ones (`exprgen train all` exports them).
const MODELS = join(ROOT, 'models');
// Probabilities and rig values are in [0, 1]; the two runtimes may differ in float32 rounding only.
const TOLERANCE = 1e-4;
// Geometric features are ratios of float64 distances in both languages.
const GEOMETRY_TOLERANCE = 1e-9;

ort.env.wasm.numThreads = 1;

let scratch;
let cases;
let manifestJson;
let transfer;

function models() {
  return { transferModel: join(MODELS, 'transfer.onnx'), scnnModel: join(MODELS, 'scnn.onnx') };
}

beforeAll(async () => {
  scratch = mkdtempSync(join(tmpdir(), 'exprgen-transfer-'));
  const python = join(ROOT, '.venv', 'bin', 'python');
  const script = join(ROOT, 'tests', 'python', 'transfer_reference.py');
  const result = spawnSync(python, [script, scratch, MODELS], { cwd: ROOT, encoding: 'utf8', timeout: 120_000 });
  if (result.error || result.status !== 0) {
    throw new Error(
      `transfer_reference.py failed (${result.error?.message ?? `exit ${result.status}`}): ${result.stderr}`,
    );
  }
  cases = JSON.parse(readFileSync(join(scratch, 'cases.json'), 'utf8'));
  manifestJson = JSON.parse(readFileSync(join(MODELS, 'manifest.json'), 'utf8'));
  transfer = await ExpressionTransfer.create({ manifest: manifestJson, ...models() });
}, 120_000);

afterAll(async () => {
  await transfer?.close();
  if (scratch) rmSync(scratch, { recursive: true, force: true });
});

function cropOf(testCase) {
  const data = new Uint8Array(readFileSync(join(scratch, testCase.crop)));
  return { data, width: testCase.width, height: testCase.height, channels: 1 };
}

/** The largest difference between two objects of numbers with the same keys in the same order. */
function maxDifference(actual, expected) {
  expect(Object.keys(actual)).toEqual(Object.keys(expected));
  return Object.keys(expected).reduce((worst, key) => Math.max(worst, Math.abs(actual[key] - expected[key])), 0);
}

describe('ExpressionTransfer (JS) against Python', () => {
  it('reads crops from the data sets and the face pipeline', () => {
    expect(cases.map((testCase) => testCase.name)).toContain('photo-crop');
    expect(cases.length).toBeGreaterThanOrEqual(3);
  });

  it("measures Python's geometric features from the same landmarks", () => {
    const { landmarks } = manifestJson.networks.find((entry) => entry.name === 'transfer').inputs[1];
    for (const testCase of cases) {
      const points = Object.fromEntries(Object.entries(landmarks).map(([name, index]) => [name,
        testCase.landmarks[index]]));
      const features = geometricFeatures(points);
      expect(features).toHaveLength(FEATURES.length);
      features.forEach((value, k) => {
        const difference = Math.abs(value - testCase.geometry[k]);
        expect(difference, `${testCase.name} ${FEATURES[k]}`).toBeLessThan(GEOMETRY_TOLERANCE);
      });
    }
  });

  it("gives Python's expression probabilities and every rig value", async () => {
    for (const testCase of cases) {
      const { expression, rigs } = await transfer.transfer(cropOf(testCase), testCase.landmarks);
      expect(maxDifference(expression, testCase.transfer.expression), testCase.name).toBeLessThan(TOLERANCE);
      expect(Object.keys(rigs)).toEqual(Object.keys(testCase.transfer.rigs));
      for (const [character, rig] of Object.entries(testCase.transfer.rigs)) {
        expect(maxDifference(rigs[character], rig), `${testCase.name} ${character}`).toBeLessThan(TOLERANCE);
      }
    }
  }, 60_000);

  it("gives Python's rigs at another expressiveness, stronger than at the trained one", async () => {
    expect(transfer.expressivenessRange).toEqual([0, 2]);
    for (const testCase of cases) {
      const { rigs } = await transfer.transfer(cropOf(testCase), testCase.landmarks, { expressiveness: 1.5 });
      for (const [character, rig] of Object.entries(testCase.bolder)) {
        expect(maxDifference(rigs[character], rig), `${testCase.name} ${character}`).toBeLessThan(TOLERANCE);
      }
      const primary = manifestJson.characters[0].name;
      const strength = (rig) => Object.values(rig).reduce((sum, value) => sum + value, 0);
      expect(strength(rigs[primary])).toBeGreaterThan(strength(testCase.transfer.rigs[primary]));
    }
  }, 60_000);

  it("gives Python's SCNN probabilities, read against the primary's rest crop", async () => {
    for (const testCase of cases) {
      const { expression } = await transfer.perceive(cropOf(testCase), manifestJson.characters[0].name);
      expect(maxDifference(expression, testCase.perceive.expression), testCase.name).toBeLessThan(TOLERANCE);
      const total = Object.values(expression).reduce((sum, p) => sum + p, 0);
      expect(Math.abs(total - 1)).toBeLessThan(1e-9);
    }
  }, 60_000);

  it('reads a crop against a rest crop given as pixels as against the same character named', async () => {
    const scnn = manifestJson.networks.find((entry) => entry.name === 'scnn');
    const name = Object.keys(scnn.restCrops).at(-1);
    const data = Uint8Array.from(Buffer.from(scnn.restCrops[name], 'base64'));
    const named = await transfer.perceive(cropOf(cases[0]), name);
    const given = await transfer.perceive(cropOf(cases[0]), { data, width: 48, height: 48, channels: 1 });
    expect(maxDifference(given.expression, named.expression)).toBe(0);
    // Another character's rest pose is another reading: the rest crop is used, not ignored.
    const other = await transfer.perceive(cropOf(cases[0]), Object.keys(scnn.restCrops)[0]);
    expect(maxDifference(other.expression, named.expression)).toBeGreaterThan(1e-3);
  }, 60_000);

  it('keys every rig by its character\'s parameters, in the manifest\'s order', async () => {
    const manifest = new Manifest(manifestJson, null);
    const { rigs } = await transfer.transfer(cropOf(cases[0]), cases[0].landmarks);
    expect(Object.keys(rigs)).toEqual(transfer.characters);
    for (const character of transfer.characters) {
      const names = manifest.character(character).parameters.map((parameter) => parameter.name);
      expect(Object.keys(rigs[character])).toEqual(names);
    }
  });
});

describe('ExpressionTransfer loads the SCNN at the first readout', () => {
  it('once for readouts asked for together, and not at create()', async () => {
    const create = vi.spyOn(ort.InferenceSession, 'create');
    try {
      const lazy = await ExpressionTransfer.create({ manifest: manifestJson, ...models() });
      expect(create.mock.calls.map(([model]) => model)).toEqual([models().transferModel]);
      const readings = await Promise.all([lazy.perceive(cropOf(cases[0]), 'mira'), lazy.perceive(cropOf(cases[1]), 'mira')]);
      expect(maxDifference(readings[0].expression, cases[0].perceive.expression)).toBeLessThan(TOLERANCE);
      await lazy.perceive(cropOf(cases[0]), 'mira');
      expect(create.mock.calls.map(([model]) => model)).toEqual([models().transferModel, models().scnnModel]);
      await lazy.close();
    } finally {
      create.mockRestore();
    }
  }, 60_000);

  it('saying it could not, and trying again at the next call', async () => {
    const scnnModel = join(scratch, 'scnn-later.onnx');
    const lazy = await ExpressionTransfer.create({ manifest: manifestJson, ...models(), scnnModel });
    // The rigs need no SCNN.
    await lazy.transfer(cropOf(cases[0]), cases[0].landmarks);
    await expect(lazy.perceive(cropOf(cases[0]), 'mira')).rejects.toThrow(
      'ExpressionTransfer: could not load the scnn network (perceive() tries again at its next call): ',
    );
    copyFileSync(models().scnnModel, scnnModel);
    const { expression } = await lazy.perceive(cropOf(cases[0]), 'mira');
    expect(maxDifference(expression, cases[0].perceive.expression)).toBeLessThan(TOLERANCE);
    await lazy.close();
  }, 60_000);

  it('and releases one still loading at close()', async () => {
    const lazy = await ExpressionTransfer.create({ manifest: manifestJson, ...models() });
    const reading = lazy.perceive(cropOf(cases[0]), 'mira');
    await lazy.close();
    await expect(reading).rejects.toThrow('ExpressionTransfer: perceive() after close()');
  }, 60_000);
});

describe('ExpressionTransfer refuses', () => {
  function withTransferEntry(change) {
    const json = structuredClone(manifestJson);
    change(json.networks.find((entry) => entry.name === 'transfer'), json);
    return json;
  }

  it('a manifest without the transfer network, naming the command that exports it', async () => {
    const json = structuredClone(manifestJson);
    json.networks = json.networks.filter((entry) => entry.name !== 'transfer');
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      'ExpressionTransfer: the manifest lists no transfer network; run `exprgen train all`',
    );
  });

  it('a rig output whose parameters are not its character\'s', async () => {
    let rig;
    const json = withTransferEntry((entry) => {
      rig = entry.outputs.find((output) => 'character' in output);
      rig.parameters = [...rig.parameters].reverse();
    });
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      `ExpressionTransfer: the transfer network's output "${rig.name}" does not list ${rig.character}'s `
      + "parameters in the manifest's order (the character changed after training); run `exprgen train all`",
    );
  });

  it('a rig output for a character the manifest does not list', async () => {
    const json = withTransferEntry((entry) => {
      entry.outputs.find((output) => 'character' in output).character = 'nobody';
    });
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      'ExpressionTransfer: the transfer network drives character "nobody", which the manifest does not list',
    );
  });

  it('an expression output that does not have one value per class', async () => {
    const json = withTransferEntry((entry) => {
      entry.outputs.find((output) => output.name === 'expression').shape = ['batch', 5];
    });
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      'ExpressionTransfer: the transfer network must have an output "expression" of (batch, 7), one per class',
    );
  });

  it('a transfer entry without its file', async () => {
    const json = withTransferEntry((entry) => delete entry.file);
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      "ExpressionTransfer: the manifest's transfer entry names no ONNX file; run `exprgen train all`",
    );
  });

  it('an ill-formed network entry, through the Manifest', async () => {
    const json = withTransferEntry((entry) => (entry.outputs[0].shape = 'batch, 7'));
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      'Manifest: networks[3].outputs[0].shape: must be array (manifest.schema.json)',
    );
  });

  it('a JSON manifest without the models (it has no URL to find them from)', async () => {
    await expect(ExpressionTransfer.create({ manifest: manifestJson })).rejects.toThrow(
      'ExpressionTransfer: transferModel is needed with a manifest given as JSON',
    );
  });

  it('an unknown option', async () => {
    await expect(ExpressionTransfer.create({ manifest: manifestJson, model: 'x.onnx' })).rejects.toThrow(
      'ExpressionTransfer: unknown option model',
    );
  });

  it('a geometry input of other features than the browser measures', async () => {
    const json = withTransferEntry((entry) => {
      entry.inputs[1].features = [...entry.inputs[1].features].reverse();
    });
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      'ExpressionTransfer: the transfer network\'s input "geometry" must be the geometric features '
      + `${FEATURES.join(', ')} (face/geometry.js)`,
    );
  });

  it('a transfer network without its expressiveness input', async () => {
    const json = withTransferEntry((entry) => entry.inputs.pop());
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      'ExpressionTransfer: the transfer network must have 3 inputs, the first of (batch, 1, size, size) gray crops',
    );
  });

  it('an expressiveness input without its range', async () => {
    const json = withTransferEntry((entry) => {
      delete entry.inputs[2].range;
    });
    await expect(ExpressionTransfer.create({ manifest: json, ...models() })).rejects.toThrow(
      'ExpressionTransfer: the transfer network\'s input "expressiveness" must be the expressiveness, (batch, 1) '
      + 'with a range around 1',
    );
  });

  it('an expressiveness out of range, naming the range', async () => {
    for (const value of [-0.5, 2.5, Number.NaN, '1']) {
      await expect(transfer.transfer(cropOf(cases[0]), cases[0].landmarks, { expressiveness: value }))
        .rejects.toThrow('ExpressionTransfer: expressiveness must be a number from 0 to 2 (1 is the trained strength)');
    }
  });

  it('a face without its face-mesh landmarks, naming the option that gives them', async () => {
    await expect(transfer.transfer(cropOf(cases[0]), null)).rejects.toThrow(
      "ExpressionTransfer: transfer() needs the face's face-mesh landmarks, 468 [x, y, z] points, as "
      + 'FacePipeline gives with its `landmarks` option; got null',
    );
    await expect(transfer.transfer(cropOf(cases[0]), cases[0].landmarks.slice(0, 100))).rejects.toThrow(
      'got 100 points',
    );
  });

  it('a crop of another size or colour', async () => {
    const rgb = { data: new Uint8Array(48 * 48 * 3), width: 48, height: 48, channels: 3 };
    await expect(transfer.transfer(rgb, cases[0].landmarks)).rejects.toThrow(
      'ExpressionTransfer: transfer() needs a 48x48 gray crop, as FacePipeline makes with its default cropSize '
      + 'and grayscale; got 48x48 with 3 channels',
    );
    const large = { data: new Uint8Array(64 * 64), width: 64, height: 64, channels: 1 };
    await expect(transfer.perceive(large, 'mira')).rejects.toThrow(
      'ExpressionTransfer: perceive() needs a 48x48 gray crop',
    );
    await expect(transfer.perceive(cropOf(cases[0]), large)).rejects.toThrow(
      'ExpressionTransfer: perceive() needs a 48x48 gray crop',
    );
  });

  it('a character without a rest crop', async () => {
    await expect(transfer.perceive(cropOf(cases[0]), 'nobody')).rejects.toThrow(
      'ExpressionTransfer: perceive() has no rest crop of "nobody"; known: mira, bruno, finn, bolt. Pass that '
      + "character's own rest-pose crop instead",
    );
  });

  it('to run after close()', async () => {
    const closing = await ExpressionTransfer.create({ manifest: manifestJson, ...models() });
    await closing.close();
    await expect(closing.transfer(cropOf(cases[0]), cases[0].landmarks)).rejects.toThrow(
      'ExpressionTransfer: transfer() after close()',
    );
    await expect(closing.perceive(cropOf(cases[0]), 'mira')).rejects.toThrow(
      'ExpressionTransfer: perceive() after close()',
    );
  });
});

describe('PhotoTransfer refuses', () => {
  it('options it does not know, and no manifest', async () => {
    await expect(PhotoTransfer.create({ manifest: new Manifest(manifestJson, null), crop: 48 })).rejects.toThrow(
      'PhotoTransfer: unknown option crop',
    );
    await expect(PhotoTransfer.create({})).rejects.toThrow('PhotoTransfer: give the loaded manifest (Manifest.load())');
  });
});
