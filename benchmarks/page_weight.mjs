// What the first visit costs on the wire: the viewer opened fresh (an empty cache) in Chromium, a photo handed
// to it as soon as its photo panel exists, and every response counted until the network is quiet: the bytes
// as sent (Playwright's request sizes: headers and body, compressed where the server compressed; the page's
// requests and its networks' worker's), by file type
// and in all, those sent before the first rigs, the milliseconds from navigation to the first rigs (the
// photo panel's first `transfer` event), and every URL fetched more than once, with its statuses. Twice: once
// with `Accept-Encoding: identity` (as before the server compressed) and once with Chromium's own header.
//
//     node benchmarks/page_weight.mjs [--characters mira,finn] [--quiet-ms 2000]
//
// Needs `npm start` or `npm test` to have installed everything (the models' compressed variants are made by
// the set-up), and ../shared/data (the test photo comes from tests/python/viewer_photos.py). Issue 27's bar:
// at most 8 MB on the wire and 1.5 s to the first rigs, on loopback.
import { readFileSync, rmSync } from 'node:fs';
import { extname, join } from 'node:path';
import { parseArgs } from 'node:util';
import { chromium } from 'playwright-core';

import { CHROMIUM, CHROMIUM_ARGS, makeTestPhotos, startServer } from '../tests/e2e/harness.mjs';

const { values } = parseArgs({
  options: { characters: { type: 'string', default: '' }, 'quiet-ms': { type: 'string', default: '2000' } },
});
const quietMs = Number(values['quiet-ms']);
const query = values.characters ? `?characters=${values.characters}` : '';

const megabytes = (bytes) => `${(bytes / 1e6).toFixed(2)} MB`;

/**
 * Opens the viewer in a fresh context and hands it the photo; returns every response (url, status, coding,
 * bytes on the wire, when it finished, in the page's milliseconds) and when the first rigs came.
 */
async function visit(browser, origin, photo, acceptEncoding) {
  // Playwright's network events, not a CDP session of the page's: they include the networks' worker's
  // requests (a dedicated worker is a CDP target of its own), and its extra headers reach the worker too.
  const context = await browser.newContext(acceptEncoding ? { extraHTTPHeaders: { 'Accept-Encoding': acceptEncoding } } : {});
  const page = await context.newPage();
  const requests = new Map();
  let lastActivity = Date.now();
  page.on('request', (request) => {
    requests.set(request, { url: request.url(), status: null, coding: 'identity', bytes: 0, done: false });
    lastActivity = Date.now();
  });
  page.on('response', async (response) => {
    const entry = requests.get(response.request());
    if (!entry) return;
    entry.status = response.status();
    entry.fromCache = response.status() === 304;
    entry.coding = (await response.allHeaders())['content-encoding'] ?? 'identity';
  });
  const finish = async (request) => {
    const entry = requests.get(request);
    if (!entry) return;
    const sizes = await request.sizes().catch(() => null);
    entry.bytes = sizes ? sizes.responseHeadersSize + sizes.responseBodySize : 0;
    entry.done = true;
    entry.finishedAt = Date.now();
    lastActivity = Date.now();
  };
  page.on('requestfinished', finish);
  const navigated = Date.now();
  await page.goto(`${origin}/${query}`, { waitUntil: 'commit' });
  await page.waitForFunction(() => window.exprgenViewer?.photos, null, { timeout: 120_000 });
  const firstRigsMs = await page.evaluate(async (base64) => {
    const file = new File([Uint8Array.from(atob(base64), (char) => char.charCodeAt(0))], 'face.png', { type: 'image/png' });
    const { photos } = window.exprgenViewer;
    const first = new Promise((resolve) => {
      photos.addEventListener('transfer', ({ detail }) => { if (detail.rigs) resolve(performance.now()); });
    });
    await window.exprgenViewer.ready;
    await photos.open(file);
    return first;
  }, photo);
  const firstRigsAt = navigated + firstRigsMs;
  while (Date.now() - lastActivity < quietMs || [...requests.values()].some((entry) => !entry.done && entry.status)) {
    await new Promise((resolve) => setTimeout(resolve, 200));
    if (Date.now() - navigated > 180_000) break;
  }
  await context.close();
  return { responses: [...requests.values()].filter((entry) => entry.done), firstRigsMs, firstRigsAt };
}

function report(title, { responses, firstRigsMs, firstRigsAt }) {
  const byType = new Map();
  for (const { url, bytes, coding } of responses) {
    const type = extname(new URL(url).pathname) || '(page)';
    const entry = byType.get(type) ?? { count: 0, bytes: 0, codings: new Set() };
    entry.count += 1;
    entry.bytes += bytes;
    entry.codings.add(coding);
    byType.set(type, entry);
  }
  const total = responses.reduce((sum, { bytes }) => sum + bytes, 0);
  const after = responses.filter(({ finishedAt }) => finishedAt > firstRigsAt);
  const afterBytes = after.reduce((sum, { bytes }) => sum + bytes, 0);
  console.log(`\n${title}`);
  for (const [type, { count, bytes, codings }] of [...byType].sort((a, b) => b[1].bytes - a[1].bytes)) {
    console.log(`  ${type.padEnd(8)} ${String(count).padStart(3)} responses ${megabytes(bytes).padStart(10)}  (${[...codings].join(', ')})`);
  }
  console.log(`  in all   ${String(responses.length).padStart(3)} responses ${megabytes(total).padStart(10)}; `
    + `${megabytes(total - afterBytes)} before the first rigs, ${firstRigsMs.toFixed(0)} ms from navigation to them; `
    + `${after.length} responses (${afterBytes} B) after them`);
  const counts = new Map();
  for (const { url, status, coding, bytes, fromCache } of responses) {
    const list = counts.get(url) ?? [];
    // A revalidation answered 304 shows as a 200 from the cache, with only the headers' bytes.
    list.push(`${status}${fromCache ? ' (cache)' : ''} ${coding} ${bytes} B`);
    counts.set(url, list);
  }
  const repeated = [...counts].filter(([, list]) => list.length > 1);
  console.log(repeated.length ? '  fetched more than once:' : '  every URL fetched once');
  for (const [url, list] of repeated) console.log(`    ${new URL(url).pathname}: ${list.join('; ')}`);
}

const photos = makeTestPhotos();
let server;
let browser;
try {
  server = await startServer({ ready: '/models/manifest.json' });
  browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
  const photo = readFileSync(join(photos, 'one-face.png')).toString('base64');
  console.log(`The viewer /${query}, fresh, one photo to rigs, on loopback (Chromium, software WebGL)`);
  report('Accept-Encoding: identity (nothing compressed)', await visit(browser, server.origin, photo, 'identity'));
  report("Chromium's Accept-Encoding (brotli where the server has it)", await visit(browser, server.origin, photo, null));
} finally {
  await browser?.close();
  server?.stop();
  rmSync(photos, { recursive: true, force: true });
}
