// The networks' worker protocol: the page's WorkerPhotoTransfer and the worker's TransferWorker, joined by a
// MessageChannel (structured clones, as between a page and its worker), the networks a stand-in. That the
// worker's numbers are `exprgen transfer`'s, in the viewer and the widget, is in tests/e2e.
import { readFileSync } from 'node:fs';
import { afterEach, describe, expect, it } from 'vitest';

import { FaceTracker } from '../../web/src/face/FaceTracker.js';
import { Manifest } from '../../web/src/Manifest.js';
import { TransferWorker } from '../../web/src/transfer/TransferWorker.js';
import { WorkerPhotoTransfer } from '../../web/src/transfer/WorkerPhotoTransfer.js';

const MANIFEST_URL = 'http://127.0.0.1:8000/models/manifest.json';
const manifest = new Manifest(JSON.parse(readFileSync(new URL('../../models/manifest.json', import.meta.url))), MANIFEST_URL);
const WASM_PATHS = 'http://127.0.0.1:8000/ort/';

const detection = { box: [1, 1, 3, 3], score: 0.9, keypoints: [[1, 1], [3, 1], [2, 2], [2, 3], [1, 2], [3, 2]] };
const landmarks = Array.from({ length: 468 }, (_, i) => [i % 4, Math.floor(i / 117), 0]);
const pixels = (value, width = 4) => ({ data: new Uint8ClampedArray(width * 4 * 4).fill(value), width, height: 4 });

/** A page's worker, in this process: its messages go through a MessageChannel to a TransferWorker. */
class ChannelWorker extends EventTarget {
  constructor(port) {
    super();
    this.port = port;
    this.terminated = false;
    port.addEventListener('message', ({ data }) => this.dispatchEvent(new MessageEvent('message', { data })));
    port.start();
  }

  postMessage(message) {
    this.port.postMessage(message);
  }

  terminate() {
    this.terminated = true;
    this.port.close();
  }
}

/** Networks that find a face in every picture but the black ones; `opened` what the worker loaded them with. */
function fakeNetworks({ failOpen = null, hold = null } = {}) {
  const calls = [];
  const photos = {
    cropSize: 48,
    expressivenessRange: [0, 2],
    closed: false,
    async read(image, options) {
      calls.push(['read', image.width, options]);
      if (hold) await hold;
      if (image.data[0] === 0) return null;
      if (image.width === 1) throw new Error('pixels: the browser cannot decode this file as an image');
      return {
        face: { box: detection.box, crop: { width: 48 }, landmarks, timings: { detect: 1 } },
        expression: { joy: 1 },
        rigs: { mira: { smile: image.data[0] / 255 } },
      };
    },
    async readForVideo(image, tracker, options) {
      calls.push(['readForVideo', tracker.region() === null ? 'detector' : 'tracked', options]);
      if (hold) await hold;
      if (tracker.region() === null) tracker.detected(detection, landmarks, 3);
      else tracker.tracked(landmarks, 0.99);
      return { face: { box: detection.box, timings: {} }, expression: { joy: 1 }, rigs: { mira: { smile: 0.5 } } };
    },
    async transfer(face, options) {
      calls.push(['transfer', face.landmarks.length, options]);
      if (options.expressiveness > 2) throw new Error('ExpressionTransfer: expressiveness must be a number from 0 to 2');
      return { expression: { joy: 1 }, rigs: { mira: { smile: options.expressiveness / 2 } } };
    },
    async perceive(crop, rest) {
      calls.push(['perceive', crop.width, rest]);
      return { expression: { joy: 0.7 } };
    },
    async perceiveRender(render, character) {
      calls.push(['perceiveRender', render.width, character]);
      return { expression: { anger: 0.6 } };
    },
    async close() {
      this.closed = true;
    },
  };
  const opened = [];
  const open = async (settings) => {
    opened.push(settings);
    if (failOpen) throw failOpen;
    return photos;
  };
  return { photos, calls, opened, open };
}

const channels = [];

/** A WorkerPhotoTransfer and the TransferWorker it talks to, over a fresh channel. */
async function connected(networks, options = {}) {
  const { port1, port2 } = new MessageChannel();
  channels.push(port1, port2);
  const scope = {
    postMessage: (message) => port2.postMessage(message),
    addEventListener: (type, listener) => port2.addEventListener(type, listener),
    removeEventListener: (type, listener) => port2.removeEventListener(type, listener),
  };
  port2.start();
  const server = new TransferWorker(scope, networks.open);
  server.listen();
  const worker = new ChannelWorker(port1);
  const photos = await WorkerPhotoTransfer.create({ manifest, wasmPaths: WASM_PATHS, start: () => worker, ...options });
  return { photos, worker, server };
}

afterEach(() => {
  for (const port of channels.splice(0)) port.close();
});

describe('WorkerPhotoTransfer and TransferWorker', () => {
  it('load the manifest\'s networks in the worker from its JSON, and read pictures there', async () => {
    const networks = fakeNetworks();
    const { photos } = await connected(networks);
    const [{ manifest: given, wasmPaths }] = networks.opened;
    expect(given).toBeInstanceOf(Manifest);
    expect(given.url).toBe(MANIFEST_URL);
    expect(given.names).toEqual(manifest.names);
    expect(given.networks).toEqual(manifest.networks);
    expect(wasmPaths).toBe(WASM_PATHS);
    expect(photos.cropSize).toBe(48);
    expect(photos.expressivenessRange).toEqual([0, 2]);
    expect(photos.manifest).toBe(manifest);

    const reading = await photos.read(pixels(102), { expressiveness: 1.5 });
    expect(reading.rigs.mira.smile).toBeCloseTo(0.4, 12);
    expect(reading.face.landmarks).toEqual(landmarks);
    expect(await photos.read(pixels(0))).toBe(null);
    expect(await photos.transfer(reading.face, { expressiveness: 1 })).toEqual({
      expression: { joy: 1 }, rigs: { mira: { smile: 0.5 } },
    });
    expect(await photos.perceive({ width: 48 }, 'mira')).toEqual({ expression: { joy: 0.7 } });
    expect(await photos.perceiveRender({ width: 128 }, 'bruno')).toEqual({ expression: { anger: 0.6 } });
    expect(networks.calls).toEqual([
      ['read', 4, { expressiveness: 1.5 }],
      ['read', 4, {}],
      ['transfer', 468, { expressiveness: 1 }],
      ['perceive', 48, 'mira'],
      ['perceiveRender', 128, 'bruno'],
    ]);
  });

  it('keep a video\'s track on the page: each frame carries it to the worker, and the moved track comes back', async () => {
    const networks = fakeNetworks();
    const { photos } = await connected(networks);
    const tracker = new FaceTracker();
    await photos.readForVideo(pixels(90), tracker, { expressiveness: 1 });
    expect(tracker.faces).toBe(3);
    expect(tracker.region()).toEqual(detection);
    await photos.readForVideo(pixels(90), tracker);
    expect(networks.calls.map(([method, how]) => `${method} ${how}`)).toEqual(['readForVideo detector', 'readForVideo tracked']);
  });

  it('keep a reset the page made while a frame was read in the worker (a new source)', async () => {
    let release;
    const networks = fakeNetworks({ hold: new Promise((resolve) => { release = resolve; }) });
    const { photos } = await connected(networks);
    const tracker = new FaceTracker();
    const frame = photos.readForVideo(pixels(90), tracker);
    await new Promise((resolve) => { setTimeout(resolve, 20); });
    tracker.reset();
    release();
    expect((await frame).rigs.mira.smile).toBe(0.5);
    expect(tracker.region()).toBe(null);
    expect(tracker.faces).toBe(0);
  });

  it('pass the networks\' errors on with their own message, and the next call still works', async () => {
    const { photos } = await connected(fakeNetworks());
    await expect(photos.read(pixels(80, 1))).rejects.toThrow(/^pixels: the browser cannot decode this file as an image$/);
    await expect(photos.transfer({ crop: {}, landmarks }, { expressiveness: 3 })).rejects.toThrow(
      /^ExpressionTransfer: expressiveness must be a number from 0 to 2$/,
    );
    expect((await photos.read(pixels(255))).rigs.mira.smile).toBe(1);
  });

  it('fail create() with the message of a network that does not load, and end that worker', async () => {
    const failing = fakeNetworks({ failOpen: new Error('ExpressionTransfer: could not load the transfer network: HTTP 503') });
    const { port1, port2 } = new MessageChannel();
    channels.push(port1, port2);
    port2.start();
    new TransferWorker({
      postMessage: (message) => port2.postMessage(message),
      addEventListener: (type, listener) => port2.addEventListener(type, listener),
      removeEventListener: (type, listener) => port2.removeEventListener(type, listener),
    }, failing.open).listen();
    const worker = new ChannelWorker(port1);
    await expect(WorkerPhotoTransfer.create({ manifest, wasmPaths: WASM_PATHS, start: () => worker })).rejects.toThrow(
      /^ExpressionTransfer: could not load the transfer network: HTTP 503$/,
    );
    expect(worker.terminated).toBe(true);
  });

  it('close(): the networks released, the worker ended, a call still waiting and every later one failed', async () => {
    let release;
    const networks = fakeNetworks({ hold: new Promise((resolve) => { release = resolve; }) });
    const { photos, worker } = await connected(networks);
    const waiting = photos.read(pixels(90));
    await photos.close();
    expect(networks.photos.closed).toBe(true);
    expect(worker.terminated).toBe(true);
    await expect(waiting).rejects.toThrow('WorkerPhotoTransfer: the networks were closed (close())');
    await expect(photos.read(pixels(90))).rejects.toThrow(
      'WorkerPhotoTransfer: read() after the worker ended: WorkerPhotoTransfer: the networks were closed (close())',
    );
    await photos.close();
    release();
  });

  it('fail every waiting call when the worker dies, saying so', async () => {
    let release;
    const { photos, worker } = await connected(fakeNetworks({ hold: new Promise((resolve) => { release = resolve; }) }));
    const waiting = photos.read(pixels(90));
    worker.dispatchEvent(Object.assign(new Event('error'), { message: 'out of memory' }));
    await expect(waiting).rejects.toThrow('WorkerPhotoTransfer: the networks\' worker failed (out of memory); reload the page');
    expect(worker.terminated).toBe(true);
    release();
  });

  it('refuse bad options, a worker that cannot start, and messages out of protocol', async () => {
    await expect(WorkerPhotoTransfer.create({ manifest, wasmPaths: WASM_PATHS, threads: 2 })).rejects.toThrow(
      'WorkerPhotoTransfer: unknown option threads',
    );
    await expect(WorkerPhotoTransfer.create({ wasmPaths: WASM_PATHS })).rejects.toThrow('WorkerPhotoTransfer: give the loaded manifest');
    await expect(WorkerPhotoTransfer.create({ manifest })).rejects.toThrow('WorkerPhotoTransfer: give wasmPaths');
    const noWorker = () => { throw new Error('no Worker here'); };
    await expect(WorkerPhotoTransfer.create({ manifest, wasmPaths: WASM_PATHS, start: noWorker }))
      .rejects.toThrow('WorkerPhotoTransfer: could not start the networks\' worker: no Worker here');

    const replies = [];
    const listeners = [];
    const scope = {
      postMessage: (message) => replies.push(message),
      addEventListener: (type, listener) => listeners.push(listener),
      removeEventListener: (type, listener) => listeners.splice(listeners.indexOf(listener), 1),
    };
    const server = new TransferWorker(scope, fakeNetworks().open);
    server.listen();
    const send = async (message) => {
      await listeners[0]({ data: message });
      return replies.at(-1);
    };
    expect(await send({ id: 1, method: 'read', args: [pixels(9)] })).toEqual({
      id: 1, error: 'TransferWorker: read() before the networks were opened',
    });
    const open = { id: 2, method: 'open', args: [{ manifest: manifest.toJSON(), url: MANIFEST_URL, wasmPaths: WASM_PATHS }] };
    expect(await send(open)).toEqual({ id: 2, result: { cropSize: 48, expressivenessRange: [0, 2] } });
    expect((await send({ ...open, id: 3 })).error).toMatch(/^TransferWorker: open twice/);
    expect(await send({ id: 4, method: 'constructor', args: [] })).toEqual({
      id: 4, error: 'TransferWorker: unknown method "constructor"',
    });
    server.stop();
    expect(listeners).toEqual([]);
  });
});
