#!/usr/bin/env node
// The two set-up commands: `npm start` (node scripts/setup.mjs start) and `npm test` (... test).
// Node built-ins only: this runs on a fresh clone before node_modules exists.
//
// Each install step runs only when its output is missing or its inputs changed since it last succeeded:
// a stamp file holds a hash of the inputs and is written after the step succeeds.
//   Python env   .venv/.exprgen-stamp          <- requirements-serve.lock (start) or requirements.lock (test),
//                                                pyproject.toml; a full install serves start too
//   npm packages node_modules/.exprgen-stamp   <- package-lock.json
//   web build    web/dist/.exprgen-stamp       <- every file under web/ (but web/dist), package-lock.json
//   models' brotli and gzip  var/encoded-models/.exprgen-stamp  <- every file under models/
// `test` also makes sure Debian's chromium is at /usr/bin/chromium (the browser tests drive it) and Debian's
// postgresql is in /usr/lib/postgresql (the API tests start a server of their own).
// The Python environment, the npm packages (then the web build) and Debian's packages install side by side,
// each step's output in var/setup/<step>.log.

import { spawn, spawnSync } from 'node:child_process';
import { createHash } from 'node:crypto';
import { closeSync, existsSync, mkdirSync, openSync, readdirSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { constants } from 'node:os';
import { dirname, join, relative } from 'node:path';
import { fileURLToPath } from 'node:url';
import { compressed, contentHash, ENCODINGS, isCompressible } from '../web/build/precompress.js';

const ROOT = join(dirname(fileURLToPath(import.meta.url)), '..');
const VENV = join(ROOT, '.venv');
const VENV_PYTHON = join(VENV, 'bin', 'python');
const EXPRGEN = join(VENV, 'bin', 'exprgen');
const NODE_MODULES = join(ROOT, 'node_modules');
const WEB = join(ROOT, 'web');
const WEB_DIST = join(WEB, 'dist');
const VITE_CONFIG = join(WEB, 'vite.config.js');
// The embeddable widget: its own bundle in web/dist/embed (with the onnxruntime files it loads), built after the app.
const VITE_WIDGET_CONFIG = join(WEB, 'vite.widget.config.js');
const MODELS = join(ROOT, 'models');
// The models' compressed variants, named by content hash: the server's default EXPRGEN_MODELS_ENCODED_DIR.
const MODELS_ENCODED = join(ROOT, 'var', 'encoded-models');
const CHROMIUM = '/usr/bin/chromium';
const POSTGRESQL = '/usr/lib/postgresql';
const STAMP = '.exprgen-stamp';
// Where each install step's output goes (var/setup/<step>.log).
const SETUP_LOGS = join(ROOT, 'var', 'setup');
// uv installs the pinned environment, pip only bootstraps it: on a fresh machine (no cache) uv installed
// requirements.lock in 37 s where pip took 264 s (2026-12-24), downloading torch's 3 GB of CUDA libraries
// side by side rather than one after another.
const UV = 'uv==0.13.15';

class SetupError extends Error {}

const log = (message) => console.log(`[setup] ${message}`);

/**
 * Log that an install step begins; the function it returns logs that it ended and how long it took. Its
 * commands' output goes to `var/setup/<name>.log` (the returned function's `output`).
 */
function begin(name, message) {
  const output = join(SETUP_LOGS, `${name}.log`);
  mkdirSync(SETUP_LOGS, { recursive: true });
  writeFileSync(output, '');
  log(`${message} (output in ${relative(ROOT, output)})...`);
  const started = Date.now();
  const done = () => log(`${name}: done in ${((Date.now() - started) / 1000).toFixed(1)} s`);
  done.output = output;
  return done;
}

/**
 * Run a command, its output to the terminal or appended to the file `output`; resolves to its exit status
 * (rejects with a SetupError if it cannot start).
 */
function run(command, args, { env = {}, fix, output } = {}) {
  return new Promise((resolve, reject) => {
    const fd = output ? openSync(output, 'a') : null;
    const stdio = fd === null ? 'inherit' : ['ignore', fd, fd];
    const child = spawn(command, args, { cwd: ROOT, stdio, env: { ...process.env, ...env } });
    const close = () => fd !== null && closeSync(fd);
    child.on('error', (error) => {
      close();
      reject(new SetupError(`cannot run ${command}: ${error.message}${fix ? `. ${fix}` : ''}`));
    });
    child.on('close', (code, signal) => {
      close();
      resolve(code ?? 128 + (constants.signals[signal] ?? 0));
    });
  });
}

/** The last lines of a log, indented, for a failure's message. */
function tail(output, lines = 40) {
  const text = readFileSync(output, 'utf8').trimEnd().split('\n').slice(-lines);
  return text.map((line) => `    ${line}`).join('\n');
}

/** Run a command that must succeed; a failure's message carries the end of its output. */
async function must(command, args, { env, fix, output }) {
  const status = await run(command, args, { env, fix, output });
  if (status !== 0) {
    const shown = output ? `\n  the end of ${relative(ROOT, output)}:\n${tail(output)}\n ` : '';
    throw new SetupError(`\`${[command, ...args].join(' ')}\` failed (exit ${status}).${shown} ${fix}`);
  }
}

/** Whether `python` starts (a venv whose base interpreter went away does not). */
function pythonWorks(python) {
  const result = spawnSync(python, ['-c', 'import sys'], { stdio: 'ignore' });
  return !result.error && result.status === 0;
}

function hashFiles(files) {
  const hash = createHash('sha256');
  for (const file of files) {
    hash.update(relative(ROOT, file));
    hash.update('\0');
    hash.update(existsSync(file) ? readFileSync(file) : Buffer.from('(missing)'));
    hash.update('\0');
  }
  return hash.digest('hex');
}

function filesUnder(folder, skip) {
  if (!existsSync(folder)) return [];
  const files = [];
  for (const entry of readdirSync(folder, { withFileTypes: true })) {
    const path = join(folder, entry.name);
    if (skip.includes(path)) continue;
    if (entry.isDirectory()) files.push(...filesUnder(path, skip));
    else if (entry.isFile()) files.push(path);
  }
  return files.sort();
}

function stampMatches(folder, hash) {
  const stamp = join(folder, STAMP);
  return existsSync(stamp) && readFileSync(stamp, 'utf8').trim() === hash;
}

function writeStamp(folder, hash) {
  writeFileSync(join(folder, STAMP), `${hash}\n`);
}

// ---- steps

/**
 * The Python environment. `start` needs only the thin install (requirements-serve.lock: the server, the core,
 * onnxruntime); `test` needs everything (requirements.lock: torch, playwright, pytest too). A full install
 * serves `start` as well, so `npm start` after `npm test` installs nothing.
 */
async function ensurePython({ full }) {
  const serveLock = join(ROOT, 'requirements-serve.lock');
  const fullLock = join(ROOT, 'requirements.lock');
  const pyproject = join(ROOT, 'pyproject.toml');
  const stamps = {
    serve: `serve ${hashFiles([serveLock, pyproject])}`,
    full: `full ${hashFiles([serveLock, fullLock, pyproject])}`,
  };
  const healthy = existsSync(EXPRGEN) && pythonWorks(VENV_PYTHON);
  if (healthy && (stampMatches(VENV, stamps.full) || (!full && stampMatches(VENV, stamps.serve)))) return;
  const lock = full ? fullLock : serveLock;
  const done = begin('python', `installing the Python environment in .venv (uv pip install -r ${relative(ROOT, lock)}, then the project)`);
  const { output } = done;
  if (!pythonWorks(VENV_PYTHON)) {
    const python = process.env.PYTHON || 'python3';
    const fix = 'Install Python 3.11 or newer with its venv module (Debian: apt-get install -y python3 python3-venv), '
      + 'or point PYTHON at one.';
    const version = spawnSync(python, ['-c', 'import sys; print(sys.version_info >= (3, 11))'], { encoding: 'utf8' });
    if (version.error || version.stdout.trim() !== 'True') {
      throw new SetupError(`${python} is missing or older than 3.11. ${fix}`);
    }
    await must(python, ['-m', 'venv', VENV], { fix, output });
  }
  const fix = `Check the network to PyPI and ${relative(ROOT, lock)}; delete .venv to start over.`;
  // uv's cache is usually on another file system than .venv: it copies, and says so unless told to.
  const env = { PIP_DISABLE_PIP_VERSION_CHECK: '1', UV_LINK_MODE: 'copy' };
  const uvInstall = (...args) => must(VENV_PYTHON, ['-m', 'uv', 'pip', 'install', '--python', VENV_PYTHON, ...args],
    { env, fix, output });
  await must(VENV_PYTHON, ['-m', 'pip', 'install', '--quiet', UV], { env, fix, output });
  await uvInstall('-r', lock);
  await uvInstall('--no-deps', '-e', ROOT);
  writeStamp(VENV, full ? stamps.full : stamps.serve);
  done();
}

async function ensureNodeModules() {
  const lock = join(ROOT, 'package-lock.json');
  const hash = hashFiles([lock]);
  if (existsSync(NODE_MODULES) && stampMatches(NODE_MODULES, hash)) return;
  const hasLock = existsSync(lock);
  const done = begin('npm', `installing npm packages (npm ${hasLock ? 'ci' : 'install'})`);
  const npm = process.env.npm_execpath && process.env.npm_execpath.endsWith('.js')
    ? [process.execPath, process.env.npm_execpath]
    : ['npm'];
  await must(npm[0], [...npm.slice(1), hasLock ? 'ci' : 'install', '--no-audit', '--no-fund'], {
    env: { PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD: '1' },
    output: done.output,
    fix: 'Check the network to the npm registry and package-lock.json (npm install updates it); '
      + 'delete node_modules to start over.',
  });
  writeStamp(NODE_MODULES, hashFiles([lock]));
  done();
}

async function ensureWebBuild() {
  if (!existsSync(VITE_CONFIG)) {
    log('no web/vite.config.js yet: skipping the web build (the server answers / with 503 until it exists).');
    return;
  }
  const hash = hashFiles([...filesUnder(WEB, [WEB_DIST, join(WEB, 'node_modules')]), join(ROOT, 'package-lock.json')]);
  if (existsSync(join(WEB_DIST, 'index.html')) && stampMatches(WEB_DIST, hash)) return;
  const done = begin('web-build', 'building the web app and the widget into web/dist (vite build)');
  for (const config of [VITE_CONFIG, VITE_WIDGET_CONFIG]) {
    await must(join(NODE_MODULES, '.bin', 'vite'), ['build', '--config', config], {
      output: done.output,
      fix: `Fix the build error it shows (web/ sources or ${relative(ROOT, config)}); delete node_modules if vite is broken.`,
    });
  }
  if (!existsSync(WEB_DIST)) {
    throw new SetupError('vite build wrote no web/dist: web/vite.config.js must set build.outDir to web/dist.');
  }
  writeStamp(WEB_DIST, hash);
  done();
}

/**
 * The brotli and gzip variants of the committed models (ONNX, .glb, the manifest), for the server to send
 * by Accept-Encoding: .glb and the manifest shrink by half and more, the networks' float weights by 8 to
 * 14%, the face detector's by half. They live outside models/, so git holds no generated copies, and are
 * named by content, so a model changed later (`exprgen characters build`, training) is sent as it is, not
 * as a stale variant, until the next set-up. Variants of files no longer in models/ are removed.
 */
function ensureEncodedModels() {
  const files = filesUnder(MODELS, []).filter((file) => isCompressible(file));
  const hash = hashFiles(files);
  if (stampMatches(MODELS_ENCODED, hash)) return;
  log(`compressing models/ into ${relative(ROOT, MODELS_ENCODED)} (brotli and gzip, by content hash)...`);
  mkdirSync(MODELS_ENCODED, { recursive: true });
  const wanted = new Set([STAMP]);
  for (const file of files) {
    const bytes = readFileSync(file);
    compressed(bytes, MODELS_ENCODED);
    for (const suffix of Object.keys(ENCODINGS)) wanted.add(`${contentHash(bytes)}${suffix}`);
  }
  for (const name of readdirSync(MODELS_ENCODED)) {
    if (!wanted.has(name)) rmSync(join(MODELS_ENCODED, name), { force: true });
  }
  writeStamp(MODELS_ENCODED, hash);
}

/**
 * Make sure Debian's packages are installed (apt-get, as root), each judged by a path it provides:
 * `{ package: [path, purpose] }`. One `apt-get update`, then one install of those missing.
 */
async function ensureDebianPackages(wanted) {
  const missing = Object.entries(wanted).filter(([, [path]]) => !existsSync(path));
  if (missing.length === 0) return;
  const names = missing.map(([pkg]) => pkg).join(' ');
  const paths = (entries) => entries.map(([, [path]]) => path).join(' and ');
  const exist = (entries) => `${paths(entries)} ${entries.length > 1 ? 'exist' : 'exists'}`;
  const fix = `Install by hand (as root: apt-get update && apt-get install -y ${names}) so that ${exist(missing)}.`;
  if (typeof process.getuid === 'function' && process.getuid() !== 0) {
    throw new SetupError(`${paths(missing)} missing, and installing it needs root. ${fix}`);
  }
  const purposes = missing.map(([pkg, [, purpose]]) => `${pkg} ${purpose}`).join('; ');
  const done = begin('debian', `installing Debian's packages (apt-get install -y ${names}): ${purposes}`);
  const env = { DEBIAN_FRONTEND: 'noninteractive' };
  await must('apt-get', ['update'], { env, fix, output: done.output });
  await must('apt-get', ['install', '-y', ...missing.map(([pkg]) => pkg)], { env, fix, output: done.output });
  const still = missing.filter(([, [path]]) => !existsSync(path));
  if (still.length > 0) throw new SetupError(`apt-get installed ${names} but not ${paths(still)}. ${fix}`);
  done();
}

function checkNode() {
  const [major, minor] = process.versions.node.split('.').map(Number);
  if (major < 20 || (major === 20 && minor < 19)) {
    throw new SetupError(`Node ${process.versions.node} is too old: vite needs 20.19 or newer. Install a newer Node.js.`);
  }
}

/**
 * Every install step, side by side where they do not wait on each other: most of their time is the
 * network's (PyPI, npm, Debian), not the cores'. Each goes on when another fails; the first failure is thrown
 * once all have ended, so a rerun finds the others' work done.
 */
async function install({ forTests }) {
  checkNode();
  ensureEncodedModels();
  const steps = [ensurePython({ full: forTests }), ensureNodeModules().then(ensureWebBuild)];
  if (forTests) {
    steps.push(ensureDebianPackages({
      chromium: [CHROMIUM, 'for the browser tests'],
      postgresql: [POSTGRESQL, 'for the API tests, which start their own server'],
    }));
  }
  const failed = (await Promise.allSettled(steps)).filter((result) => result.status === 'rejected');
  for (const { reason } of failed.slice(1)) console.error(`[setup] ${reason.message}`);
  if (failed.length > 0) throw failed[0].reason;
}

// ---- commands

async function start() {
  await install({ forTests: false });
  log(`starting the server: .venv/bin/exprgen serve (HOST=${process.env.HOST ?? '127.0.0.1'}, `
    + `PORT=${process.env.PORT ?? '8000'})`);
  const server = spawn(EXPRGEN, ['serve'], { cwd: ROOT, stdio: 'inherit' });
  // Stop the server once, gracefully, whatever stops us. It is forwarded as SIGTERM: a terminal's Ctrl-C
  // also reaches the server itself (same process group), and uvicorn takes a second SIGINT as "force quit".
  let received = null;
  for (const signal of ['SIGINT', 'SIGTERM', 'SIGHUP']) {
    process.on(signal, () => {
      if (received === null && server.exitCode === null) server.kill('SIGTERM');
      received ??= signal;
    });
  }
  server.on('error', (error) => {
    console.error(`[setup] cannot start ${EXPRGEN}: ${error.message}. Delete .venv and run npm start again.`);
    process.exit(1);
  });
  server.on('exit', (code, signal) => {
    const stoppedBy = received ?? signal;
    process.exit(code ?? 128 + (constants.signals[stoppedBy] ?? 0));
  });
}

function testFiles(folder, pattern) {
  return filesUnder(folder, []).filter((file) => pattern.test(file));
}

/** Run one suite; resolves to its result: the suite, its exit status and its seconds. */
async function runSuite(suite, output) {
  const started = Date.now();
  let status;
  if (suite.empty && suite.args.length === 1) {
    console.error(`[setup] ${suite.empty}: nothing to run`);
    status = 1;
  } else {
    status = await run(suite.command, suite.args, { output });
  }
  return { ...suite, status, seconds: (Date.now() - started) / 1000 };
}

async function test() {
  await install({ forTests: true });
  // pytest exits 5 when it collected no test: that is a failure here. --durations: the slowest tests, so the
  // suite's time is visible where it is spent.
  const pytest = (name, marker) => ({
    name, command: VENV_PYTHON, args: ['-m', 'pytest', '-m', marker, '--durations=15'],
  });
  const training = pytest('python, training (pytest -m training)', 'training');
  const others = [
    pytest('python, the rest (pytest)', 'not training'),
    {
      name: 'web units (vitest)',
      command: join(NODE_MODULES, '.bin', 'vitest'),
      args: ['run', '--config', join(ROOT, 'vitest.config.js')],
    },
    {
      name: 'browser end-to-end (node --test)',
      command: process.execPath,
      // Node's own naming conventions for test files, listed here so any Node version runs the same set.
      args: ['--test', ...testFiles(join(ROOT, 'tests', 'e2e'), /([.\-_]test|\/test(-[^/]*)?)\.[cm]?js$/)],
      empty: 'no test files (*.test.js, *.test.mjs, ...) under tests/e2e',
    },
  ];
  // The quick training runs (two torch threads, 19 minutes on a fresh clone here) beside every other suite in
  // turn: those mostly wait on servers, subprocesses and the browser, so they take about one core, and none of
  // them waits for the training. The training's output goes to a log, shown when it ends.
  const trainingLog = join(SETUP_LOGS, 'tests-training.log');
  mkdirSync(SETUP_LOGS, { recursive: true });
  writeFileSync(trainingLog, '');
  log(`running ${training.name} beside the other suites (output in ${relative(ROOT, trainingLog)})...`);
  const trainingDone = runSuite(training, trainingLog);
  const results = [];
  for (const suite of others) {
    log(`running ${suite.name}...`);
    results.push(await runSuite(suite));
  }
  log(`waiting for ${training.name}...`);
  results.unshift(await trainingDone);
  log(`${training.name}, its output:`);
  process.stdout.write(readFileSync(trainingLog, 'utf8'));
  console.log('');
  for (const { name, status, seconds } of results) {
    const verdict = status === 0 ? 'ok' : `FAILED (exit ${status})`;
    log(`${name.padEnd(40)} ${verdict} in ${seconds.toFixed(1)} s`);
  }
  const failed = results.filter((result) => result.status !== 0).length;
  log(`test suites: ${results.length - failed} of ${results.length} ok`);
  process.exitCode = failed ? 1 : 0;
}

const command = process.argv[2];
try {
  if (command === 'start') await start();
  else if (command === 'test') await test();
  else {
    console.error('usage: node scripts/setup.mjs start|test');
    process.exitCode = 2;
  }
} catch (error) {
  if (!(error instanceof SetupError)) throw error;
  console.error(`[setup] ${error.message}`);
  process.exitCode = 1;
}
