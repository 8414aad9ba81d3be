// The page's networks on onnxruntime-web's WebAssembly, as the page's worker runs them (one thread, SIMD),
// here under Node with nothing else running: each network's milliseconds a run (batch 1, random input), and
// with `--ops` where they go, by operator type (onnxruntime's own profile of the same runs). Beside
// `benchmarks/transfer_latency.py` and `benchmarks/face_pipeline.py` (native onnxruntime), it says how much
// of the page's time per frame is the networks themselves, with no renders, messages or pixels around them.
//
//     node benchmarks/wasm_networks.mjs [--runs 30] [--ops]
import { execFile } from 'node:child_process';
import { readFileSync } from 'node:fs';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { parseArgs, promisify } from 'node:util';
import * as ort from 'onnxruntime-web';

import { ROOT } from '../tests/e2e/harness.mjs';

/** The manifest's networks the page runs: the face pipeline's two, the transfer network, the SCNN. */
const PAGE_NETWORKS = ['face-detector', 'face-landmarker', 'transfer', 'scnn'];
const WARM_UP_MS = 1500;

const { values } = parseArgs({
  options: {
    runs: { type: 'string', default: '30' },
    ops: { type: 'boolean', default: false },
    // Internal: profile one network's runs, the profile on stdout (WebAssembly writes it there itself, so
    // the parent runs this in a process of its own to read it).
    'profile-of': { type: 'string' },
  },
});
const runs = Number(values.runs);
if (!Number.isInteger(runs) || runs < 1) throw new Error(`wasm_networks: --runs must be a whole number above 0, not ${values.runs}`);

ort.env.wasm.numThreads = 1;
const quantile = (list, q) => [...list].sort((a, b) => a - b)[Math.min(list.length - 1, Math.floor(list.length * q))];

/** Random input of each of the session's inputs, symbolic dimensions 1; an `expressiveness` of 1. */
function randomFeeds(session) {
  return Object.fromEntries(session.inputMetadata.map(({ name, shape }) => {
    const dims = shape.map((dim) => (typeof dim === 'number' ? dim : 1));
    const size = dims.reduce((product, dim) => product * dim, 1);
    const data = Float32Array.from({ length: size }, () => (name === 'expressiveness' ? 1 : Math.random()));
    return [name, new ort.Tensor('float32', data, dims)];
  }));
}

/** The milliseconds of `count` runs after the warm-up; with `profile`, onnxruntime's profile of them printed. */
async function timeRuns(bytes, count, profile) {
  const session = await ort.InferenceSession.create(bytes, { enableProfiling: profile });
  const feeds = randomFeeds(session);
  // Until the WebAssembly's optimizing compiler has caught up (V8 tiers a module up in the background).
  for (const began = performance.now(); performance.now() - began < WARM_UP_MS;) await session.run(feeds);
  const times = [];
  for (let i = 0; i < count; i += 1) {
    const began = performance.now();
    await session.run(feeds);
    times.push(performance.now() - began);
  }
  if (profile) await session.endProfiling(); // printed to stdout by onnxruntime's WebAssembly
  await session.release();
  return times;
}

/** Microseconds by operator type over `runs` profiled runs of a network (in a child process, see above). */
async function byOperator(file) {
  const { stdout } = await promisify(execFile)(process.execPath, [fileURLToPath(import.meta.url), '--profile-of', file,
    '--runs', String(runs)], { maxBuffer: 256 * 1024 * 1024 });
  const events = JSON.parse(stdout.slice(stdout.indexOf('['), stdout.lastIndexOf(']') + 1));
  const totals = new Map();
  for (const { cat, name, dur, args } of events) {
    if (cat === 'Node' && name.endsWith('_kernel_time')) totals.set(args.op_name, (totals.get(args.op_name) ?? 0) + dur);
  }
  return totals;
}

if (values['profile-of']) {
  await timeRuns(readFileSync(join(ROOT, 'models', values['profile-of'])), runs, true);
} else {
  const manifest = JSON.parse(readFileSync(join(ROOT, 'models/manifest.json'), 'utf8'));
  console.log(`onnxruntime-web ${ort.env.versions.web} WebAssembly, one thread, Node ${process.version}; ${runs} runs each`);
  for (const name of PAGE_NETWORKS) {
    const entry = manifest.networks.find((network) => network.name === name);
    if (!entry?.file) throw new Error(`wasm_networks: the manifest has no file for the ${name} network`);
    const times = await timeRuns(readFileSync(join(ROOT, 'models', entry.file)), runs, false);
    console.log(`  ${name.padEnd(16)} ${quantile(times, 0.5).toFixed(2).padStart(7)} ms median, `
      + `${quantile(times, 0.95).toFixed(2).padStart(7)} p95  (${entry.file})`);
    if (values.ops) {
      const totals = await byOperator(entry.file);
      const all = [...totals.values()].reduce((sum, us) => sum + us, 0);
      const top = [...totals].sort((a, b) => b[1] - a[1]).slice(0, 4);
      console.log(`    by operator (profiled): ${top.map(([op, us]) => `${op} ${((100 * us) / all).toFixed(0)}%`).join(', ')}`);
    }
  }
}
