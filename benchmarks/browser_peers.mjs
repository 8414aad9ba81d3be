// The peers of benchmarks/browser_transfer.mjs, timed on the same photo in the same Chromium: a photo file to
// an expression, as each peer's users run it in a page, from npm with the weights its package ships.
// - @vladmandic/face-api: the tiny face detector (default options) and the expression network.
// - @vladmandic/human: its face detector, face mesh and emotion network; everything else of Human's off (iris,
//   description, body, hands, gestures), and its caching off, so that every photo is read whole (Human skips
//   work when a frame looks like the last, and the benchmark gives it the same photo again and again).
// Both on TensorFlow.js's WebGL backend, the default of each in a browser (SwiftShader here, software).
// Yardsticks only: ExprGen is never trained on, distilled from or ensembled with their outputs.
import { readFileSync } from 'node:fs';
import { basename, join } from 'node:path';

import { ROOT } from '../tests/e2e/harness.mjs';
import { PEER_ORIGIN, openPeerPage } from './peer_page.mjs';

const MODULES = join(ROOT, 'node_modules/@vladmandic');

/** In the page: `window.peerImage(file)`, a photo file decoded into an image element, as the peers take it. */
function defineImageLoader() {
  window.peerImage = async (file) => {
    const url = URL.createObjectURL(file);
    try {
      const image = new Image();
      image.src = url;
      await image.decode();
      return image;
    } finally {
      URL.revokeObjectURL(url);
    }
  };
}

/** In the page: face-api loaded; `window.peerRead(file)` reads a photo file into its top expression. */
async function openFaceApi(origin) {
  const faceapi = await import(`${origin}/face-api/dist/face-api.esm.js`);
  await faceapi.tf.setBackend('webgl');
  await faceapi.tf.ready();
  await faceapi.nets.tinyFaceDetector.loadFromUri('/face-api/model');
  await faceapi.nets.faceExpressionNet.loadFromUri('/face-api/model');
  window.peerBackend = faceapi.tf.getBackend();
  window.peerRead = async (file) => {
    const image = await window.peerImage(file);
    const face = await faceapi.detectSingleFace(image, new faceapi.TinyFaceDetectorOptions()).withFaceExpressions();
    return face ? Object.entries(face.expressions).sort((a, b) => b[1] - a[1])[0][0] : null;
  };
}

/** In the page: Human loaded (face mesh and emotion); `window.peerRead(file)` as face-api's. */
async function openHuman(origin) {
  const { Human } = await import(`${origin}/human/dist/human.esm.js`);
  const human = new Human({
    backend: 'webgl',
    modelBasePath: '/human/models/',
    cacheSensitivity: 0,
    face: {
      enabled: true,
      detector: { maxDetected: 1, rotation: false },
      mesh: { enabled: true },
      iris: { enabled: false },
      emotion: { enabled: true },
      description: { enabled: false },
    },
    body: { enabled: false },
    hand: { enabled: false },
    object: { enabled: false },
    gesture: { enabled: false },
    segmentation: { enabled: false },
  });
  await human.load();
  await human.warmup();
  window.peerBackend = human.tf.getBackend();
  window.peerRead = async (file) => {
    const [face] = (await human.detect(await window.peerImage(file))).face;
    return face?.emotion?.length ? face.emotion[0].emotion : null;
  };
}

/** Each peer: its name and version, and its opener (run in the page). */
const PEERS = [
  { name: 'face-api', folder: 'face-api', open: openFaceApi },
  { name: 'Human', folder: 'human', open: openHuman },
];

/**
 * In the page: reads the photo once to warm up (shaders compiled, first allocations), then `rounds` times,
 * each time from the file (decode included, as ExprGen's photo panel is timed).
 */
async function timeReads([base64, rounds]) {
  const file = new File([Uint8Array.from(atob(base64), (char) => char.charCodeAt(0))], 'face.png', { type: 'image/png' });
  const warm = await window.peerRead(file);
  const times = [];
  for (let i = 0; i < rounds; i += 1) {
    const began = performance.now();
    await window.peerRead(file);
    times.push(performance.now() - began);
  }
  return { times, expression: warm, backend: window.peerBackend };
}

/**
 * Times every peer on one photo, one after another, each in a page of its own (closed after).
 *
 * @param {import('playwright-core').Browser} browser
 * @param {Buffer} png - The photo.
 * @param {number} rounds - Photos read per peer, after one to warm up.
 * @returns {Promise<{name: string, version: string, backend: string, expression: ?string, times: number[]}[]>}
 *   Per peer: the milliseconds of each photo, the backend TensorFlow.js ran on, and the expression it read
 *   (null: it found no face).
 */
export async function timePeers(browser, png, rounds) {
  const results = [];
  for (const { name, folder, open } of PEERS) {
    const root = join(MODULES, folder);
    const { version } = JSON.parse(readFileSync(join(root, 'package.json'), 'utf8'));
    const context = await browser.newContext();
    try {
      const page = await openPeerPage(context, (pathname) => {
        const [, top, ...rest] = pathname.split('/');
        const path = rest.join('/');
        // Only the peer's own files, and no climbing out of its folder.
        if (top !== folder || rest.some((part) => part === '..' || part !== basename(part))) return undefined;
        return join(root, path);
      });
      await page.evaluate(defineImageLoader);
      await page.evaluate(open, PEER_ORIGIN);
      const reads = await page.evaluate(timeReads, [png.toString('base64'), rounds]);
      results.push({ name, version, ...reads });
    } finally {
      await context.close();
    }
  }
  return results;
}
