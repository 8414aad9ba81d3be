// The peer model of the side-by-side expression benchmark: @vladmandic/face-api's expression network, run in
// headless Chromium as its users run it, on a list of images, its predictions written as JSON in ExprGen's
// classes. A "crop" is a face already cut out (48x48 gray or 112x112 colour): the expression network reads it
// whole, no detector (it resizes to its own 112x112). A "photo" goes through face-api's own pipeline, the
// tiny face detector with its default options and then the expression network on the face it finds; null
// when it finds none. face-api is a yardstick only: ExprGen is never trained on it, distilled from it or
// ensembled with it.
//
//     node benchmarks/face_api_expressions.mjs --images LIST.json --out PREDICTIONS.json [--backend webgl|cpu]
//
// LIST.json: {"classes": [7 of ExprGen's classes, in the order wanted], "items": [{"id", "path" (absolute,
// PNG or JPEG), "mode": "crop" | "photo"}, ...]}. PREDICTIONS.json: {"peer", "backend", "classes",
// "predictions": {id: [7 probabilities in that order] or null}, "seconds" (the inference loop, networks
// loaded and warmed up beforehand)}.
//
// Speed on the development machine (2 cores, both busy with a training job, so the numbers swing by 2x from
// run to run), loading and decoding the image in the page included: TensorFlow.js's cpu backend, the
// default, about 400 ms a crop (mean of 5 runs of 50 crops, 230 to 590) and 2.2 s a photo (the detector
// reads 416x416); webgl (SwiftShader, software) about 450 ms a crop (320 to 640) and 2.2 s a photo. cpu won
// by about 10%, inside the noise, and needs no WebGL; the two agree to 1e-6. The detector wants some head
// around the face: it found 112x112 and 56x56 in-the-wild faces pasted into a 400x300 photo, but not FER's
// tight 48x48 crops, even scaled to 112.
//
// Needs `npm start` or `npm test` to have installed the Node packages, and Debian's Chromium.
import { existsSync, readFileSync, renameSync, writeFileSync } from 'node:fs';
import { basename, dirname, extname, isAbsolute, join } from 'node:path';
import { parseArgs } from 'node:util';
import { chromium } from 'playwright-core';

import { CHROMIUM, CHROMIUM_ARGS, ROOT } from '../tests/e2e/harness.mjs';
import { PEER_ORIGIN, openPeerPage } from './peer_page.mjs';

const FACE_API = join(ROOT, 'node_modules/@vladmandic/face-api');
const BACKENDS = ['webgl', 'cpu'];
const DEFAULT_BACKEND = 'cpu';
/** Images a page.evaluate reads, so the page's memory stays flat over long lists. */
const BATCH = 200;
const PROGRESS_EVERY = 500;
/** face-api's expression names and the ExprGen class of each. */
const CLASS_OF = {
  angry: 'anger',
  disgusted: 'disgust',
  fearful: 'fear',
  happy: 'joy',
  neutral: 'neutral',
  sad: 'sadness',
  surprised: 'surprise',
};
const USAGE = 'usage: node benchmarks/face_api_expressions.mjs --images LIST.json --out PREDICTIONS.json [--backend webgl|cpu]';
const IMAGE_TYPES = { '.png': 'image/png', '.jpg': 'image/jpeg', '.jpeg': 'image/jpeg' };

/** An error for the user: printed after the script's name, no stack. */
class UsageError extends Error {}

/**
 * Reads and checks LIST.json: seven classes (ExprGen's, in any order), items with unique ids, absolute
 * paths of PNG or JPEG files that exist, and a mode of "crop" or "photo".
 *
 * @param {string} path
 * @returns {{classes: string[], items: {id: string, path: string, mode: 'crop' | 'photo'}[]}}
 */
function readList(path) {
  if (!existsSync(path)) throw new UsageError(`the image list ${path} does not exist`);
  let list;
  try {
    list = JSON.parse(readFileSync(path, 'utf8'));
  } catch (error) {
    throw new UsageError(`the image list ${path} is not JSON: ${error.message}`);
  }
  const { classes, items } = list ?? {};
  const expected = Object.values(CLASS_OF);
  if (!Array.isArray(classes) || classes.length !== expected.length || !expected.every((name) => classes.includes(name))) {
    throw new UsageError(`${path}: "classes" must list ${expected.join(', ')} (in any order)`);
  }
  if (!Array.isArray(items) || items.length === 0) throw new UsageError(`${path}: "items" must be a list of images`);
  const ids = new Set();
  for (const [index, item] of items.entries()) {
    const where = `${path}: item ${index}`;
    if (typeof item?.id !== 'string' || ids.has(item.id)) throw new UsageError(`${where} needs an "id" of its own`);
    ids.add(item.id);
    if (typeof item.path !== 'string' || !isAbsolute(item.path)) throw new UsageError(`${where} needs an absolute "path"`);
    if (!IMAGE_TYPES[extname(item.path).toLowerCase()]) throw new UsageError(`${where}: ${item.path} is not a PNG or JPEG`);
    if (!existsSync(item.path)) throw new UsageError(`${where}: the image ${item.path} does not exist`);
    if (item.mode !== 'crop' && item.mode !== 'photo') throw new UsageError(`${where}: "mode" must be "crop" or "photo"`);
  }
  return { classes, items };
}

/**
 * Opens face-api in a page: its bundle imported, TensorFlow.js on `backend`, the tiny face detector and the
 * expression network loaded, and `window.predictExpressions` defined (see {@link predictBatch}).
 *
 * @param {import('playwright-core').Browser} browser
 * @param {{path: string}[]} items
 * @param {string} backend - 'webgl' or 'cpu'.
 * @returns {Promise<{page: import('playwright-core').Page, backend: string}>} The page, and the backend
 *   TensorFlow.js runs on.
 */
async function openPeer(browser, items, backend) {
  const page = await openPeerPage(browser, (pathname) => {
    const [, folder, name] = pathname.split('/');
    if (pathname === '/face-api.esm.js') return join(FACE_API, 'dist/face-api.esm.js');
    if (folder === 'model' && name === basename(name)) return join(FACE_API, 'model', name);
    if (folder === 'image' && items[Number(name)]) return items[Number(name)].path;
    return undefined;
  });
  const used = await page.evaluate(async ([origin, wanted]) => {
    const faceapi = await import(`${origin}/face-api.esm.js`);
    if (!(await faceapi.tf.setBackend(wanted))) return null;
    await faceapi.tf.ready();
    await faceapi.nets.tinyFaceDetector.loadFromUri('/model');
    await faceapi.nets.faceExpressionNet.loadFromUri('/model');
    const loadImage = async (index) => {
      const image = new Image();
      image.src = `/image/${index}`;
      await image.decode();
      return image;
    };
    const expressionsOf = async (image, mode) => {
      if (mode === 'crop') return faceapi.nets.faceExpressionNet.predictExpressions(image);
      const face = await faceapi.detectSingleFace(image, new faceapi.TinyFaceDetectorOptions()).withFaceExpressions();
      return face ? face.expressions : null;
    };
    window.predictExpressions = async (batch, names) => {
      const results = [];
      for (const { index, mode, path } of batch) {
        let image;
        try {
          image = await loadImage(index);
        } catch {
          return { error: `cannot decode the image ${path}` };
        }
        const expressions = await expressionsOf(image, mode);
        results.push(expressions && names.map((name) => expressions[name]));
      }
      return { results, tensors: faceapi.tf.memory().numTensors };
    };
    return faceapi.tf.getBackend();
  }, [PEER_ORIGIN, backend]);
  if (used === null) throw new UsageError(`TensorFlow.js cannot run on ${backend} in this Chromium`);
  return { page, backend: used };
}

/**
 * face-api's expression probabilities for some of the list's images, read in the page.
 *
 * @param {import('playwright-core').Page} page - From {@link openPeer}.
 * @param {{index: number, mode: string, path: string}[]} batch - Each image's index in the list.
 * @returns {Promise<{results: (number[] | null)[], tensors: number}>} Per image the probabilities in the
 *   order of `Object.keys(CLASS_OF)` (null: no face found in a photo); the tensors TensorFlow.js holds.
 */
async function predictBatch(page, batch) {
  const answer = await page.evaluate(
    ([images, names]) => window.predictExpressions(images, names),
    [batch, Object.keys(CLASS_OF)],
  );
  if (answer.error) throw new UsageError(answer.error);
  return answer;
}

/**
 * Runs one image of each mode the list has, so the timed loop leaves out WebGL's shader compiling and
 * TensorFlow.js's first allocations.
 *
 * @param {import('playwright-core').Page} page
 * @param {{index: number, mode: string, path: string}[]} images
 */
async function warmUp(page, images) {
  const firsts = ['crop', 'photo'].map((mode) => images.find((image) => image.mode === mode)).filter(Boolean);
  await predictBatch(page, firsts);
}

/**
 * Writes `text` to `path` through a temporary file in the same folder, so a reader never sees half a file.
 *
 * @param {string} path
 * @param {string} text
 */
function writeAtomically(path, text) {
  const temporary = join(dirname(path), `.${basename(path)}.${process.pid}.tmp`);
  writeFileSync(temporary, text);
  renameSync(temporary, path);
}

/**
 * Reads the arguments, runs face-api on every image of the list and writes PREDICTIONS.json.
 */
async function main() {
  let values;
  try {
    ({ values } = parseArgs({
      options: { images: { type: 'string' }, out: { type: 'string' }, backend: { type: 'string', default: DEFAULT_BACKEND } },
    }));
  } catch (error) {
    throw new UsageError(`${error.message}\n${USAGE}`);
  }
  if (!values.images || !values.out) throw new UsageError(USAGE);
  if (!BACKENDS.includes(values.backend)) throw new UsageError(`--backend must be webgl or cpu, not ${values.backend}`);
  if (!existsSync(dirname(values.out))) throw new UsageError(`the folder of ${values.out} does not exist`);
  const { classes, items } = readList(values.images);
  if (!existsSync(CHROMIUM)) throw new UsageError(`Chromium is missing (${CHROMIUM}): apt-get install chromium`);
  const { version } = JSON.parse(readFileSync(join(FACE_API, 'package.json'), 'utf8'));
  const images = items.map(({ mode, path }, index) => ({ index, mode, path }));
  const order = classes.map((name) => Object.values(CLASS_OF).indexOf(name));

  const browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
  try {
    const { page, backend } = await openPeer(browser, items, values.backend);
    await warmUp(page, images);
    const predictions = {};
    const began = performance.now();
    let reported = 0;
    for (let start = 0; start < images.length; start += BATCH) {
      const { results, tensors } = await predictBatch(page, images.slice(start, start + BATCH));
      results.forEach((probabilities, offset) => {
        predictions[items[start + offset].id] = probabilities && order.map((column) => probabilities[column]);
      });
      const done = start + results.length;
      if (Math.floor(done / PROGRESS_EVERY) > reported || done === images.length) {
        reported = Math.floor(done / PROGRESS_EVERY);
        const seconds = (performance.now() - began) / 1000;
        console.error(`face_api_expressions: ${done}/${images.length} images, ${seconds.toFixed(1)} s, ${tensors} tensors held`);
      }
    }
    const seconds = (performance.now() - began) / 1000;
    const peer = `@vladmandic/face-api ${version}`;
    writeAtomically(values.out, `${JSON.stringify({ peer, backend, classes, predictions, seconds }, null, 1)}\n`);
  } finally {
    await browser.close();
  }
}

try {
  await main();
} catch (error) {
  console.error(`face_api_expressions: ${error instanceof UsageError ? error.message : error.stack}`);
  process.exitCode = 1;
}
