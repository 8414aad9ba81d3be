// How fast the viewer reads a face in Chromium (software WebGL, onnxruntime-web's WASM on one thread): the
// milliseconds from a photo handed to the photo panel to its `transfer` event (face pipeline with landmarks
// and the transfer network; the first photo also loads the networks, about 20 MB from the local server, as
// the widget's first picture does), the camera's frames read a second (Chromium's fake camera playing the
// same photo), and how long a video of the photo takes to read through and how many of its frames are read
// (a WebM Chromium records in the page), with one character on the page and with all of them. For the
// photos and the camera's frames, where the time goes: each stage in the page, median and 95th percentile
// (`timings` of the photo panel's `transfer` events: decode the picture to pixels, detect, face mesh, align
// the crop, transfer network; `other`, the rest of a photo's time in the panel; `render`, one character's
// frame drawn, timed around its stage's render(); the "Reads as" readouts done meanwhile). The page's main
// thread idle, while the camera runs and while the photos are read: the interval between its animation
// frames (median, p95, longest) and its long tasks (busy over 50 ms at a stretch), how many and their ms a
// second; and the same with the characters animating to new rigs and no picture read (the renders alone).
// Then the peers on the same photo in the same Chromium (benchmarks/browser_peers.mjs): @vladmandic/face-api
// and @vladmandic/human, each photo's milliseconds from its file to an expression, and each against ExprGen's.
//
//     node benchmarks/browser_transfer.mjs [--rounds 20] [--seconds 10]
//
// Needs `npm start` or `npm test` to have installed everything, and ../shared/data (the test photo is made
// from its in-the-wild test set by tests/python/viewer_photos.py).
import { readFileSync, rmSync } from 'node:fs';
import { join } from 'node:path';
import { parseArgs } from 'node:util';
import { chromium } from 'playwright-core';

import { CHROMIUM, CHROMIUM_ARGS, makeTestPhotos, recordWebm, startServer } from '../tests/e2e/harness.mjs';
import { timePeers } from './browser_peers.mjs';

const { values } = parseArgs({ options: { rounds: { type: 'string', default: '20' }, seconds: { type: 'string', default: '10' } } });
const rounds = Number(values.rounds);
const seconds = Number(values.seconds);

const quantile = (list, q) => [...list].sort((a, b) => a - b)[Math.min(list.length - 1, Math.floor(list.length * q))];
const median = (list) => quantile(list, 0.5);
const STAGES = ['decode', 'detect', 'landmarks', 'align', 'transfer', 'other', 'render'];

/** One line per stage: median and p95 in ms, and over how many of the reads it ran when not all. */
function breakdown(timings, reads) {
  return STAGES.filter((stage) => timings[stage]?.length).map((stage) => {
    const list = timings[stage];
    const count = stage !== 'render' && list.length !== reads ? ` (${list.length} of ${reads})` : '';
    return `      ${stage.padEnd(9)} ${median(list).toFixed(1).padStart(6)} ms median, ${quantile(list, 0.95).toFixed(1).padStart(6)} p95${count}`;
  }).join('\n');
}

/** In the page: every stage's milliseconds of the `transfer` events and the stages' renders, until stop(). */
function collectTimings() {
  const viewer = window.exprgenViewer;
  const timings = { render: [] };
  const readings = { count: 0 };
  const record = ({ detail }) => {
    for (const [stage, ms] of Object.entries(detail.timings)) (timings[stage] ??= []).push(ms);
  };
  viewer.photos.addEventListener('transfer', record);
  const restore = [...viewer.panels.values()].filter((panel) => panel.stage).flatMap((panel) => {
    const { stage } = panel;
    const render = stage.render;
    stage.render = (...args) => {
      const began = performance.now();
      render.apply(stage, args);
      timings.render.push(performance.now() - began);
    };
    const showReading = panel.showReading;
    panel.showReading = (...args) => {
      if (args[0]) readings.count += 1; // null hides a stale reading
      return showReading.apply(panel, args);
    };
    return [() => { delete stage.render; }, () => { delete panel.showReading; }];
  });
  window.exprgenTimings = { timings, readings, stop: () => {
    viewer.photos.removeEventListener('transfer', record);
    restore.forEach((undo) => undo());
  } };
}

/**
 * In the page: watches the main thread until the returned function is called, which gives the intervals
 * between animation frames (ms) and the long tasks meanwhile (the main thread busy for over 50 ms at a
 * stretch, which no frame can interrupt; their ms).
 */
function watchMainThread() {
  const intervals = [];
  const longTasks = [];
  const observer = new PerformanceObserver((list) => longTasks.push(...list.getEntries().map((entry) => entry.duration)));
  observer.observe({ type: 'longtask' });
  let last = performance.now();
  let watching = true;
  const frame = (now) => {
    intervals.push(now - last);
    last = now;
    if (watching) requestAnimationFrame(frame);
  };
  requestAnimationFrame(frame);
  return () => {
    watching = false;
    longTasks.push(...observer.takeRecords().map((entry) => entry.duration));
    observer.disconnect();
    return { intervals, longTasks };
  };
}

/** In the page: watchMainThread() over `seconds`. */
async function frameIntervals(seconds) {
  const stop = window.exprgenWatchMainThread();
  await new Promise((resolve) => setTimeout(resolve, seconds * 1000));
  return stop();
}

/**
 * In the page: watchMainThread() over `seconds` while every character animates to a new rig every 150 ms,
 * with no picture read: what the renders alone cost the page. The characters go back to rest after.
 */
async function animatingIntervals(seconds) {
  const panels = [...window.exprgenViewer.panels.values()].filter((panel) => panel.stage);
  let step = 0;
  const timer = setInterval(() => {
    step += 1;
    for (const panel of panels) {
      const rig = Object.fromEntries(Object.keys(panel.model.getRig()).map((name) => [name, (step % 2) * ((step * name.length) % 7) / 8]));
      panel.animateTo(rig);
    }
  }, 150);
  const thread = await window.exprgenFrameIntervals(seconds);
  clearInterval(timer);
  await Promise.all(panels.map((panel) => panel.animateTo({})));
  return thread;
}

/** One line of the page's frame interval and long tasks over `seconds` of watchMainThread(). */
function mainThread({ intervals, longTasks }, seconds) {
  const busy = longTasks.reduce((sum, ms) => sum + ms, 0);
  return `${median(intervals).toFixed(1)} ms median (p95 ${quantile(intervals, 0.95).toFixed(1)}, longest `
    + `${Math.max(...intervals).toFixed(0)}), ${longTasks.length} long tasks, ${(busy / seconds).toFixed(0)} ms of them a second`;
}

const photos = makeTestPhotos();
let server;
let browser;
try {
  server = await startServer({ ready: '/models/manifest.json' });
  const { origin } = server;
  browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: [...CHROMIUM_ARGS, '--use-fake-device-for-media-stream', `--use-file-for-fake-video-capture=${join(photos, 'one-face.y4m')}`],
  });
  const photo = readFileSync(join(photos, 'one-face.png')).toString('base64');
  console.log(`Chromium, software WebGL, onnxruntime-web WASM; ${rounds} photos, ${seconds} s of camera`);
  const photoMedians = {};
  for (const query of ['?characters=mira', '']) {
    const context = await browser.newContext({ permissions: ['camera'] });
    // The page's measuring helpers, for the evaluate()s below.
    await context.addInitScript(`window.exprgenCollectTimings = ${collectTimings}; window.exprgenWatchMainThread = ${watchMainThread}; window.exprgenFrameIntervals = ${frameIntervals};`);
    const page = await context.newPage();
    await page.goto(`${origin}/${query}`);
    await page.waitForFunction(() => window.exprgenViewer?.photos);
    await page.evaluate(() => window.exprgenViewer.ready);
    const threads = await page.evaluate(() => ({ isolated: self.crossOriginIsolated, cores: navigator.hardwareConcurrency }));
    const [first, times, photoThread, readAs] = await page.evaluate(async ([base64, count]) => {
      const file = new File([Uint8Array.from(atob(base64), (char) => char.charCodeAt(0))], 'face.png', { type: 'image/png' });
      const { photos: panel } = window.exprgenViewer;
      const loading = performance.now();
      await panel.open(file); // the first loads the networks
      const firstMs = performance.now() - loading;
      window.exprgenCollectTimings();
      const stop = window.exprgenWatchMainThread();
      const list = [];
      let detail;
      for (let i = 0; i < count; i += 1) {
        const began = performance.now();
        detail = await panel.open(file);
        list.push(performance.now() - began);
      }
      const [top] = Object.entries(detail.expression).sort((a, b) => b[1] - a[1]);
      return [firstMs, list, stop(), top[0]];
    }, [photo, rounds]);
    const photoTimings = await page.evaluate(() => {
      const { timings, readings, stop } = window.exprgenTimings;
      stop();
      return { ...timings, readings: readings.count };
    });
    photoTimings.other = times.map((ms, i) => ms - STAGES.slice(0, 5).reduce((sum, stage) => sum + (photoTimings[stage]?.[i] ?? 0), 0));
    const idleSeconds = Math.min(seconds, 3);
    const idle = await page.evaluate((duration) => window.exprgenFrameIntervals(duration), idleSeconds);
    const animating = await page.evaluate(animatingIntervals, idleSeconds);
    const { frames, cameraTimings, live } = await page.evaluate(async (duration) => {
      const { photos: panel } = window.exprgenViewer;
      let count = 0;
      panel.addEventListener('transfer', () => { count += 1; });
      await panel.startCamera();
      await new Promise((resolve) => setTimeout(resolve, 1000)); // the first frames
      const before = count;
      window.exprgenCollectTimings();
      const thread = await window.exprgenFrameIntervals(duration);
      const { timings, readings, stop } = window.exprgenTimings;
      stop();
      panel.stopCamera();
      return { frames: count - before, cameraTimings: { ...timings, readings: readings.count }, live: thread };
    }, seconds);
    const webm = await recordWebm(page, readFileSync(join(photos, 'one-face.png')), seconds);
    const video = await page.evaluate(async (base64) => {
      const file = new File([Uint8Array.from(atob(base64), (char) => char.charCodeAt(0))], 'face.webm', { type: 'video/webm' });
      const began = performance.now();
      const end = await window.exprgenViewer.photos.open(file);
      return { ...end, ms: performance.now() - began };
    }, webm.toString('base64'));
    const characters = query ? 'one character' : 'every character';
    photoMedians[characters] = median(times);
    console.log(`  ${characters}: the first photo ${first.toFixed(0)} ms, then a photo ${median(times).toFixed(0)} ms `
      + `(median; fastest ${Math.min(...times).toFixed(0)}; read as ${readAs}), camera ${(frames / seconds).toFixed(1)} frames read a second; `
      + `a ${video.duration.toFixed(1)} s video read in ${(video.ms / 1000).toFixed(1)} s, ${video.frames} of its `
      + `${video.videoFrames} frames`);
    console.log(`    onnxruntime-web: crossOriginIsolated ${threads.isolated}, ${threads.cores} cores`);
    console.log(`    a photo, by stage (${times.length} photos; ${photoTimings.readings} "Reads as" readouts meanwhile):`);
    console.log(breakdown(photoTimings, times.length));
    const cameraReads = cameraTimings.landmarks?.length ?? 0;
    console.log(`    a camera frame, by stage (${cameraReads} frames; ${cameraTimings.readings} "Reads as" readouts meanwhile):`);
    console.log(breakdown(cameraTimings, cameraReads));
    console.log('    the page\'s main thread: frame interval and long tasks (over 50 ms)');
    console.log(`      idle       ${mainThread(idle, idleSeconds)}`);
    console.log(`      animating  ${mainThread(animating, idleSeconds)} (no picture read)`);
    console.log(`      camera     ${mainThread(live, seconds)}`);
    console.log(`      photos     ${mainThread(photoThread, times.reduce((sum, ms) => sum + ms, 0) / 1000)}`);
    await context.close();
  }
  console.log(`the peers, the same photo in the same Chromium (${rounds} photos each, after one to warm up):`);
  for (const peer of await timePeers(browser, readFileSync(join(photos, 'one-face.png')), rounds)) {
    const ratios = Object.entries(photoMedians).map(([characters, ms]) => `${(median(peer.times) / ms).toFixed(1)}x ExprGen's with ${characters}`);
    console.log(`  ${peer.name} ${peer.version} (TensorFlow.js ${peer.backend}): a photo ${median(peer.times).toFixed(0)} ms `
      + `(median; fastest ${Math.min(...peer.times).toFixed(0)}, p95 ${quantile(peer.times, 0.95).toFixed(0)}), read as `
      + `${peer.expression ?? 'no face'}; ${ratios.join(', ')}`);
  }
} finally {
  await browser?.close();
  server?.stop();
  rmSync(photos, { recursive: true, force: true });
}
