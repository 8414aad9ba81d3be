// What the browser tests (and benchmarks/browser_transfer.mjs) share: the project's paths, Chromium's flags,
// and an `exprgen serve` of their own on a free port.
import { spawn } from 'node:child_process';
import { existsSync } from 'node:fs';
import { createServer } from 'node:net';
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
