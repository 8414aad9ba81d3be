// How RigSmoother's 1€ filters trade jitter for lag on the characters' rigs, on frames a camera would give
// (benchmarks/smoothing_frames.py: a face held still with sensor noise and a little shake, then a change of
// expression), read by the same face pipeline and transfer network as the viewer (onnxruntime-web under
// Node), at a steady frame rate. For each setting: the jitter, the mean frame-to-frame change of every rig
// value while the face holds still (what makes a character twitch), and the lag, the frames until the rigs
// have come 90% of the way to the new expression after the change.
//
//     node benchmarks/rig_smoothing.mjs [--frames 30] [--fps 10]
//
// Needs `npm start` or `npm test` to have installed everything, and ../shared/data.
import { spawnSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { parseArgs } from 'node:util';

import * as ort from 'onnxruntime-web';

import { FacePipeline } from '../web/src/face/FacePipeline.js';
import { RigSmoother } from '../web/src/face/RigSmoother.js';
import { ExpressionTransfer, mostLikely } from '../web/src/transfer/ExpressionTransfer.js';
import { PYTHON, ROOT } from '../tests/e2e/harness.mjs';

const { values } = parseArgs({ options: { frames: { type: 'string', default: '30' }, fps: { type: 'string', default: '10' } } });
const frames = Number(values.frames);
const fps = Number(values.fps);
ort.env.wasm.numThreads = 1;

const MODELS = join(ROOT, 'models');
const SETTINGS = [
  null,
  ...[0.5, 1, 2].flatMap((minCutoff) => [0, 1, 2, 5].map((beta) => ({ minCutoff, beta, derivativeCutoff: 1 }))),
];

const scratch = mkdtempSync(join(tmpdir(), 'exprgen-smoothing-'));
try {
  const made = spawnSync(PYTHON, [join(ROOT, 'benchmarks/smoothing_frames.py'), scratch, '--frames', String(frames)], { encoding: 'utf8' });
  if (made.status !== 0) throw new Error(`smoothing_frames.py failed: ${made.stderr}`);
  const listing = JSON.parse(readFileSync(join(scratch, 'frames.json'), 'utf8'));
  const manifest = JSON.parse(readFileSync(join(MODELS, 'manifest.json'), 'utf8'));
  const pipeline = await FacePipeline.create({
    detectorModel: join(MODELS, 'face_detection_short_range.onnx'),
    landmarkModel: join(MODELS, 'face_landmark.onnx'),
    landmarks: true,
  });
  const transfer = await ExpressionTransfer.create({
    manifest,
    transferModel: join(MODELS, 'transfer.onnx'),
    scnnModel: join(MODELS, 'scnn.onnx'),
  });
  const read = async (names) => {
    const readings = [];
    for (const name of names) {
      const data = new Uint8ClampedArray(readFileSync(join(scratch, name)));
      const face = await pipeline.detect({ data, width: listing.width, height: listing.height });
      if (face === null) throw new Error(`no face found in ${name}`);
      readings.push(await transfer.transfer(face.crop, face.landmarks));
    }
    return readings;
  };
  const still = await read(listing.still);
  const step = await read(listing.step);
  await Promise.all([pipeline.close(), transfer.close()]);

  const flatten = (rigs) => Object.values(rigs).flatMap((rig) => Object.values(rig));
  const smoothed = (readings, options) => {
    if (options === null) return readings.map(({ rigs }) => flatten(rigs));
    const smoother = new RigSmoother(options);
    return readings.map(({ rigs }, k) => flatten(smoother.smooth(rigs, k / fps)));
  };
  const jitter = (series) => {
    let sum = 0;
    let count = 0;
    for (let k = 1; k < series.length; k += 1) {
      series[k].forEach((value, i) => { sum += Math.abs(value - series[k - 1][i]); count += 1; });
    }
    return sum / count;
  };
  // The step's two expressions: the mean rigs of each half, unsmoothed.
  const mean = (series) => series[0].map((_, i) => series.reduce((total, frame) => total + frame[i], 0) / series.length);
  const raw = smoothed(step, null);
  const before = mean(raw.slice(0, frames));
  const after = mean(raw.slice(frames));
  const distance = (a, b) => a.reduce((total, value, i) => total + Math.abs(value - b[i]), 0);
  const lag = (series) => {
    const span = distance(before, after);
    const k = series.slice(frames).findIndex((frame) => distance(frame, after) <= 0.1 * span);
    return k === -1 ? `over ${frames}` : String(k + 1);
  };
  const expressions = (readings) => mostLikely(readings.reduce((total, { expression }) => Object.fromEntries(
    Object.entries(expression).map(([name, p]) => [name, (total[name] ?? 0) + p])), {}))[0];
  console.log(`${frames} frames still, then ${frames} after a change (${expressions(step.slice(0, frames))} to `
    + `${expressions(step.slice(frames))}), at ${fps} frames a second; the rig values of all ${Object.keys(manifest.characters).length} characters`);
  console.log('setting                               jitter (mean change a frame)   lag (frames to 90%)');
  for (const options of SETTINGS) {
    const name = options === null ? 'unsmoothed' : `minCutoff ${options.minCutoff} Hz, beta ${options.beta}`;
    const marker = options && options.minCutoff === RigSmoother.DEFAULTS.minCutoff && options.beta === RigSmoother.DEFAULTS.beta ? ' (default)' : '';
    console.log(`${(name + marker).padEnd(38)}${jitter(smoothed(still, options)).toFixed(4).padEnd(31)}${lag(smoothed(step, options))}`);
  }
} finally {
  rmSync(scratch, { recursive: true, force: true });
}
