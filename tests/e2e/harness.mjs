// What the browser tests (and benchmarks/browser_transfer.mjs) share: the project's paths, Chromium's flags,
// and an `exprgen serve` of their own on a free port.
import { spawn, spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync } from 'node:fs';
import { createServer } from 'node:net';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';

/** The repository root, with a trailing slash. */
export const ROOT = fileURLToPath(new URL('../../', import.meta.url));
export const EXPRGEN = `${ROOT}.venv/bin/exprgen`;
export const PYTHON = `${ROOT}.venv/bin/python`;
/** Debian's Chromium, headless, nothing fetched from outside. */
export const CHROMIUM = '/usr/bin/chromium';
export const CHROMIUM_ARGS = [
  '--headless',
  '--no-sandbox',
  '--disable-gpu',
  '--disable-background-networking',
  '--disable-component-update',
  '--disable-sync',
  '--no-first-run',
];

/** A TCP port nobody listens on at the moment of asking. */
export function freePort() {
  return new Promise((resolve, reject) => {
    const probe = createServer();
    probe.once('error', reject);
    probe.listen(0, '127.0.0.1', () => {
      const { port } = probe.address();
      probe.close(() => resolve(port));
    });
  });
}

/**
 * Starts `exprgen serve` on a free port and waits until `ready` (a path) answers 200.
 *
 * @param {{env?: Object<string, string>, ready?: string, page?: string}} [options] - Environment on top of
 *   this process's; the path to wait for (default `/api/health`); a page of web/dist the caller needs (its
 *   absence fails at once, naming the build).
 * @returns {Promise<{origin: string, stop: function(): void}>}
 */
export async function startServer({ env = {}, ready = '/api/health', page = 'index.html' } = {}) {
  if (!existsSync(`${ROOT}web/dist/${page}`)) {
    throw new Error(`web/dist/${page} is missing: run \`npm run build\` (or \`npm start\`) first`);
  }
  if (!existsSync(EXPRGEN)) {
    throw new Error('.venv/bin/exprgen is missing: run `npm test` (it installs the Python environment)');
  }
  const port = await freePort();
  const origin = `http://127.0.0.1:${port}`;
  const server = spawn(EXPRGEN, ['serve', '--host', '127.0.0.1', '--port', String(port)], {
    cwd: ROOT,
    env: { ...process.env, ...env },
  });
  let log = '';
  server.stdout.on('data', (chunk) => (log += chunk));
  server.stderr.on('data', (chunk) => (log += chunk));
  for (const deadline = Date.now() + 30_000; ;) {
    if (server.exitCode !== null) throw new Error(`exprgen serve exited (${server.exitCode}):\n${log}`);
    try {
      if ((await fetch(`${origin}${ready}`)).ok) break;
    } catch {
      // Not listening yet.
    }
    if (Date.now() > deadline) {
      server.kill('SIGTERM');
      throw new Error(`exprgen serve did not answer ${ready} in time:\n${log}`);
    }
    await new Promise((resolve) => setTimeout(resolve, 200));
  }
  return { origin, stop: () => server.kill('SIGTERM') };
}

/**
 * A WebM of a still picture, `seconds` long, recorded in `page` by Chromium's own encoder (VP8, up to 30
 * frames a second): a video of a face for tests and benchmarks, with no encoder to install. How many frames
 * the recorder makes varies with the machine's load.
 *
 * @param {import('playwright-core').Page} page
 * @param {Buffer} png - The picture.
 * @param {number} seconds
 * @returns {Promise<Buffer>} The WebM file.
 */
export async function recordWebm(page, png, seconds) {
  const base64 = await page.evaluate(async ([picturePng, duration]) => {
    const picture = await createImageBitmap(await (await fetch(`data:image/png;base64,${picturePng}`)).blob());
    const canvas = document.createElement('canvas');
    canvas.width = picture.width;
    canvas.height = picture.height;
    const context = canvas.getContext('2d');
    const recorder = new MediaRecorder(canvas.captureStream(30), { mimeType: 'video/webm;codecs=vp8' });
    const chunks = [];
    recorder.ondataavailable = (event) => chunks.push(event.data);
    recorder.start();
    const began = performance.now();
    await new Promise((resolve) => {
      let drawn = 0;
      const draw = () => {
        // A mark that changes each time: the recorder makes frames of a canvas only when it changes.
        context.drawImage(picture, 0, 0);
        drawn += 1;
        context.fillStyle = `rgb(${(drawn * 8) % 256}, 0, 0)`;
        context.fillRect(0, 0, 4, 4);
        if (performance.now() - began < duration * 1000) requestAnimationFrame(draw);
        else resolve();
      };
      draw();
    });
    const stopped = new Promise((resolve) => { recorder.onstop = resolve; });
    recorder.stop();
    await stopped;
    const bytes = new Uint8Array(await new Blob(chunks).arrayBuffer());
    let binary = '';
    for (const byte of bytes) binary += String.fromCharCode(byte);
    return btoa(binary);
  }, [png.toString('base64'), seconds]);
  return Buffer.from(base64, 'base64');
}

/**
 * A new folder of test photos (tests/python/viewer_photos.py: faces of the research test set, never
 * committed; one of them also as the video Chromium's fake camera plays); the caller removes it.
 *
 * @returns {string} The folder.
 * @throws {Error} `harness: ...` when the photos cannot be made (no ../shared/data, no .venv).
 */
export function makeTestPhotos() {
  const photos = mkdtempSync(join(tmpdir(), 'exprgen-photos-'));
  const made = spawnSync(PYTHON, [`${ROOT}tests/python/viewer_photos.py`, photos], { encoding: 'utf8' });
  if (made.status !== 0) throw new Error(`harness: viewer_photos.py failed (exit ${made.status}): ${made.stderr}`);
  return photos;
}
