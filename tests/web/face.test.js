// The browser's face pipeline (web/src/face/) against Python's (training/exprgen/face/) on the same photos:
// tests/python/face_reference.py makes the photos, decodes them and writes its results; this runs the JS
// pipeline on the very same RGBA pixels under Node (onnxruntime-web, WASM backend) and compares.
import { spawnSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';

import * as ort from 'onnxruntime-web';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';

import { equalizeHistogram, similarityMatrix } from '../../web/src/face/align.js';
import { tileMatrices } from '../../web/src/face/BlazeFace.js';
import { FacePipeline } from '../../web/src/face/FacePipeline.js';
import { FaceTracker } from '../../web/src/face/FaceTracker.js';
import { compositeOverBlack, warpAffine } from '../../web/src/face/warp.js';

const ROOT = fileURLToPath(new URL('../..', import.meta.url));
const MODELS = join(ROOT, 'models');
// The networks' own output units: detector regressors are letterbox pixels (128 per image side), landmarks
// are crop pixels (192 per region side). Parity means the outputs agree within 1e-3 of those units.
const OUTPUT_TOLERANCE = 1e-3;

ort.env.wasm.numThreads = 1;

let scratch;
let cases;

beforeAll(() => {
  scratch = mkdtempSync(join(tmpdir(), 'exprgen-face-'));
  const python = join(ROOT, '.venv', 'bin', 'python');
  const result = spawnSync(python, [join(ROOT, 'tests', 'python', 'face_reference.py'), scratch], {
    cwd: ROOT, encoding: 'utf8', timeout: 120_000,
  });
  if (result.error || result.status !== 0) {
    throw new Error(`face_reference.py failed (${result.error?.message ?? `exit ${result.status}`}): ${result.stderr}`);
  }
  cases = JSON.parse(readFileSync(join(scratch, 'cases.json'), 'utf8'));
}, 120_000);

afterAll(() => {
  if (scratch) rmSync(scratch, { recursive: true, force: true });
});

function pixelsOf(testCase) {
  const data = new Uint8ClampedArray(readFileSync(join(scratch, testCase.pixels)));
  return { data, width: testCase.width, height: testCase.height };
}

async function runJs(testCase, options = {}) {
  const pipeline = await FacePipeline.create({
    ...testCase.options,
    ...options,
    detectorModel: join(MODELS, 'face_detection_short_range.onnx'),
    landmarkModel: join(MODELS, 'face_landmark.onnx'),
  });
  try {
    return await pipeline.detect(pixelsOf(testCase));
  } finally {
    await pipeline.close();
  }
}

function maxDifference(a, b) {
  const flat = (value) => (Array.isArray(value) ? value.flat(Infinity) : Array.from(value));
  const [x, y] = [flat(a), flat(b)];
  expect(x.length).toBe(y.length);
  return x.reduce((worst, value, i) => Math.max(worst, Math.abs(value - y[i])), 0);
}

describe('FacePipeline (JS) against Python', () => {
  for (const name of ['two-faces-rgba', 'large-colour', 'small-face']) {
    it(`gives Python's detection, landmarks and crop for ${name}`, async () => {
      const testCase = cases.find((c) => c.name === name);
      const expected = testCase.expected;
      expect(expected, 'Python found a face').not.toBeNull();
      const face = await runJs(testCase);
      expect(face).not.toBeNull();

      // Photo pixels per network input pixel: the whole-photo letterbox's, or a tile's for the small face.
      const inputPixel = name === 'small-face'
        ? tileMatrices(testCase.width, testCase.height)[0][0][0]
        : Math.max(testCase.width, testCase.height) / 128;
      expect(face.count).toBe(expected.count);
      expect(Math.abs(face.score - expected.score)).toBeLessThan(OUTPUT_TOLERANCE);
      expect(maxDifference(face.box, expected.box)).toBeLessThan(OUTPUT_TOLERANCE * inputPixel);
      expect(maxDifference(face.keypoints, expected.keypoints)).toBeLessThan(OUTPUT_TOLERANCE * inputPixel);

      const roiPixel = 1.5 * Math.max(expected.box[2] - expected.box[0], expected.box[3] - expected.box[1]) / 192;
      expect(maxDifference(face.landmarks, expected.landmarks)).toBeLessThan(OUTPUT_TOLERANCE * roiPixel);

      // The crop: the same place in the photo (its corners within a hundredth of a pixel) and the same
      // pixels within one level.
      const size = expected.crop.width;
      const corner = (m, u, v) => [m[0][0] * u + m[0][1] * v + m[0][2], m[1][0] * u + m[1][1] * v + m[1][2]];
      for (const [u, v] of [[0, 0], [size, 0], [0, size], [size, size]]) {
        expect(maxDifference(corner(face.cropMatrix, u, v), corner(expected.cropMatrix, u, v))).toBeLessThan(0.01);
      }
      expect(face.crop.channels).toBe(expected.crop.channels);
      expect(maxDifference(face.crop.data, expected.crop.data)).toBeLessThanOrEqual(1);
    }, 60_000);
  }

  it('finds a small face in the zoomed tiles and only there', async () => {
    const testCase = cases.find((c) => c.name === 'small-face');
    expect(await runJs(testCase, { tiles: false })).toBeNull();
    const face = await runJs(testCase);
    const side = testCase.pasted[2] - testCase.pasted[0];
    expect(face.count).toBe(1);
    expect(maxDifference(face.box, testCase.pasted)).toBeLessThan(0.15 * side);
  }, 60_000);

  it('tracks a video\'s face from frame to frame: the detector on the first, the face mesh alone after', async () => {
    const testCase = cases.find((c) => c.name === 'large-colour');
    const pipeline = await FacePipeline.create({
      ...testCase.options,
      landmarks: true,
      detectorModel: join(MODELS, 'face_detection_short_range.onnx'),
      landmarkModel: join(MODELS, 'face_landmark.onnx'),
    });
    try {
      const tracker = new FaceTracker();
      const detected = await pipeline.detectForVideo(pixelsOf(testCase), tracker);
      expect(detected.tracked).toBe(false);
      expect(Object.keys(detected.timings).sort()).toEqual(['align', 'decode', 'detect', 'landmarks']);
      expect(maxDifference(detected.box, testCase.expected.box)).toBeLessThan(0.1);
      // The same frame again, tracked: the detector's box and crop, as near as the face mesh reads it twice.
      const tracked = await pipeline.detectForVideo(pixelsOf(testCase), tracker);
      expect(tracked.tracked).toBe(true);
      expect(tracked.timings.detect).toBeUndefined();
      expect(maxDifference(tracked.box, detected.box)).toBeLessThan(1);
      expect(maxDifference(tracked.crop.data, detected.crop.data)).toBeLessThanOrEqual(8);
      // No face: the track ends, and the next frame with one runs the detector again.
      const blank = { data: new Uint8ClampedArray(testCase.width * testCase.height * 4), width: testCase.width, height: testCase.height };
      expect(await pipeline.detectForVideo(blank, tracker)).toBeNull();
      expect((await pipeline.detectForVideo(pixelsOf(testCase), tracker)).tracked).toBe(false);
    } finally {
      await pipeline.close();
    }
  }, 60_000);

  it('finds no face where Python finds none', async () => {
    const testCase = cases.find((c) => c.name === 'no-face');
    expect(testCase.expected).toBeNull();
    expect(await runJs(testCase)).toBeNull();
  }, 60_000);
});

describe('face pipeline pieces', () => {
  it('recovers a known similarity transform', () => {
    const angle = 0.3;
    const [scale, tx, ty] = [2.5, 40, -7];
    const source = [[10, 20], [30, 22], [21, 45]];
    const target = source.map(([x, y]) => [
      scale * (Math.cos(angle) * x - Math.sin(angle) * y) + tx,
      scale * (Math.sin(angle) * x + Math.cos(angle) * y) + ty,
    ]);
    const m = similarityMatrix(source, target);
    expect(maxDifference(m, [
      [scale * Math.cos(angle), -scale * Math.sin(angle), tx],
      [scale * Math.sin(angle), scale * Math.cos(angle), ty],
    ])).toBeLessThan(1e-9);
  });

  it('composites over black and averages blocks when it shrinks', () => {
    // 4x2 RGBA: left half white opaque, right half white at alpha 51 (composites to 51).
    const rgba = new Uint8ClampedArray(4 * 2 * 4).fill(255);
    for (const pixel of [2, 3, 6, 7]) rgba[pixel * 4 + 3] = 51;
    const rgb = compositeOverBlack({ data: rgba, width: 4, height: 2 });
    expect(Array.from(rgb.data.subarray(0, 12))).toEqual([255, 255, 255, 255, 255, 255, 51, 51, 51, 51, 51, 51]);
    // Shrinking by 2: each output pixel is the mean of a 2x2 block, exactly.
    const out = warpAffine(rgb, [[2, 0, 0], [0, 2, 0]], 2, 1);
    expect(Array.from(out)).toEqual([255, 255, 255, 51, 51, 51]);
  });

  it('equalizes like Pillow on a known histogram', () => {
    // 300 pixels each at levels 0, 10 and 20: Pillow's ImageOps.equalize maps them to 0, 150 and 255.
    const data = new Uint8Array(900).map((_, i) => 10 * Math.floor(i / 300));
    const equalized = equalizeHistogram({ data, width: 30, height: 30, channels: 1 }).data;
    expect([equalized[0], equalized[300], equalized[600]]).toEqual([0, 150, 255]);
  });
});
