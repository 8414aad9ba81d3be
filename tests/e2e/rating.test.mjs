// A whole study against the real server (`exprgen serve` over a fresh SQLite database): created with
// `exprgen study create` from the template, one Prolific session in Chromium's rater page from consent to the
// completion code and the redirect, on a phone-sized screen, answered with clicks and with the number keys;
// then the answers checked in `exprgen study export` and `exprgen study results` and on the results page.
import assert from 'node:assert/strict';
import { execFile } from 'node:child_process';
import { mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { promisify } from 'node:util';
import { after, before, test } from 'node:test';
import { crc32, deflateSync } from 'node:zlib';
import { chromium } from 'playwright-core';

import { CHROMIUM, CHROMIUM_ARGS, EXPRGEN, startServer } from './harness.mjs';

const ADMIN_TOKEN = 'e2e-admin-token-0123456789abcdef';
const ADMIN = { Authorization: `Bearer ${ADMIN_TOKEN}` };
const CODE = 'E2EC0DE9';

let server;
let browser;
let origin;
let databaseDir;

/** A solid-colour RGB PNG of `size` x `size` pixels. */
function png(size, [r, g, b]) {
  const chunk = (type, data) => {
    const length = Buffer.alloc(4);
    length.writeUInt32BE(data.length);
    const body = Buffer.concat([Buffer.from(type), data]);
    const crc = Buffer.alloc(4);
    crc.writeUInt32BE(crc32(body));
    return Buffer.concat([length, body, crc]);
  };
  const header = Buffer.alloc(13);
  header.writeUInt32BE(size, 0);
  header.writeUInt32BE(size, 4);
  header.set([8, 2, 0, 0, 0], 8);
  const row = Buffer.concat([Buffer.from([0]), Buffer.from(Array.from({ length: size }, () => [r, g, b]).flat())]);
  const pixels = deflateSync(Buffer.concat(Array.from({ length: size }, () => row)));
  return Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), chunk('IHDR', header),
    chunk('IDAT', pixels), chunk('IEND', Buffer.alloc(0))]);
}

async function api(method, path, body) {
  const init = { method, headers: { ...ADMIN } };
  if (body instanceof FormData) init.body = body;
  else if (body !== undefined) {
    init.body = JSON.stringify(body);
    init.headers['Content-Type'] = 'application/json';
  }
  const response = await fetch(`${origin}${path}`, init);
  const reply = await response.json();
  assert.ok(response.ok, `${method} ${path}: ${response.status} ${JSON.stringify(reply)}`);
  return reply;
}

// Asynchronous, never execFileSync: a command that blocked this process for longer than the server keeps an
// idle connection open (5 s, a slow start of Python on a busy machine) left fetch a pooled connection the
// server had closed meanwhile, and the next POST failed ("fetch failed").
const execFileAsync = promisify(execFile);

/** `exprgen ARGS...`: its output. */
async function exprgen(...args) {
  return (await execFileAsync(EXPRGEN, args, { encoding: 'utf8' })).stdout;
}

/** `exprgen study ACTION ...` against the test server, with the admin token from a file; its output. */
async function studyCli(...args) {
  const tokenFile = join(databaseDir, 'admin.token');
  writeFileSync(tokenFile, ADMIN_TOKEN);
  const env = { ...process.env };
  delete env.EXPRGEN_ADMIN_TOKEN;
  return (await execFileAsync(EXPRGEN, ['study', ...args, '--server', origin, '--token-file', tokenFile],
    { encoding: 'utf8', env })).stdout;
}

before(async () => {
  databaseDir = mkdtempSync(join(tmpdir(), 'exprgen-rating-e2e-'));
  server = await startServer({
    page: 'rate.html',
    env: { EXPRGEN_ADMIN_TOKEN: ADMIN_TOKEN, DATABASE_URL: `sqlite:///${databaseDir}/e2e.sqlite3` },
  });
  ({ origin } = server);
  browser = await chromium.launch({ executablePath: CHROMIUM, args: CHROMIUM_ARGS });
});

after(async () => {
  await browser?.close();
  server?.stop();
  if (databaseDir) rmSync(databaseDir, { recursive: true, force: true });
});

test('a whole Prolific session on a phone: consent, instructions, every question, a reload, code, redirect', async () => {
  const settings = Object.entries({
    title: 'E2E study', instructions: 'Pick what you see.', consent_text: 'I agree to take part in this test.',
    ratings_per_stimulus: 1, stimuli_per_rater: 2, attention_check_every: 1, completion_code: CODE,
    prompt: 'Please select surprise.',
  }).reduce((text, [name, value]) => text.replace(new RegExp(`^${name} = .*$`, 'm'), `${name} = ${JSON.stringify(value)}`),
    await exprgen('study', 'template'));
  writeFileSync(join(databaseDir, 'study.toml'), settings);
  const created = await studyCli('create', join(databaseDir, 'study.toml'));
  const study = { id: Number(/^study (\d+) created \(open\)/.exec(created)[1]) };
  assert.match(created, new RegExp(`Prolific: ${origin}/rate.html\\?study=${study.id}&PROLIFIC_PID=`));
  const form = new FormData();
  form.append('human_image', new Blob([png(32, [220, 180, 150])], { type: 'image/png' }), 'face.png');
  form.append('renders', new Blob([png(32, [40, 90, 200])], { type: 'image/png' }), 'exprgen.png');
  form.append('renders', new Blob([png(32, [40, 200, 90])], { type: 'image/png' }), 'geometric.png');
  form.append('render_info', JSON.stringify([
    { character: 'mira', method: 'exprgen', rig: { browDown_L: 0.4 } },
    { character: 'mira', method: 'geometric', rig: { browDown_L: 0.2 } },
  ]));
  form.append('consent', JSON.stringify({ subject: 'p-1', given_at: '2026-12-01T09:00:00Z', scope: 'studies',
    document: 'consent v1' }));
  form.append('source', 'e2e');
  form.append('known_label', 'anger');
  await api('POST', `/api/studies/${study.id}/stimuli`, form);

  const page = await browser.newPage({ viewport: { width: 390, height: 844 }, isMobile: true, hasTouch: true });
  const errors = [];
  page.on('pageerror', (error) => errors.push(error.message));
  const imageLoads = [];
  page.on('request', (request) => {
    if (request.url().includes('/images/')) imageLoads.push(new URL(request.url()).pathname);
  });
  let redirectedTo = null;
  await page.route('https://app.prolific.com/**', (route) => {
    redirectedTo = route.request().url();
    return route.fulfill({ status: 200, contentType: 'text/html', body: '<p>Prolific</p>' });
  });
  await page.goto(`${origin}/rate.html?study=${study.id}&PROLIFIC_PID=e2erater&STUDY_ID=st1&SESSION_ID=se1`);

  await page.getByText('I agree to take part in this test.').waitFor();
  await page.click('[data-action="agree"]');
  await page.getByText('Pick what you see.').waitFor();
  await page.click('[data-action="begin"]');

  const seen = [];
  for (let index = 0; index < 7; index += 1) {
    if (index === 2) {
      // A reload in the middle: the tab's session key resumes the same session at the same question.
      await page.reload();
      await page.click('[data-action="agree"]');
      await page.click('[data-action="begin"]');
    }
    const task = page.locator(`.rating-task[data-kind]`);
    await page.waitForFunction((done) => document.querySelector('.rating-progress')?.dataset.done === String(done),
      index);
    await task.locator('button').first().waitFor();
    const kind = await task.getAttribute('data-kind');
    const roles = await task.locator('img').evaluateAll((images) => images.map((image) => image.dataset.role));
    await page.waitForFunction(() => [...document.querySelectorAll('.rating-task img')].every((i) => i.complete
      && i.naturalWidth === 32));
    seen.push([kind, roles.join('+')]);
    assert.equal(await page.locator('.rating-progress').getAttribute('data-total'), '7');
    if (kind === 'closeness') {
      // On a phone the two images stack: the person above the character, both inside the screen's width.
      const human = await task.locator('img[data-role="human"]').boundingBox();
      const character = await task.locator('img[data-role="character"]').boundingBox();
      assert.ok(character.y >= human.y + human.height, 'the images stack on a phone');
      assert.ok(human.x >= 0 && human.x + human.width <= 390, 'the image fits the phone');
      await page.keyboard.press('4'); // keyboard shortcut: the fourth option, closeness 4
    } else if (kind === 'attention') {
      await task.locator('button[data-value="surprise"]').click();
    } else {
      await task.locator(`button[data-value="${kind === 'human_label' ? 'anger' : 'joy'}"]`).tap();
    }
  }
  assert.deepEqual(seen, [
    ['character_label', 'character'], ['human_label', 'human'], ['closeness', 'human+character'], ['attention', ''],
    ['character_label', 'character'], ['human_label', 'human'], ['closeness', 'human+character'],
  ]);
  // Each image is loaded once per assignment (the reload in the middle loads the first one's again).
  assert.equal(imageLoads.length, 6, imageLoads.join(' '));
  assert.equal(new Set(imageLoads).size, 4);
  await page.locator('.rating-code strong').waitFor();
  assert.equal(await page.locator('.rating-code strong').textContent(), CODE);
  assert.equal(await page.locator('.rating-progress').getAttribute('data-done'), '7');
  await page.waitForURL('https://app.prolific.com/**', { timeout: 15_000 });
  assert.equal(redirectedTo, `https://app.prolific.com/submissions/complete?cc=${CODE}`);
  assert.deepEqual(errors, []);
  await page.close();

  const exported = await api('GET', `/api/studies/${study.id}/responses.json`);
  const answers = exported.responses.map((r) => [r.question, r.label ?? r.closeness]);
  assert.deepEqual(answers, [
    ['character_label', 'joy'], ['human_label', 'anger'], ['closeness', 4],
    ['character_label', 'joy'], ['human_label', 'anger'], ['closeness', 4],
  ]);
  assert.ok(exported.responses.every((r) => r.platform_rater_id === 'e2erater' && !r.excluded));
  assert.deepEqual(exported.attention_checks.map((c) => c.passed), [true]);
  // The same answers through the terminal: the export's file and Table 2's row for anger.
  await studyCli('export', String(study.id), '--out', join(databaseDir, 'answers.csv'));
  const csvRows = readFileSync(join(databaseDir, 'answers.csv'), 'utf8').trim().split('\n');
  assert.equal(csvRows.length, 1 + 6);
  assert.ok(csvRows.slice(1).every((row) => row.includes(',e2erater,') && row.includes(',anger,')), csvRows.join('\n'));
  assert.match(await studyCli('results', String(study.id)), /^ {2}anger +100% \(2\/2\) +0% \(0\/1\) +0% \(0\/1\)$/m);

  // The results page draws those answers and downloads the exports.
  // One context for the researcher's visits: what the page keeps on this device is shared by its tabs.
  const researcher = await browser.newContext({ viewport: { width: 1200, height: 900 }, acceptDownloads: true });
  const results = await researcher.newPage();
  results.on('pageerror', (error) => errors.push(error.message));
  await results.goto(`${origin}/results.html?study=${study.id}`);
  await results.fill('.results-token input', 'wrong-token');
  await results.click('.results-token button');
  await results.getByText('Admin token missing or wrong').waitFor();
  await results.fill('.results-token input', ADMIN_TOKEN);
  await results.click('.results-token button');
  await results.locator('.results-summary').waitFor();
  assert.match(await results.locator('.results-summary').textContent(), /1 raters, 6 answers.*its known label/);
  assert.deepEqual(await results.locator('h2').allTextContents(), ['Recognition accuracy (Table 2)',
    'Person vs. character (Fig. 6)', 'Closeness (Fig. 8)', "Agreement between raters (Krippendorff's alpha)"]);
  assert.deepEqual(await results.locator('.results-table tbody tr', { hasText: 'anger' }).locator('td')
    .allTextContents(), ['100% (2/2)', '0% (0/1)', '0% (0/1)']); // Table 2: the person anger, both characters joy
  assert.match(await results.locator('.results-reading').first().textContent(), /for the person in 100% of 2 answers/);
  // The charts' shapes are found by their tooltips, the <title> Plot gives each.
  const titled = (shape, title) => results.locator(`svg.results-chart ${shape}`,
    { has: results.locator('title', { hasText: title }) });
  const humanBar = titled('rect', /^Human, anger: 2\/2$/); // the person: anger, 2 of 2
  const yRange = await results.locator('figure', { has: humanBar }).evaluate((figure) => figure.scale('y').range);
  assert.equal(Number(await humanBar.getAttribute('height')), yRange[0] - yRange[1]); // the whole 0-100% range
  assert.equal(await titled('rect', /^ExprGen, anger: 0\/1$/).getAttribute('height'), '0'); // the character: joy
  const cellsOfOne = await titled('rect', /^person \w+, character \w+: 1$/).locator('title').allTextContents();
  assert.deepEqual(cellsOfOne, ['person anger, character joy: 1', 'person anger, character joy: 1']); // per method
  assert.equal(await titled('circle', /^(ExprGen|Geometric), anger: 4\.00 \(n = 1\)$/).count(), 2);
  const [download] = await Promise.all([results.waitForEvent('download'), results.click('a[data-export="csv"]')]);
  assert.equal(download.suggestedFilename(), `study-${study.id}-responses.csv`);
  // Each figure downloads as a standalone SVG (its legend written in) and as a PNG.
  const [svg] = await Promise.all([results.waitForEvent('download'),
    results.click('a[data-figure="accuracy"][data-format="svg"]')]);
  assert.equal(svg.suggestedFilename(), `study-${study.id}-accuracy-by-known.svg`);
  const svgText = readFileSync(await svg.path(), 'utf8');
  assert.match(svgText, /^<svg[^>]*xmlns="http:\/\/www.w3.org\/2000\/svg"/);
  assert.ok(['Human', 'ExprGen', 'Geometric'].every((label) => svgText.includes(`>${label}</text>`)), svgText);
  const [pngDownload] = await Promise.all([results.waitForEvent('download'),
    results.click('a[data-figure="closeness"][data-format="png"]')]);
  const pngBytes = readFileSync(await pngDownload.path());
  assert.deepEqual([...pngBytes.subarray(1, 4)], [...Buffer.from('PNG')]);
  assert.ok(pngBytes.readUInt32BE(16) === 1440, `a PNG at twice the chart's 720 px, not ${pngBytes.readUInt32BE(16)}`);

  // By the raters' majority label of the person (anger here, as known): the same figures, the address keeps it.
  await results.check('input[name="by"][value="majority"]');
  await results.getByText("classed by the raters' majority label of the person").waitFor();
  assert.equal(new URL(results.url()).searchParams.get('by'), 'majority');
  assert.match(await results.locator('.results-reading').first().textContent(), /how far raters agree/);

  // Remembered on this device: a later visit shows the results without asking; forgetting asks again.
  await results.check('input[name="remember"]');
  await results.click('.results-token button[type="submit"]');
  await results.locator('.results-summary').waitFor();
  const later = await researcher.newPage();
  await later.goto(`${origin}/results.html?study=${study.id}`);
  await later.locator('.results-summary').waitFor();
  await later.click('text=Forget token');
  await later.reload();
  await later.locator('.results-token input[name="token"]').waitFor();
  assert.equal(await later.locator('.results-summary').count(), 0);
  await later.close();
  assert.deepEqual(errors, []);
  await researcher.close();
});

test("a paused study turns new raters away before consent; an empty study's results say what each figure needs",
  async () => {
    const study = await api('POST', '/api/studies', {
      title: 'Paused study', instructions: 'Pick.', consent_text: 'I agree.', ratings_per_stimulus: 1,
      stimuli_per_rater: 1, completion_code: CODE,
    });
    const paused = await api('PATCH', `/api/studies/${study.id}`, { status: 'paused' });
    assert.equal(paused.status, 'paused');
    const page = await browser.newPage();
    const errors = [];
    page.on('pageerror', (error) => errors.push(error.message));
    await page.goto(`${origin}/rate.html?study=${study.id}&participant=late`);
    await page.getByText('This study is paused: it takes no new participants just now.').waitFor();
    assert.equal(await page.locator('[data-action="agree"]').count(), 0);

    await page.goto(`${origin}/results.html?study=${study.id}`);
    await page.fill('.results-token input[name="token"]', ADMIN_TOKEN);
    await page.click('.results-token button[type="submit"]');
    await page.locator('.results-note').first().waitFor();
    const notes = await page.locator('.results-note').allTextContents();
    assert.equal(notes.length, 4);
    assert.ok(notes.every((note) => note.startsWith('No answers yet')), notes.join(' | '));
    assert.equal(await page.locator('svg.results-chart').count(), 0); // no empty axes
    assert.deepEqual(errors, []);
    await page.close();
  });
