// How fast the viewer reads a face in Chromium (software WebGL, onnxruntime-web's WASM on one thread): the
// milliseconds from a photo handed to the photo panel to its `transfer` event (face pipeline with landmarks
// and the transfer network; the first photo also loads the networks, about 20 MB from the local server, as
// the widget's first picture does), the camera's frames read a second (Chromium's fake camera playing the
// same photo), and how long a video of the photo takes to read through and how many of its frames are read
// (a WebM Chromium records in the page), with one character on the page and with all of them.
//
//     node benchmarks/browser_transfer.mjs [--rounds 20] [--seconds 10]
//
// Needs `npm start` or `npm test` to have installed everything, and ../shared/data (the test photo is made
// from its in-the-wild test set by tests/python/viewer_photos.py).
import { spawnSync } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { parseArgs } from 'node:util';
import { chromium } from 'playwright-core';

import { CHROMIUM, CHROMIUM_ARGS, PYTHON, ROOT, recordWebm, startServer } from '../tests/e2e/harness.mjs';

const { values } = parseArgs({ options: { rounds: { type: 'string', default: '20' }, seconds: { type: 'string', default: '10' } } });
const rounds = Number(values.rounds);
const seconds = Number(values.seconds);

const median = (list) => [...list].sort((a, b) => a - b)[Math.floor(list.length / 2)];

const photos = mkdtempSync(join(tmpdir(), 'exprgen-benchmark-'));
let server;
let browser;
try {
  const made = spawnSync(PYTHON, [join(ROOT, 'tests/python/viewer_photos.py'), photos], { encoding: 'utf8' });
  if (made.status !== 0) throw new Error(`viewer_photos.py failed: ${made.stderr}`);
  server = await startServer({ ready: '/models/manifest.json' });
  const { origin } = server;
  browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: [...CHROMIUM_ARGS, '--use-fake-device-for-media-stream', `--use-file-for-fake-video-capture=${join(photos, 'one-face.y4m')}`],
  });
  const photo = readFileSync(join(photos, 'one-face.png')).toString('base64');
  console.log(`Chromium, software WebGL, onnxruntime-web WASM on one thread; ${rounds} photos, ${seconds} s of camera`);
  for (const query of ['?characters=mira', '']) {
    const context = await browser.newContext({ permissions: ['camera'] });
    const page = await context.newPage();
    await page.goto(`${origin}/${query}`);
    await page.waitForFunction(() => window.exprgenViewer?.photos);
    await page.evaluate(() => window.exprgenViewer.ready);
    const [first, times] = await page.evaluate(async ([base64, count]) => {
      const file = new File([Uint8Array.from(atob(base64), (char) => char.charCodeAt(0))], 'face.png', { type: 'image/png' });
      const { photos: panel } = window.exprgenViewer;
      const loading = performance.now();
      await panel.open(file); // the first loads the networks
      const firstMs = performance.now() - loading;
      const list = [];
      for (let i = 0; i < count; i += 1) {
        const began = performance.now();
        await panel.open(file);
        list.push(performance.now() - began);
      }
      return [firstMs, list];
    }, [photo, rounds]);
    const frames = await page.evaluate(async (duration) => {
      const { photos: panel } = window.exprgenViewer;
      let count = 0;
      panel.addEventListener('transfer', () => { count += 1; });
      await panel.startCamera();
      await new Promise((resolve) => setTimeout(resolve, 1000)); // the first frames
      const before = count;
      await new Promise((resolve) => setTimeout(resolve, duration * 1000));
      panel.stopCamera();
      return count - before;
    }, seconds);
    const webm = await recordWebm(page, readFileSync(join(photos, 'one-face.png')), seconds);
    const video = await page.evaluate(async (base64) => {
      const file = new File([Uint8Array.from(atob(base64), (char) => char.charCodeAt(0))], 'face.webm', { type: 'video/webm' });
      const began = performance.now();
      const end = await window.exprgenViewer.photos.open(file);
      return { ...end, ms: performance.now() - began };
    }, webm.toString('base64'));
    const characters = query ? 'one character' : 'every character';
    console.log(`  ${characters}: the first photo ${first.toFixed(0)} ms, then a photo ${median(times).toFixed(0)} ms `
      + `(median; fastest ${Math.min(...times).toFixed(0)}), camera ${(frames / seconds).toFixed(1)} frames read a second; `
      + `a ${video.duration.toFixed(1)} s video read in ${(video.ms / 1000).toFixed(1)} s, ${video.frames} of its `
      + `${video.videoFrames} frames`);
    await context.close();
  }
} finally {
  await browser?.close();
  server?.stop();
  rmSync(photos, { recursive: true, force: true });
}
