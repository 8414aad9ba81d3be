// The viewer page in Chromium against the real server (`exprgen serve`): every character renders, sliders
// and key poses move the rig and the pixels, a photo or the camera gives every character its face's
// expression, and every way loading can fail ends in a message; and the embeddable widget on another origin.
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, rmSync, writeFileSync } from 'node:fs';
import { createServer as createHttpServer } from 'node:http';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { after, before, describe, test } from 'node:test';
import { chromium } from 'playwright-core';

import { PoseMap } from '../../web/src/rigs/PoseMap.js';
import { CHROMIUM, CHROMIUM_ARGS, EXPRGEN, ROOT, freePort, makeTestPhotos, recordWebm, startServer } from './harness.mjs';

const ROBOT = fileURLToPath(new URL('../shared/assets/third-party/RobotExpressive.glb', `file://${ROOT}`));
const MANIFEST = JSON.parse(readFileSync(`${ROOT}models/manifest.json`, 'utf8'));
const ARKIT = JSON.parse(readFileSync(`${ROOT}core/exprgen_core/arkit.json`, 'utf8'));

/** The generator's ARKit head at Mira's rig, as core/exprgen_core/arkit.json maps it: each shape its controls' sum. */
function arkitShapes(mira) {
  return Object.fromEntries(Object.entries(ARKIT.shapes).map(([shape, { from }]) => [shape,
    Math.min(1, Math.max(0, Object.entries(from).reduce((sum, [control, factor]) => sum + factor * mira[control], 0)))]));
}
// Software WebGL draws four characters slowly; loading them all takes seconds, not milliseconds.
const LOAD_TIMEOUT_MS = 60_000;

let server;
let browser;
let origin;
// Photos with faces of the research test set (never committed; tests/python/viewer_photos.py), one of them
// also as the video that Chromium's fake camera plays.
let photos;

before(async () => {
  photos = makeTestPhotos();
  server = await startServer({ ready: '/models/manifest.json' });
  ({ origin } = server);
  // A page gets the camera only where its context is given the permission.
  browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: [...CHROMIUM_ARGS, '--use-fake-device-for-media-stream', `--use-file-for-fake-video-capture=${join(photos, 'one-face.y4m')}`],
  });
});

after(async () => {
  await browser?.close();
  server?.stop();
  if (photos) rmSync(photos, { recursive: true, force: true });
});

/** A fresh page on the viewer, with `route` applied before it loads, once every panel has settled. */
async function openViewer(query = '', { route } = {}) {
  const page = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  const errors = [];
  page.on('pageerror', (error) => errors.push(error.message));
  if (route) await route(page);
  await page.goto(`${origin}/${query}`);
  await page.waitForFunction(() => window.exprgenViewer !== undefined);
  await page.evaluate(() => window.exprgenViewer.ready);
  page.errors = errors;
  return page;
}

const panel = (page, key) => page.locator(`.character-panel[data-character="${key}"]`);

/**
 * Opens a glTF file by `open` (a picker, a drop, a sample) and waits until the file panel shows it: the
 * last file's panel stays on screen, ready, while the new file loads.
 */
async function openModelFile(page, open) {
  const last = await page.evaluateHandle(() => window.exprgenViewer.panel('file') ?? null);
  await open();
  await page.waitForFunction(
    (previous) => {
      const shown = window.exprgenViewer.panel('file');
      return shown !== undefined && shown !== previous && shown.state === 'ready';
    },
    last,
    { timeout: LOAD_TIMEOUT_MS },
  );
  await last.dispose();
}

/** In a page or a worker: the URLs it fetched (Resource Timing, each context its own). */
const resourceNames = () => performance.getEntriesByType('resource').map((entry) => entry.name);

/** The networks' and onnxruntime's files among fetched URLs, as sorted paths. */
const networkFiles = (urls) => urls.filter((url) => /\.onnx$|\/ort-wasm/.test(url)).map((url) => new URL(url).pathname).sort();

/** Waits until the panel has drawn whatever was asked of it (two animation frames). */
function settle(page) {
  return page.evaluate(() => new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve))));
}

/** RGBA pixels of what the panel's canvas shows on screen (a screenshot, decoded in the page). */
/**
 * A PNG's pixels, decoded by the page's browser: { width, height, rgba } with rgba a Buffer. They come back as
 * base64, not as an array of numbers, which for a 1024 px picture took a minute to pass through the protocol.
 */
async function pngPixels(page, png) {
  const { width, height, base64 } = await page.evaluate(async (encoded) => {
    const bitmap = await createImageBitmap(await (await fetch(`data:image/png;base64,${encoded}`)).blob());
    const context = new OffscreenCanvas(bitmap.width, bitmap.height).getContext('2d');
    context.drawImage(bitmap, 0, 0);
    const { data } = context.getImageData(0, 0, bitmap.width, bitmap.height);
    const url = await new Promise((resolve) => {
      const reader = new FileReader();
      reader.onload = () => resolve(reader.result);
      reader.readAsDataURL(new Blob([data]));
    });
    return { width: bitmap.width, height: bitmap.height, base64: url.slice(url.indexOf(',') + 1) };
  }, png.toString('base64'));
  return { width, height, rgba: Buffer.from(base64, 'base64') };
}

async function canvasPixels(page, key) {
  return (await pngPixels(page, await panel(page, key).locator('canvas').screenshot())).rgba;
}

function luminanceVariance(rgba) {
  let sum = 0;
  let squares = 0;
  const count = rgba.length / 4;
  for (let i = 0; i < rgba.length; i += 4) {
    const y = 0.2126 * rgba[i] + 0.7152 * rgba[i + 1] + 0.0722 * rgba[i + 2];
    sum += y;
    squares += y * y;
  }
  const mean = sum / count;
  return squares / count - mean * mean;
}

function changedPixels(a, b) {
  assert.equal(a.length, b.length);
  let changed = 0;
  for (let i = 0; i < a.length; i += 4) {
    if (Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]) > 12) changed += 1;
  }
  return changed;
}

/** The weight of morph target `name` on the first mesh that has it: what the GPU draws with. */
function morphWeight(page, key, name) {
  return page.evaluate(
    ([panelKey, parameter]) => {
      const { model } = window.exprgenViewer.panel(panelKey);
      const mesh = model.morphMeshes.find((candidate) => parameter in candidate.morphTargetDictionary);
      return mesh.morphTargetInfluences[mesh.morphTargetDictionary[parameter]];
    },
    [key, name],
  );
}

// Mira's head as a file of the user's own with ARKit's names: each of her controls that alone drives an ARKit
// shape (core/exprgen_core/arkit.json) takes that shape's name, in the spellings files use; her description
// is removed, so the viewer meets a foreign rig. Her two inner-brow controls share one shape and keep their
// own names (not ARKit's: they stay still).
const ARKIT_NAMES = {
  browDown_L: 'browDownLeft', browDown_R: 'browDown_R', browOuterUp_L: 'browOuterUpLeft', browOuterUp_R: 'BrowOuterUpRight',
  eyeWide_L: 'eyeWideLeft', eyeWide_R: 'eyeWideRight', eyeClose_L: 'eyeBlink_L', eyeClose_R: 'eyeBlink_R',
  eyeSquint_L: 'eyeSquintLeft', eyeSquint_R: 'eyeSquintRight', cheekRaise_L: 'cheekSquintLeft', cheekRaise_R: 'cheekSquintRight',
  noseWrinkle_L: 'noseSneerLeft', noseWrinkle_R: 'noseSneerRight', upperLipRaise_L: 'mouthUpperUpLeft',
  upperLipRaise_R: 'mouthUpperUpRight', lipCornerPull_L: 'mouthSmile_L', lipCornerPull_R: 'mouthSmile_R',
  lipCornerDepress_L: 'mouthFrownLeft', lipCornerDepress_R: 'mouthFrownRight', lipStretch_L: 'mouthStretchLeft',
  lipStretch_R: 'mouthStretchRight', lipPucker: 'mouthPucker', lipPress: 'mouthPressLeft',
  lowerLipDepress: 'mouthLowerDownLeft', chinRaise: 'mouthShrugLower', jawOpen: 'jawOpen',
};

// Pose maps of RobotExpressive's own morphs, as the viewer saves them: one for it, one for another rig.
const ROBOT_POSES = { anger: { Angry: 1 }, surprise: { Surprised: 1 }, sadness: { Sad: 0.8 }, joy: { Surprised: 0.4 } };
const ROBOT_MAPS = {
  robot: { format: 'exprgen-pose-map/1', primary: 'mira', parameters: ['Angry', 'Surprised', 'Sad'], poses: ROBOT_POSES },
  other: { format: 'exprgen-pose-map/1', primary: 'mira', parameters: ['Happy'], poses: { joy: { Happy: 1 } } },
};

/** Mira's VRM 1.0 file without its humanoid: a file that says it is a VRM but holds no avatar three-vrm reads. */
function brokenVrm() {
  const vrm = readFileSync(`${ROOT}models/avatars/mira.vrm`);
  const jsonLength = vrm.readUInt32LE(12);
  const json = JSON.parse(vrm.subarray(20, 20 + jsonLength).toString('utf8'));
  delete json.extensions.VRMC_vrm.humanoid;
  const text = Buffer.from(JSON.stringify(json).padEnd(jsonLength, ' '), 'utf8');
  assert.equal(text.length, jsonLength);
  return Buffer.concat([vrm.subarray(0, 20), text, vrm.subarray(20 + jsonLength)]);
}

/** The bytes of Mira's .glb renamed by ARKIT_NAMES (a GLB: header, JSON chunk, binary chunk). */
function arkitHead() {
  const glb = readFileSync(`${ROOT}models/characters/mira.glb`);
  const jsonLength = glb.readUInt32LE(12);
  const json = JSON.parse(glb.subarray(20, 20 + jsonLength).toString('utf8'));
  for (const scene of json.scenes) delete scene.extras;
  const face = json.meshes.find((mesh) => mesh.extras?.targetNames);
  face.extras.targetNames = face.extras.targetNames.map((name) => ARKIT_NAMES[name] ?? name);
  const text = Buffer.from(JSON.stringify(json), 'utf8');
  const padded = Buffer.concat([text, Buffer.alloc((4 - (text.length % 4)) % 4, 0x20)]);
  const binary = glb.subarray(20 + jsonLength);
  const header = Buffer.alloc(20);
  header.write('glTF', 0, 'ascii');
  header.writeUInt32LE(2, 4);
  header.writeUInt32LE(20 + padded.length + binary.length, 8);
  header.writeUInt32LE(padded.length, 12);
  header.write('JSON', 16, 'ascii');
  return Buffer.concat([header, padded, binary]);
}

// Fourteen tests on one page. The timeout guards against a hang; speed is measured in benchmarks/.
describe('viewer page', { timeout: 10 * LOAD_TIMEOUT_MS }, () => {
  test('shows every character of the manifest, each drawn (not a blank canvas)', async () => {
    const page = await openViewer();
    const names = MANIFEST.characters.map((entry) => entry.name);
    assert.deepEqual(await page.locator('.character-panel').evaluateAll((panels) => panels.map((p) => p.dataset.character)), names);
    for (const name of names) {
      assert.equal(await panel(page, name).getAttribute('data-state'), 'ready', `${name} did not load`);
      const variance = luminanceVariance(await canvasPixels(page, name));
      // A flat backdrop has a variance near 0; a face on it has hundreds.
      assert.ok(variance > 100, `${name}'s canvas looks blank (luminance variance ${variance.toFixed(1)})`);
    }
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('?characters= picks characters, in that order', async () => {
    const page = await openViewer('?characters=finn,mira');
    const keys = await page.locator('.character-panel').evaluateAll((panels) => panels.map((p) => p.dataset.character));
    assert.deepEqual(keys, ['finn', 'mira']);
    await page.close();
  });

  test('moving a slider changes the morph weight and the pixels', async () => {
    const page = await openViewer('?characters=mira');
    await settle(page);
    const before = await canvasPixels(page, 'mira');
    assert.equal(await morphWeight(page, 'mira', 'jawOpen'), 0);
    await panel(page, 'mira').locator('input[type=range][name="jawOpen"]').fill('0.9');
    assert.equal(await morphWeight(page, 'mira', 'jawOpen'), 0.9);
    assert.equal(await panel(page, 'mira').locator('input[name="jawOpen"] + output').textContent(), '0.90');
    await settle(page);
    const changed = changedPixels(before, await canvasPixels(page, 'mira'));
    assert.ok(changed > 200, `opening the jaw changed only ${changed} pixels`);
    await page.close();
  });

  test('a key pose button animates smoothly to the pose; reset goes back to rest', async () => {
    const page = await openViewer('?characters=mira');
    const pose = MANIFEST.characters.find((entry) => entry.name === 'mira').keyPoses.find((p) => p.name === 'joy-3');
    const [parameter, target] = Object.entries(pose.rig).sort((a, b) => b[1] - a[1])[0];
    // Click, then read the rig once per frame until the animation ends (read after the panel's own frame).
    const seen = await page.evaluate(
      ([name]) =>
        new Promise((resolve) => {
          const viewerPanel = window.exprgenViewer.panel('mira');
          const values = [];
          const sample = () => {
            values.push(viewerPanel.model.getRig()[name]);
            if (viewerPanel.animator.isAnimating) requestAnimationFrame(sample);
            else resolve(values);
          };
          viewerPanel.element.querySelector('button[data-pose="joy-3"]').click();
          requestAnimationFrame(sample);
        }),
      [parameter],
    );
    const between = seen.filter((value) => value > 0 && value < target);
    assert.ok(between.length > 0, `${parameter} jumped instead of animating: ${seen.join(', ')}`);
    assert.deepEqual([...seen].sort((a, b) => a - b), seen, `${parameter} did not move steadily toward the pose`);
    const rig = await page.evaluate(() => window.exprgenViewer.panel('mira').model.getRig());
    for (const [name, value] of Object.entries(rig)) assert.equal(value, pose.rig[name] ?? 0, name);

    await panel(page, 'mira').locator('button[data-action="reset"]').click();
    await page.waitForFunction(() => !window.exprgenViewer.panel('mira').animator.isAnimating);
    const rest = await page.evaluate(() => window.exprgenViewer.panel('mira').model.getRig());
    assert.ok(Object.values(rest).every((value) => value === 0), 'reset did not return to rest');
    assert.equal(await panel(page, 'mira').locator(`input[name="${parameter}"]`).inputValue(), '0');
    await page.close();
  });

  test('"Save picture" downloads a 1024x1024 PNG of the character as shown; the panel draws on', async () => {
    const page = await openViewer('?characters=mira');
    const save = async () => {
      const [file] = await Promise.all([page.waitForEvent('download'), panel(page, 'mira').locator('.save-picture').click()]);
      assert.equal(file.suggestedFilename(), 'exprgen-mira.png');
      return readFileSync(await file.path());
    };
    const canvasSize = () => page.evaluate(() => {
      const { domElement } = window.exprgenViewer.panel('mira').stage.renderer;
      return [domElement.width, domElement.height];
    });
    const shown = await canvasSize();
    const rest = await pngPixels(page, await save());
    assert.deepEqual([rest.width, rest.height], [1024, 1024]);
    const variance = luminanceVariance(rest.rgba);
    assert.ok(variance > 100, `the picture looks blank (variance ${variance.toFixed(1)})`);

    await panel(page, 'mira').locator('button[data-pose="joy-3"]').click();
    await page.waitForFunction(() => !window.exprgenViewer.panel('mira').animator.isAnimating);
    const joy = await pngPixels(page, await save());
    const changed = changedPixels(rest.rgba, joy.rgba);
    assert.ok(changed > 2000, `the joyful picture differs from the rest one in only ${changed} pixels`);
    // The panel's canvas is back at its size and still shows the character.
    assert.deepEqual(await canvasSize(), shown);
    await settle(page);
    assert.ok(luminanceVariance(await canvasPixels(page, 'mira')) > 100, 'the panel is blank after the picture');
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('a pose says how it reads, as `exprgen perceive` reads `exprgen render`\'s image of it', async () => {
    const scratch = mkdtempSync(join(tmpdir(), 'exprgen-viewer-reading-'));
    try {
      const pose = MANIFEST.characters.find((entry) => entry.name === 'bruno').keyPoses.find((p) => p.name === 'disgust-1');
      writeFileSync(join(scratch, 'rig.json'), JSON.stringify(pose.rig));
      const render = spawnSync(EXPRGEN, ['render', '--character', 'bruno', '--rig', join(scratch, 'rig.json'), '--out', join(scratch, 'pose.png'), '--size', '128'], { encoding: 'utf8' });
      assert.equal(render.status, 0, `exprgen render failed: ${render.stderr}`);
      const perceive = spawnSync(EXPRGEN, ['perceive', '--json', '--character', 'bruno', join(scratch, 'pose.png')], { encoding: 'utf8' });
      assert.equal(perceive.status, 0, `exprgen perceive failed: ${perceive.stderr}`);
      const { expression } = JSON.parse(perceive.stdout);
      const [top, probability] = Object.entries(expression).sort((a, b) => b[1] - a[1])[0];

      const page = await openViewer('?characters=bruno');
      const reading = panel(page, 'bruno').locator('.reading');
      assert.equal(await reading.isVisible(), false, 'a reading before the rig changed');
      await panel(page, 'bruno').locator('button[data-pose="disgust-1"]').click();
      await page.waitForFunction(() => document.querySelector('.reading')?.dataset.expression, null, { timeout: LOAD_TIMEOUT_MS });
      assert.equal(await reading.getAttribute('data-expression'), top);
      const shown = Number(await reading.getAttribute('data-probability'));
      assert.ok(Math.abs(shown - probability) < 2e-3, `${shown} in the page, ${probability} from exprgen perceive`);
      assert.equal(await reading.textContent(), `Reads as ${top} (${Math.round(shown * 100)}%)`);

      // Reset: the reading follows once the rig is back at rest.
      await panel(page, 'bruno').locator('button[data-action="reset"]').click();
      await page.waitForFunction(() => document.querySelector('.reading').dataset.expression === 'neutral', null, { timeout: LOAD_TIMEOUT_MS });
      assert.deepEqual(page.errors, []);
      await page.close();
    } finally {
      rmSync(scratch, { recursive: true, force: true });
    }
  });

  test('dragging a view orbits its camera; reset puts it back', async () => {
    const page = await openViewer('?characters=bolt');
    const cameraPosition = () => page.evaluate(() => window.exprgenViewer.panel('bolt').stage.camera.position.toArray());
    const start = await cameraPosition();
    await settle(page);
    const before = await canvasPixels(page, 'bolt');
    const box = await panel(page, 'bolt').locator('canvas').boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    await page.mouse.down();
    await page.mouse.move(box.x + box.width / 2 + 60, box.y + box.height / 2, { steps: 4 });
    await page.mouse.up();
    const turned = await cameraPosition();
    assert.ok(Math.abs(turned[0] - start[0]) > 0.5, `the camera did not orbit: ${start} -> ${turned}`);
    await settle(page);
    assert.ok(changedPixels(before, await canvasPixels(page, 'bolt')) > 200, 'orbiting did not change the picture');
    await panel(page, 'bolt').locator('button[data-action="reset"]').click();
    const back = await cameraPosition();
    back.forEach((value, axis) => assert.ok(Math.abs(value - start[axis]) < 1e-9, `reset left the camera at ${back}`));
    await page.close();
  });

  test('an unknown character gets a message naming the known ones, the others still load', async () => {
    const page = await openViewer('?characters=mira,nobody');
    const message = panel(page, 'nobody').locator('.message');
    assert.equal(await panel(page, 'nobody').getAttribute('data-state'), 'error');
    assert.match(await message.textContent(), /unknown character "nobody"; known characters: mira, bruno, finn, bolt/);
    assert.ok(await message.isVisible());
    assert.equal(await panel(page, 'nobody').locator('canvas').count(), 0);
    assert.equal(await panel(page, 'mira').getAttribute('data-state'), 'ready');
    await page.close();
  });

  test('a corrupt GLB and a missing GLB each get a message in their panel', async () => {
    const page = await openViewer('?characters=finn,bolt,mira', {
      route: async (target) => {
        await target.route('**/models/characters/finn.glb', (route) =>
          route.fulfill({ status: 200, contentType: 'model/gltf-binary', body: 'glTF, but not really' }),
        );
        await target.route('**/models/characters/bolt.glb', (route) => route.fulfill({ status: 404, body: 'Not Found' }));
      },
    });
    assert.equal(await panel(page, 'finn').getAttribute('data-state'), 'error');
    assert.match(await panel(page, 'finn').locator('.message').textContent(), /^CharacterModel: could not load .*finn\.glb: /);
    assert.equal(await panel(page, 'bolt').getAttribute('data-state'), 'error');
    assert.match(await panel(page, 'bolt').locator('.message').textContent(), /bolt\.glb.*404/);
    assert.equal(await panel(page, 'mira').getAttribute('data-state'), 'ready');
    await page.close();
  });

  test('a manifest that fails to load gets a message', async () => {
    const page = await openViewer('', {
      route: (target) => target.route('**/models/manifest.json', (route) => route.fulfill({ status: 500, body: 'boom' })),
    });
    const panels = page.locator('.character-panel');
    assert.equal(await panels.count(), 1);
    assert.equal(await panels.getAttribute('data-state'), 'error');
    assert.match(await panels.locator('.message').textContent(), /^Manifest: could not fetch \/models\/manifest\.json: HTTP 500/);
    await page.close();
  });

  test('a .glb opened from disk shows its own controls: RobotExpressive, no key poses', async () => {
    const page = await openViewer('?characters=finn');
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles(ROBOT));
    const robot = panel(page, 'file');
    assert.equal(await robot.locator('h2').textContent(), 'RobotExpressive.glb');
    assert.equal(await robot.locator('.subtitle').textContent(), 'Opened from your computer · its morph targets are '
      + 'not ARKit blendshapes: pose it for an expression or more and faces drive it');
    const sliders = await robot.locator('input[type=range]').evaluateAll((inputs) => inputs.map((input) => input.name));
    assert.deepEqual(sliders, ['Angry', 'Surprised', 'Sad']);
    assert.equal(await robot.locator('button[data-pose]').count(), 0);
    await settle(page);
    const variance = luminanceVariance(await canvasPixels(page, 'file'));
    assert.ok(variance > 100, `the robot's canvas looks blank (variance ${variance.toFixed(1)})`);
    await robot.locator('input[name="Surprised"]').fill('1');
    assert.equal(await morphWeight(page, 'file', 'Surprised'), 1);

    // A file that is not glTF is refused with a message, not thrown away silently; the robot stays on screen.
    await page.locator('.model-file-picker input').setInputFiles({ name: 'notes.txt', mimeType: 'text/plain', buffer: Buffer.from('hi') });
    assert.equal(await panel(page, 'file').getAttribute('data-state'), 'ready');
    assert.equal(await page.locator('.file-message').textContent(), '"notes.txt" is not a glTF or VRM file; open a .glb, '
      + '.gltf or .vrm file. RobotExpressive.glb stays on screen.');
    // Named .glb but holding text: refused by what it is, not with the JSON parser's words.
    await page.locator('.model-file-picker input').setInputFiles({ name: 'notes.glb', mimeType: 'model/gltf-binary', buffer: Buffer.from('not a glb') });
    await page.waitForFunction(() => document.querySelector('.file-message').textContent.includes('not a glTF model'), null, { timeout: LOAD_TIMEOUT_MS });
    assert.equal(await page.locator('.file-message').textContent(), 'CharacterModel: the file is not a glTF model (a .glb '
      + 'starts with the bytes "glTF", a .gltf is JSON); open a .glb, .gltf or .vrm file. RobotExpressive.glb stays on screen.');
    assert.equal(await page.locator('.file-message').getAttribute('role'), 'alert');

    // Dropped on the page, the same file opens too.
    await openModelFile(page, () => page.evaluate((base64) => {
      const bytes = Uint8Array.from(atob(base64), (char) => char.charCodeAt(0));
      const transfer = new DataTransfer();
      transfer.items.add(new File([bytes], 'dropped.glb', { type: 'model/gltf-binary' }));
      document.body.dispatchEvent(new DragEvent('dragover', { dataTransfer: transfer, bubbles: true, cancelable: true }));
      document.body.dispatchEvent(new DragEvent('drop', { dataTransfer: transfer, bubbles: true, cancelable: true }));
    }, readFileSync(ROBOT).toString('base64')));
    assert.equal(await panel(page, 'file').locator('h2').textContent(), 'dropped.glb');
    assert.equal(await page.locator('.character-panel[data-character="file"]').count(), 1, 'a new file replaces the last one');

    // Two files opened one after the other: the toolbar says which is opening, and the later one wins even
    // when the earlier finishes loading after it.
    const [opening, shown] = await page.evaluate(async ([robot, head]) => {
      const file = (base64, name) => new File([Uint8Array.from(atob(base64), (char) => char.charCodeAt(0))], name);
      const viewer = window.exprgenViewer;
      const first = viewer.openFile(file(robot, 'first.glb'));
      const second = viewer.openFile(file(head, 'second.glb'));
      const message = document.querySelector('.file-message');
      const said = message.hidden ? null : message.textContent;
      return [said, await Promise.all([first, second])];
    }, [readFileSync(ROBOT).toString('base64'), arkitHead().toString('base64')]);
    assert.equal(opening, 'Opening second.glb…');
    assert.deepEqual(shown, [false, true]);
    assert.equal(await panel(page, 'file').locator('h2').textContent(), 'second.glb');
    assert.equal(await page.locator('.file-message').isHidden(), true);
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('a .glb with ARKit blendshape names follows a photo through Mira\'s rig, with no set-up', async () => {
    const page = await openViewer('?characters=mira');
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles({ name: 'arkit-head.glb', mimeType: 'model/gltf-binary', buffer: arkitHead() }));
    const head = panel(page, 'file');
    const shapes = new Set(Object.values(ARKIT_NAMES)).size;
    assert.equal(await head.locator('.subtitle').textContent(),
      `Opened from your computer · ARKit blendshapes: ${shapes} of its ${shapes} follow the face through Mira's rig`);

    await page.locator('.photo-picker input').setInputFiles(join(photos, 'one-face.png'));
    await page.waitForFunction(() => window.exprgenViewer.photos.state === 'ready', null, { timeout: LOAD_TIMEOUT_MS });
    await page.waitForFunction(
      () => [...window.exprgenViewer.panels.values()].every((viewerPanel) => !viewerPanel.animator.isAnimating),
      null,
      { timeout: LOAD_TIMEOUT_MS },
    );
    const [mira, file] = await page.evaluate(() => ['mira', 'file'].map((key) => window.exprgenViewer.panel(key).model.getRig()));
    const moved = Object.entries(mira).filter(([, value]) => value > 0.05).map(([name]) => name);
    assert.ok(moved.length >= 3, `the photo left Mira near rest: ${JSON.stringify(mira)}`);
    for (const [control, shape] of Object.entries(ARKIT_NAMES)) {
      assert.ok(Math.abs(file[shape] - mira[control]) < 1e-6, `${shape}: ${file[shape]}, Mira's ${control}: ${mira[control]}`);
    }
    assert.deepEqual([file.browInnerUp_L, file.browInnerUp_R], [0, 0], 'names that are not ARKit\'s stay still');
    const [strongest] = moved.sort((a, b) => mira[b] - mira[a]);
    if (ARKIT_NAMES[strongest]) {
      assert.ok(Math.abs(await morphWeight(page, 'file', ARKIT_NAMES[strongest]) - mira[strongest]) < 1e-6, strongest);
    }

    // The generator's head with all 52 of ARKit's shapes: each is its controls' sum, the 21 Mira has none for at 0.
    const before = await page.evaluate(() => window.exprgenViewer.panel('mira').model.getRig());
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles(`${ROOT}models/avatars/arkit-head.glb`));
    assert.equal(await head.locator('.subtitle').textContent(),
      'Opened from your computer · ARKit blendshapes: 31 of its 52 follow the face through Mira\'s rig');
    await page.locator('.photo-picker input').setInputFiles(join(photos, 'two-faces.png'));
    await page.waitForFunction(
      (previous) => JSON.stringify(window.exprgenViewer.panel('mira').model.getRig()) !== JSON.stringify(previous)
        && [...window.exprgenViewer.panels.values()].every((viewerPanel) => !viewerPanel.animator.isAnimating),
      before,
      { timeout: LOAD_TIMEOUT_MS },
    );
    const [miraNow, generated] = await page.evaluate(() => ['mira', 'file'].map((key) => window.exprgenViewer.panel(key).model.getRig()));
    assert.deepEqual(Object.keys(generated), Object.keys(ARKIT.shapes));
    for (const [shape, weight] of Object.entries(arkitShapes(miraNow))) {
      assert.ok(Math.abs(generated[shape] - weight) < 1e-6, `${shape}: ${generated[shape]}, from Mira's rig ${weight}`);
    }
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('a VRM avatar, 1.0 or 0.x, follows a photo by its expressions with no set-up; a broken one is refused', async () => {
    const page = await openViewer('?characters=mira');
    const openAvatar = async (name, buffer = readFileSync(`${ROOT}models/avatars/${name}`)) => {
      await page.locator('.model-file-picker input').setInputFiles({ name, mimeType: 'model/gltf-binary', buffer });
      await page.waitForFunction(() => ['ready', 'error'].includes(window.exprgenViewer.panel('file')?.state), null, { timeout: LOAD_TIMEOUT_MS });
      await settle(page);
    };
    await page.evaluate(() => {
      window.photoTransfers = 0;
      window.exprgenViewer.photos.addEventListener('transfer', () => { window.photoTransfers += 1; });
    });
    const readPhoto = async () => {
      const count = await page.evaluate(() => window.photoTransfers);
      await page.locator('.photo-picker input').setInputFiles(join(photos, 'two-faces.png'));
      await page.waitForFunction((before) => window.photoTransfers > before, count, { timeout: LOAD_TIMEOUT_MS });
      await page.waitForFunction(
        () => [...window.exprgenViewer.panels.values()].every((viewerPanel) => !viewerPanel.animator.isAnimating),
        null,
        { timeout: LOAD_TIMEOUT_MS },
      );
      await settle(page);
    };
    const rigs = () => page.evaluate(() => {
      const viewer = window.exprgenViewer;
      const mira = viewer.panel('mira').model.getRig();
      return { mira, file: viewer.panel('file').model.getRig(), driven: viewer.fileDriver.rigFromPrimary(mira) };
    });
    // The toolbar's sample opens as a file of the user's own would.
    await openModelFile(page, () => page.locator('.sample-avatars button[data-file="mira.vrm"]').click());
    assert.equal(await panel(page, 'file').locator('h2').textContent(), 'mira.vrm');
    await openAvatar('mira.vrm');
    const moves = 'its expressions for anger, disgust, fear, joy, sadness, surprise and its blinkLeft, blinkRight, aa, ou';
    assert.equal(await panel(page, 'file').locator('.subtitle').textContent(),
      `Opened from your computer · VRM 1.0 avatar: ${moves} follow the face through Mira's rig`);
    const sliders = await panel(page, 'file').locator('input[type=range]').evaluateAll((inputs) => inputs.map((input) => input.name));
    for (const expression of ['happy', 'angry', 'sad', 'surprised', 'blink', 'aa', 'disgust', 'fear']) {
      assert.ok(sliders.includes(expression), `no slider for ${expression}: ${sliders}`);
    }
    const rest = await canvasPixels(page, 'file');
    assert.ok(luminanceVariance(rest) > 100, 'the avatar\'s canvas looks blank');
    // "Reads as", on the unseen-character path: the SCNN against the avatar's own rest render.
    const reading = panel(page, 'file').locator('.reading');
    for (const [expression, top] of [['happy', 'joy'], ['surprised', 'surprise']]) {
      await panel(page, 'file').locator(`input[name="${expression}"]`).fill('1');
      await page.waitForFunction((expected) => document.querySelector('.character-panel[data-character="file"] .reading')
        ?.dataset.expression === expected, top, { timeout: LOAD_TIMEOUT_MS });
      assert.match(await reading.textContent(), new RegExp(`^Reads as ${top} \\(\\d+%\\)$`));
      await panel(page, 'file').locator(`input[name="${expression}"]`).fill('0');
    }
    await page.waitForFunction(() => document.querySelector('.character-panel[data-character="file"] .reading')
      ?.dataset.expression === 'neutral', null, { timeout: LOAD_TIMEOUT_MS });

    await readPhoto();
    const vrm1 = await rigs();
    assert.ok(Object.values(vrm1.mira).some((value) => value > 0.05), `the photo left Mira near rest: ${JSON.stringify(vrm1.mira)}`);
    for (const [expression, value] of Object.entries(vrm1.driven)) {
      assert.ok(Math.abs(vrm1.file[expression] - value) < 1e-6, `${expression}: ${vrm1.file[expression]}, driven ${value}`);
    }
    assert.ok(Object.values(vrm1.file).some((value) => value > 0.1), `the avatar stayed at rest: ${JSON.stringify(vrm1.file)}`);
    const changed = changedPixels(rest, await canvasPixels(page, 'file'));
    assert.ok(changed > 200, `the avatar's expression changed ${changed} pixels`);

    // The same avatar as a VRM 0.x file (three-vrm names its presets as 1.0's) follows the same photo alike.
    await openAvatar('mira-vrm0.vrm');
    assert.match(await panel(page, 'file').locator('.subtitle').textContent(), /^Opened from your computer · VRM 0\.x avatar: /);
    await readPhoto();
    const vrm0 = await rigs();
    for (const [expression, value] of Object.entries(vrm1.file)) {
      assert.ok(Math.abs((vrm0.file[expression] ?? Number.NaN) - value) < 1e-6, `${expression}: 0.x ${vrm0.file[expression]}, 1.0 ${value}`);
    }

    // A file that says it is a VRM but has no avatar in it gets the reason; the avatar on screen stays.
    await page.locator('.model-file-picker input').setInputFiles({ name: 'broken.vrm', mimeType: 'model/gltf-binary', buffer: brokenVrm() });
    // The toolbar says it is opening, then why it was refused.
    await page.waitForFunction(() => document.querySelector('.file-message').dataset.state === 'refused', null, { timeout: LOAD_TIMEOUT_MS });
    assert.equal(await page.locator('.file-message').isHidden(), false);
    assert.equal(await page.locator('.file-message').textContent(), 'CharacterModel: the file says it is a VRM (its '
      + 'VRMC_vrm extension), but its avatar could not be read from it (three-vrm found no meta or humanoid). '
      + 'mira-vrm0.vrm stays on screen.');
    assert.equal(await panel(page, 'file').getAttribute('data-state'), 'ready');
    assert.equal(await panel(page, 'file').locator('h2').textContent(), 'mira-vrm0.vrm');
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('a .glb with its own morphs follows faces once posed for a few expressions, kept, saved and loaded', async () => {
    const page = await openViewer('?characters=mira');
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles(ROBOT));
    const robot = panel(page, 'file');
    const status = robot.locator('.pose-teacher-status');
    assert.equal(await status.textContent(), 'No pose yet: faces do not drive it.');
    const rigs = () => page.evaluate(() => ['mira', 'file'].map((key) => window.exprgenViewer.panel(key).model.getRig()));
    const settled = () => page.waitForFunction(
      () => [...window.exprgenViewer.panels.values()].every((viewerPanel) => !viewerPanel.animator.isAnimating),
      null,
      { timeout: LOAD_TIMEOUT_MS },
    );
    await page.evaluate(() => {
      window.photoTransfers = 0;
      window.exprgenViewer.photos.addEventListener('transfer', () => { window.photoTransfers += 1; });
    });
    const photo = async () => {
      const before = await page.evaluate(() => window.photoTransfers);
      await page.locator('.photo-picker input').setInputFiles(join(photos, 'one-face.png'));
      await page.waitForFunction((count) => window.photoTransfers > count, before, { timeout: LOAD_TIMEOUT_MS });
      await settled();
      return rigs();
    };
    const [, unposed] = await photo();
    assert.deepEqual(unposed, { Angry: 0, Surprised: 0, Sad: 0 }, 'with no pose, a face leaves it as it was');

    // Posed as a user would: sliders, then the expression the pose shows.
    const poses = ROBOT_POSES;
    for (const [name, rig] of Object.entries(poses)) {
      for (const parameter of ['Angry', 'Surprised', 'Sad']) await robot.locator(`input[name="${parameter}"]`).fill(String(rig[parameter] ?? 0));
      await robot.locator(`.pose-teacher-classes button[data-class="${name}"]`).click();
    }
    assert.equal(await status.textContent(), 'Poses for anger, surprise, sadness, joy: faces drive it through Mira\'s rig; an expression with no pose leaves it at rest.');
    assert.deepEqual(await robot.locator('.pose-teacher-classes button[aria-pressed="true"]').evaluateAll((buttons) => buttons.map((b) => b.dataset.class)),
      ['anger', 'joy', 'sadness', 'surprise']);
    const [mira, followed] = await photo();
    const primary = MANIFEST.characters.find((entry) => entry.name === 'mira');
    const expected = PoseMap.fit({ primary, parameters: ['Angry', 'Surprised', 'Sad'], poses }).rigFromPrimary(mira);
    for (const [name, value] of Object.entries(expected)) {
      assert.ok(Math.abs(followed[name] - value) < 1e-6, `${name}: ${followed[name]} in the page, ${value} from the poses`);
    }
    assert.ok(Object.values(followed).some((value) => value > 0.05), `the face left the robot at rest: ${JSON.stringify(followed)} (Mira ${JSON.stringify(mira)})`);

    // The map as JSON: its poses.
    const [download] = await Promise.all([page.waitForEvent('download'), robot.locator('button[data-action="download"]').click()]);
    const saved = JSON.parse(readFileSync(await download.path(), 'utf8'));
    const fullPoses = Object.fromEntries(Object.entries(poses).map(([name, rig]) => [name, { Angry: 0, Surprised: 0, Sad: 0, ...rig }]));
    assert.deepEqual(saved, { format: 'exprgen-pose-map/1', primary: 'mira', parameters: ['Angry', 'Surprised', 'Sad'], poses: fullPoses });

    // A map for another rig is refused, and the poses stay; the same file opened again finds its poses kept.
    const other = { ...saved, parameters: ['Happy'], poses: { joy: { Happy: 1 } } };
    // The teacher's status once it starts with `prefix` (a file is read asynchronously).
    const statusStarting = (prefix) => page.waitForFunction(
      (text) => document.querySelector('.character-panel[data-character="file"] .pose-teacher-status')?.textContent.startsWith(text),
      prefix,
      { timeout: LOAD_TIMEOUT_MS },
    );
    await robot.locator('.pose-teacher-load input').setInputFiles({ name: 'other.json', mimeType: 'application/json', buffer: Buffer.from(JSON.stringify(other)) });
    await statusStarting('PoseMap:');
    assert.equal(await status.textContent(), 'PoseMap: this map is for another rig (it has Happy; it lacks Angry, Surprised, Sad). The poses you had are kept.');
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles(ROBOT));
    assert.match(await panel(page, 'file').locator('.pose-teacher-status').textContent(), /^Poses for anger, surprise, sadness, joy:/);

    // Forgotten, then loaded back from the file.
    await panel(page, 'file').locator('button[data-action="forget"]').click();
    assert.equal(await panel(page, 'file').locator('.pose-teacher-status').textContent(), 'No pose yet: faces do not drive it.');
    await panel(page, 'file').locator('.pose-teacher-load input').setInputFiles({ name: 'pose-map.json', mimeType: 'application/json', buffer: Buffer.from(JSON.stringify(saved)) });
    await statusStarting('Poses for anger, surprise, sadness, joy:');
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('a photo gives every character the rig `exprgen transfer` gives it; a bad photo leaves them as they were', async () => {
    // Python's answers for the same files.
    const files = ['two-faces.png', 'one-face.png'].map((name) => join(photos, name));
    const transfer = spawnSync(EXPRGEN, ['transfer', '--json', ...files], { encoding: 'utf8' });
    assert.equal(transfer.status, 0, `exprgen transfer failed: ${transfer.stderr}`);
    const [twoFaces, oneFace] = transfer.stdout.trim().split('\n').map((line) => JSON.parse(line));

    const page = await openViewer();
    const rigs = () => page.evaluate(() => Object.fromEntries(
      [...window.exprgenViewer.panels].map(([name, viewerPanel]) => [name, viewerPanel.model.getRig()]),
    ));
    const settled = () => page.waitForFunction(
      () => [...window.exprgenViewer.panels.values()].every((viewerPanel) => !viewerPanel.animator.isAnimating),
      null,
      { timeout: LOAD_TIMEOUT_MS },
    );
    const photoState = (state) => page.waitForFunction(
      (wanted) => window.exprgenViewer.photos.state === wanted,
      state,
      { timeout: LOAD_TIMEOUT_MS },
    );

    await page.locator('.photo-picker input').setInputFiles(files[0]);
    await photoState('ready');
    await settled();
    const shown = await rigs();
    assert.deepEqual(Object.keys(twoFaces.rigs).sort(), MANIFEST.characters.map((entry) => entry.name).sort());
    for (const [character, rig] of Object.entries(twoFaces.rigs)) {
      assert.deepEqual(Object.keys(shown[character]).sort(), Object.keys(rig).sort(), character);
      for (const [name, value] of Object.entries(rig)) {
        // Python prints 4 decimals; the browser's pipeline matches Python's within 1e-3 (tests/web).
        assert.ok(Math.abs(shown[character][name] - value) < 2e-3, `${character}.${name}: ${shown[character][name]} in the page, ${value} from exprgen transfer`);
      }
    }
    const bars = await page.locator('.expression-bars dd').evaluateAll((values) => Object.fromEntries(
      values.map((value) => [value.dataset.expression, Number(value.dataset.probability)]),
    ));
    for (const [name, probability] of Object.entries(twoFaces.expression)) {
      assert.ok(Math.abs(bars[name] - probability) < 2e-3, `${name}: ${bars[name]} in the page, ${probability} from exprgen transfer`);
    }
    const top = Object.entries(twoFaces.expression).sort((a, b) => b[1] - a[1])[0][0];
    assert.equal(await page.locator('.photo-caption').textContent(), `two-faces.png: ${top}. 2 faces found; the largest is used.`);
    assert.equal(await page.locator('.expression-bars dd.top').getAttribute('data-expression'), top);
    // What the GPU draws with: the morph target of Mira's strongest control has the rig's weight.
    const [strongest, weight] = Object.entries(shown.mira).sort((a, b) => b[1] - a[1])[0];
    assert.ok(weight > 0.1, `the photo left Mira near rest (strongest control ${strongest} ${weight})`);
    assert.ok(Math.abs(await morphWeight(page, 'mira', strongest) - weight) < 1e-6, strongest);

    // The expressiveness slider shows the same photo again at its strength, as `exprgen transfer
    // --expressiveness` gives it; then back to the trained strength.
    const bolder = spawnSync(EXPRGEN, ['transfer', '--json', '--expressiveness', '1.5', files[0]], { encoding: 'utf8' });
    assert.equal(bolder.status, 0, `exprgen transfer --expressiveness failed: ${bolder.stderr}`);
    const bolderRigs = JSON.parse(bolder.stdout).rigs;
    const slide = (value) => page.locator('.photo-expressiveness input').evaluate((input, wanted) => {
      input.value = wanted;
      input.dispatchEvent(new Event('input', { bubbles: true }));
    }, value);
    const miraRig = () => page.evaluate(() => window.exprgenViewer.panels.get('mira').model.getRig());
    await slide('1.5');
    await page.waitForFunction((before) => {
      const rig = window.exprgenViewer.panels.get('mira').model.getRig();
      return Object.keys(rig).some((name) => Math.abs(rig[name] - before[name]) > 1e-3);
    }, shown.mira, { timeout: LOAD_TIMEOUT_MS });
    await settled();
    assert.equal(await page.locator('.photo-expressiveness output').textContent(), '1.50');
    const bolderShown = await rigs();
    for (const [character, rig] of Object.entries(bolderRigs)) {
      for (const [name, value] of Object.entries(rig)) {
        assert.ok(Math.abs(bolderShown[character][name] - value) < 2e-3, `${character}.${name} at 1.5: ${bolderShown[character][name]} in the page, ${value} from exprgen transfer`);
      }
    }
    await slide('1');
    // The networks answer from their worker: the rig changes once the transfer comes back, not at the slide.
    await page.waitForFunction((before) => {
      const rig = window.exprgenViewer.panels.get('mira').model.getRig();
      return Object.keys(rig).some((name) => Math.abs(rig[name] - before[name]) > 1e-3);
    }, bolderShown.mira, { timeout: LOAD_TIMEOUT_MS });
    await settled();
    for (const [name, value] of Object.entries(twoFaces.rigs.mira)) {
      assert.ok(Math.abs((await miraRig())[name] - value) < 2e-3, `mira.${name} back at 1`);
    }

    // No face, then a file that is no image: a message each, and the characters keep the last photo's rigs.
    await page.locator('.photo-picker input').setInputFiles(join(photos, 'no-face.png'));
    await photoState('error');
    assert.match(await page.locator('.photo-message').textContent(), /^No face found in no-face\.png\. .*The characters keep their expression\.$/);
    assert.deepEqual(await rigs(), shown);
    assert.match(await page.locator('.photo-caption').textContent(), /^two-faces\.png: /);
    await page.locator('.photo-picker input').setInputFiles({ name: 'notes.jpg', mimeType: 'image/jpeg', buffer: Buffer.from('not a photo') });
    await photoState('error');
    assert.match(await page.locator('.photo-message').textContent(), /^Could not read notes\.jpg: pixels: the browser cannot decode this file as an image/);
    assert.deepEqual(await rigs(), shown);
    // A decompression bomb (400 megapixels in under a megabyte) is refused, and the page lives on.
    await page.locator('.photo-picker input').setInputFiles(join(photos, 'bomb.png'));
    await page.waitForFunction(() => document.querySelector('.photo-message').textContent.startsWith('Could not read bomb.png'), null, { timeout: LOAD_TIMEOUT_MS });
    assert.match(await page.locator('.photo-message').textContent(), /: pixels: the image is 20000x20000 pixels, over the limit of 50 megapixels; scale it down\. The characters keep their expression\.$/);
    assert.deepEqual(await rigs(), shown);

    // A photo dropped on the page goes to the photo panel, not to the glTF panel.
    await page.evaluate((base64) => {
      const bytes = Uint8Array.from(atob(base64), (char) => char.charCodeAt(0));
      const dropped = new DataTransfer();
      dropped.items.add(new File([bytes], 'one-face.png', { type: 'image/png' }));
      document.body.dispatchEvent(new DragEvent('drop', { dataTransfer: dropped, bubbles: true, cancelable: true }));
    }, readFileSync(files[1]).toString('base64'));
    await photoState('ready');
    await settled();
    assert.match(await page.locator('.photo-caption').textContent(), /^one-face\.png: [a-z]+\.$/);
    const mira = (await rigs()).mira;
    for (const [name, value] of Object.entries(oneFace.rigs.mira)) {
      assert.ok(Math.abs(mira[name] - value) < 2e-3, `mira.${name}: ${mira[name]} in the page, ${value} from exprgen transfer`);
    }
    assert.equal(await page.locator('.character-panel[data-character="file"]').count(), 0);
    assert.deepEqual(page.errors, []);
    await page.close();
  });
});

describe('viewer page, its networks', { timeout: 5 * LOAD_TIMEOUT_MS }, () => {
  test('load as the page opens, before any picture, all but the SCNN, so that the first photo need not wait', async () => {
    const page = await openViewer('?characters=mira');
    await page.evaluate(() => window.exprgenViewer.ready);
    const loaded = ['/models/face_detection_short_range.onnx', '/models/face_landmark.onnx', '/models/transfer.onnx'];
    const deadline = Date.now() + LOAD_TIMEOUT_MS;
    let fetched = [];
    while (Date.now() < deadline) {
      const [worker] = page.workers();
      fetched = worker ? networkFiles(await worker.evaluate(resourceNames)).filter((path) => path.endsWith('.onnx')) : [];
      if (fetched.length >= loaded.length) break;
      await new Promise((resolve) => setTimeout(resolve, 200));
    }
    assert.deepEqual(fetched, loaded, 'the face and transfer networks, fetched with no picture given');
    assert.equal(await page.evaluate(() => window.exprgenViewer.photos.state), 'empty');
    assert.deepEqual(page.errors, []);
    await page.close();
  });
  test('run in a worker: the page fetches and runs none of them, the worker each once', async () => {
    const page = await openViewer('?characters=finn');
    await page.locator('.photo-picker input').setInputFiles(join(photos, 'one-face.png'));
    await page.waitForFunction(() => window.exprgenViewer.photos.state === 'ready', null, { timeout: LOAD_TIMEOUT_MS });
    // A pose read as "Reads as": the SCNN, in the same worker.
    await panel(page, 'finn').locator('button[data-pose="anger-1"]').click();
    await page.waitForFunction(() => document.querySelector('.reading')?.dataset.expression, null, { timeout: LOAD_TIMEOUT_MS });
    assert.deepEqual(networkFiles(await page.evaluate(resourceNames)), []);
    const workers = page.workers();
    assert.equal(workers.length, 1, 'one worker for the networks');
    assert.deepEqual(networkFiles(await workers[0].evaluate(resourceNames)), [
      '/models/face_detection_short_range.onnx', '/models/face_landmark.onnx', '/models/scnn.onnx', '/models/transfer.onnx',
      '/ort/ort-wasm-simd-threaded.mjs', '/ort/ort-wasm-simd-threaded.wasm',
    ]);
    assert.deepEqual(page.errors, []);
    await page.close();
  });
});

describe('viewer page with a video of a performance', { timeout: 5 * LOAD_TIMEOUT_MS }, () => {
  test('a video is read through, the characters following it, and becomes a take timed by the video', async () => {
    const transfer = spawnSync(EXPRGEN, ['transfer', '--json', join(photos, 'one-face.png')], { encoding: 'utf8' });
    assert.equal(transfer.status, 0, `exprgen transfer failed: ${transfer.stderr}`);
    const reference = JSON.parse(transfer.stdout);
    const page = await openViewer('?characters=mira');
    // A WebM of the test photo, 2 s.
    const video = join(photos, 'performance.webm');
    writeFileSync(video, await recordWebm(page, readFileSync(join(photos, 'one-face.png')), 2));

    // The generator's ARKit head as a file of the user's own: it follows the video too, and is in the take.
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles(`${ROOT}models/avatars/arkit-head.glb`));
    await page.evaluate(() => {
      window.transfers = [];
      window.exprgenViewer.photos.addEventListener('transfer', ({ detail }) => window.transfers.push(detail));
      window.videoEnds = [];
      window.exprgenViewer.photos.addEventListener('videoend', ({ detail }) => window.videoEnds.push(detail));
    });
    await page.locator('.photo-picker input').setInputFiles(video);
    // Read through at a quarter of its speed, each frame waited for: about 25 s on a quiet machine, over a
    // minute in a fresh clone's `npm test` on a busy one.
    await page.waitForFunction(() => document.querySelector('.take-recorder').dataset.state === 'ready', null, { timeout: 3 * LOAD_TIMEOUT_MS });
    assert.equal(await page.evaluate(() => window.exprgenViewer.photos.state), 'ready');
    const frames = await page.evaluate(() => window.transfers);
    // Most frames read: the video plays slowly and waits while one is. (How many frames Chromium's recorder
    // made of the 2 s varies with the machine's load.)
    const [end] = await page.evaluate(() => window.videoEnds);
    assert.equal(end.file, 'performance.webm');
    assert.equal(end.frames, frames.length);
    assert.ok(frames.length >= 2 && frames.length >= end.videoFrames / 2, `read ${frames.length} of ${end.videoFrames} frames`);
    assert.ok(frames.every((frame) => frame.source === 'video' && frame.file === 'performance.webm'));
    frames.slice(1).forEach((frame, k) => assert.ok(frame.time > frames[k].time, 'frame times go back'));
    assert.ok(frames.at(-1).time <= 2.5, `a frame at ${frames.at(-1).time} s of a 2 s video`);
    assert.match(await page.locator('.photo-caption').textContent(), /^performance\.webm at \d+\.\d s: [a-z]+\.$/);
    // VP8 changes the photo's pixels a little, as the camera's 4:2:0 video does.
    for (const [name, value] of Object.entries(reference.rigs.mira)) {
      assert.ok(Math.abs(frames.at(-1).rigs.mira[name] - value) < 0.08, `mira.${name}: ${frames.at(-1).rigs.mira[name]} from the video, ${value} from exprgen transfer`);
    }
    // The take: one frame for each frame read, at the video's times.
    assert.match(await page.locator('.take-status').textContent(), new RegExp(`^Take from performance\\.webm \\(${frames.length} of its ${end.videoFrames} frames\\): ${frames.length} frames, `));
    const [file] = await Promise.all([page.waitForEvent('download'), page.locator('.take-downloads a', { hasText: 'exprgen-take.json' }).click()]);
    const take = JSON.parse(readFileSync(await file.path(), 'utf8'));
    assert.equal(take.times.length, frames.length);
    take.times.forEach((time, k) => assert.ok(Math.abs(time - (frames[k].time - frames[0].time)) < 1e-9, `take time ${time}`));
    const head = take.characters['arkit-head.glb'];
    assert.equal(head.values.length, frames.length);
    head.values.forEach((values, frame) => {
      const shapes = arkitShapes(frames[frame].rigs.mira);
      values.forEach((value, index) => assert.ok(Math.abs(value - shapes[head.parameters[index]]) < 1e-6,
        `frame ${frame} ${head.parameters[index]}: ${value}, from Mira's rig ${shapes[head.parameters[index]]}`));
    });
    await page.waitForFunction(() => !window.exprgenViewer.panel('file').animator.isAnimating, null, { timeout: LOAD_TIMEOUT_MS });
    const shown = await page.evaluate(() => window.exprgenViewer.panel('file').model.getRig());
    head.parameters.forEach((shape, index) => assert.ok(Math.abs(shown[shape] - head.values.at(-1)[index]) < 1e-6, `${shape} shown`));
    assert.ok(await page.locator('.take-downloads a', { hasText: 'exprgen-take-arkit-head.glb' }).count() === 1);

    // A file that is not a video: a message, the characters keep their expression.
    const rig = await page.evaluate(() => window.exprgenViewer.panel('mira').model.getRig());
    await page.locator('.photo-picker input').setInputFiles({ name: 'broken.webm', mimeType: 'video/webm', buffer: Buffer.from('not a video') });
    await page.waitForFunction(() => window.exprgenViewer.photos.state === 'error', null, { timeout: LOAD_TIMEOUT_MS });
    assert.equal(await page.locator('.photo-message').textContent(), 'Could not read broken.webm: VideoFile: the browser cannot play this file as a video; give a WebM or MP4 video. The characters keep their expression.');
    assert.deepEqual(await page.evaluate(() => window.exprgenViewer.panel('mira').model.getRig()), rig);
    assert.deepEqual(page.errors, []);
    await page.close();
  });
});

describe('viewer page, when the networks do not load', { timeout: 5 * LOAD_TIMEOUT_MS }, () => {
  test('a photo gets a message naming the network; the next photo tries again and works', async () => {
    const failing = (route) => route.fulfill({ status: 503, body: 'down for maintenance' });
    const page = await openViewer('?characters=finn', { route: (target) => target.route('**/models/transfer.onnx', failing) });
    await page.locator('.photo-picker input').setInputFiles(join(photos, 'one-face.png'));
    await page.waitForFunction(() => window.exprgenViewer.photos.state === 'error', null, { timeout: LOAD_TIMEOUT_MS });
    assert.match(await page.locator('.photo-message').textContent(), /^Could not read one-face\.png: ExpressionTransfer: could not load the transfer network: .*The characters keep their expression\.$/);
    assert.ok(Object.values(await page.evaluate(() => window.exprgenViewer.panel('finn').model.getRig())).every((value) => value === 0));

    await page.unroute('**/models/transfer.onnx', failing);
    await page.locator('.photo-picker input').setInputFiles(join(photos, 'one-face.png'));
    await page.waitForFunction(() => window.exprgenViewer.photos.state === 'ready', null, { timeout: LOAD_TIMEOUT_MS });
    await page.waitForFunction(() => !window.exprgenViewer.panel('finn').animator.isAnimating);
    assert.ok(Object.values(await page.evaluate(() => window.exprgenViewer.panel('finn').model.getRig())).some((value) => value > 0.05));
    assert.deepEqual(page.errors, []);
    await page.close();
  });
  test('a photo\'s rigs need no SCNN: with it failing they come, without a reading; the next reading loads it', async () => {
    const failing = (route) => route.fulfill({ status: 503, body: 'down for maintenance' });
    const page = await openViewer('?characters=bruno', { route: (target) => target.route('**/models/scnn.onnx', failing) });
    const reading = panel(page, 'bruno').locator('.reading');
    await page.locator('.photo-picker input').setInputFiles(join(photos, 'one-face.png'));
    await page.waitForFunction(() => window.exprgenViewer.photos.state === 'ready', null, { timeout: LOAD_TIMEOUT_MS });
    await page.waitForFunction(() => !window.exprgenViewer.panel('bruno').animator.isAnimating);
    assert.ok(Object.values(await page.evaluate(() => window.exprgenViewer.panel('bruno').model.getRig())).some((value) => value > 0.05));
    assert.equal(await reading.isVisible(), false, 'a reading without the SCNN');

    await page.unroute('**/models/scnn.onnx', failing);
    await panel(page, 'bruno').locator('button[data-pose="disgust-1"]').click();
    await page.waitForFunction(() => document.querySelector('.reading')?.dataset.expression, null, { timeout: LOAD_TIMEOUT_MS });
    assert.deepEqual(page.errors, []);
    await page.close();
  });
});

describe('viewer page with a camera (Chromium\'s fake one, playing a photo)', { timeout: 5 * LOAD_TIMEOUT_MS }, () => {
  /** The viewer with Mira alone, the photo panel's `transfer` events logged; the camera allowed or not. */
  async function openCameraViewer(permissions) {
    const context = await browser.newContext({ permissions, viewport: { width: 1200, height: 900 } });
    const page = await context.newPage();
    const errors = [];
    page.on('pageerror', (error) => errors.push(error.message));
    page.errors = errors;
    await page.goto(`${origin}/?characters=mira`);
    await page.waitForFunction(() => window.exprgenViewer?.photos);
    await page.evaluate(() => {
      window.transfers = [];
      window.exprgenViewer.photos.addEventListener('transfer', ({ detail }) => window.transfers.push(detail));
    });
    return page;
  }

  /**
   * Starts the camera and records a take of at least `frames` of its frames; resolves once its downloads are
   * ready, with the indices in window.transfers of its first frame and of the frame after its last.
   */
  async function recordCameraTake(page, frames) {
    await page.locator('.camera-button').click();
    await page.waitForFunction(() => window.transfers.length >= 1, null, { timeout: LOAD_TIMEOUT_MS });
    // Clicked and counted in one task of the page, so no frame falls between the two.
    const clickAndCount = () => page.evaluate(() => {
      document.querySelector('.take-button').click();
      return window.transfers.length;
    });
    const first = await clickAndCount();
    await page.waitForFunction(([from, count]) => window.transfers.length >= from + count, [first, frames], { timeout: LOAD_TIMEOUT_MS });
    const end = await clickAndCount();
    await page.waitForFunction(() => document.querySelector('.take-recorder').dataset.state === 'ready', null, { timeout: LOAD_TIMEOUT_MS });
    return [first, end];
  }

  test('the camera drives the characters live, near what `exprgen transfer` gives for the same picture', async () => {
    const transfer = spawnSync(EXPRGEN, ['transfer', '--json', join(photos, 'one-face.png')], { encoding: 'utf8' });
    assert.equal(transfer.status, 0, `exprgen transfer failed: ${transfer.stderr}`);
    const reference = JSON.parse(transfer.stdout);
    const page = await openCameraViewer(['camera']);
    await page.locator('.camera-button').click();
    // Several frames read, one after another, each followed by Mira.
    await page.waitForFunction(() => window.transfers.length >= 3, null, { timeout: LOAD_TIMEOUT_MS });
    assert.equal(await page.locator('.photo-panel').getAttribute('data-state'), 'live');
    assert.equal(await page.locator('.camera-button').textContent(), 'Stop the camera');
    const top = Object.entries(reference.expression).sort((a, b) => b[1] - a[1])[0][0];
    assert.equal(await page.locator('.photo-caption').textContent(), `camera: ${top}.`);
    const last = await page.evaluate(() => window.transfers.at(-1));
    assert.equal(last.source, 'camera');
    // The camera hands over the photo as 4:2:0 video, so its pixels, and what follows from them, differ a
    // little from the PNG's: a few pixels of box, a few hundredths of rig.
    last.face.box.forEach((value, index) => assert.ok(Math.abs(value - reference.face.box[index]) < 8, `box ${last.face.box} against ${reference.face.box}`));
    for (const [name, value] of Object.entries(reference.rigs.mira)) {
      assert.ok(Math.abs(last.rigs.mira[name] - value) < 0.08, `mira.${name}: ${last.rigs.mira[name]} live, ${value} from exprgen transfer`);
    }
    await page.waitForFunction(() => {
      const viewerPanel = window.exprgenViewer.panel('mira');
      const rig = viewerPanel.model.getRig();
      return Object.entries(window.transfers.at(-1).rigs.mira).every(([name, value]) => Math.abs(rig[name] - value) < 0.05);
    }, null, { timeout: LOAD_TIMEOUT_MS });
    // With no GPU (Chromium here draws WebGL with SwiftShader) a moving character is drawn at a lower
    // resolution, and the frame it rests on at the full one.
    const drawing = () => page.evaluate(() => {
      const { stage } = window.exprgenViewer.panel('mira');
      const canvas = stage.renderer.domElement;
      return { software: stage.software, width: canvas.width, shown: canvas.clientWidth };
    });
    assert.equal((await drawing()).software, true);
    await page.waitForFunction(() => {
      const { stage, animator } = window.exprgenViewer.panel('mira');
      return animator.isAnimating && stage.renderer.domElement.width < 0.8 * stage.renderer.domElement.clientWidth;
    }, null, { timeout: LOAD_TIMEOUT_MS });

    // Stopped, the camera's tracks end and the characters keep the last expression.
    await page.locator('.camera-button').click();
    assert.equal(await page.locator('.photo-panel').getAttribute('data-state'), 'ready');
    assert.equal(await page.locator('.camera-button').textContent(), 'Use the camera');
    await page.waitForFunction(() => !window.exprgenViewer.panel('mira').animator.isAnimating);
    await settle(page);
    const still = await drawing();
    assert.equal(still.width, still.shown, `the still frame is drawn at ${still.width} px of ${still.shown}`);
    const count = await page.evaluate(() => window.transfers.length);
    const rig = await page.evaluate(() => window.exprgenViewer.panel('mira').model.getRig());
    await page.waitForTimeout(500);
    assert.equal(await page.evaluate(() => window.transfers.length), count, 'frames were still read after the stop');
    assert.deepEqual(await page.evaluate(() => window.exprgenViewer.panel('mira').model.getRig()), rig);
    assert.deepEqual(page.errors, []);
    await page.context().close();
  });

  test('records the camera as a take: JSON of every character, and each character\'s .glb animated with it', async () => {
    const page = await openCameraViewer(['camera']);
    const recorder = page.locator('.take-recorder');
    const status = recorder.locator('.take-status');
    // Without the camera, a take records nothing, and says so.
    await page.locator('.take-button').click();
    assert.equal(await recorder.getAttribute('data-state'), 'recording');
    await page.locator('.take-button').click();
    assert.equal(await recorder.getAttribute('data-state'), 'error');
    assert.equal(await status.textContent(), 'Nothing recorded: a take records the camera\'s frames; start the camera, then record.');

    const [first, end] = await recordCameraTake(page, 3);
    const frames = await page.evaluate(([from, to]) => window.transfers.slice(from, to), [first, end]);
    assert.match(await status.textContent(), new RegExp(`^Take: ${frames.length} frames, \\d+\\.\\d s\\.$`));

    const links = recorder.locator('.take-downloads a');
    const names = MANIFEST.characters.map((entry) => entry.name);
    assert.deepEqual((await links.allTextContents()).sort(), ['exprgen-take.json', ...names.map((name) => `exprgen-take-${name}.glb`)].sort());
    const download = async (name) => {
      const [file] = await Promise.all([page.waitForEvent('download'), links.filter({ hasText: name }).click()]);
      return readFileSync(await file.path());
    };

    // The JSON: each frame's time and every character's rig, the frames the page read while recording.
    const take = JSON.parse(await download('exprgen-take.json'));
    assert.equal(take.format, 'exprgen-take');
    assert.equal(take.times.length, frames.length);
    assert.equal(take.times[0], 0);
    take.times.slice(1).forEach((time, index) => assert.ok(time > take.times[index], `times ${take.times}`));
    assert.deepEqual(Object.keys(take.characters), names);
    for (const { name, parameters } of MANIFEST.characters) {
      assert.deepEqual(take.characters[name].parameters, parameters.map((parameter) => parameter.name));
      take.characters[name].values.forEach((values, index) => assert.deepEqual(
        values, parameters.map((parameter) => frames[index].rigs[name][parameter.name]), `${name}, frame ${index}`));
    }
    assert.deepEqual(take.expressions.values, frames.map((frame) => MANIFEST.classes.map((name) => frame.expression[name])));

    // Mira's .glb: her file, plus the take as an animation of her face's morph targets, one key a frame.
    const glb = await download('exprgen-take-mira.glb');
    const json = JSON.parse(glb.subarray(20, 20 + glb.readUInt32LE(12)).toString('utf8'));
    const [animation] = json.animations;
    assert.equal(animation.name, 'exprgen take');
    assert.equal(json.accessors[animation.samplers[0].input].count, frames.length);
    assert.deepEqual(animation.channels.map((channel) => json.nodes[channel.target.node].name), ['face']);
    assert.deepEqual(page.errors, []);
    await page.context().close();
  });

  test('a take includes the user\'s VRM avatar: its expressions in the JSON, its .vrm animated by the weights three-vrm gives', async () => {
    const page = await openCameraViewer(['camera']);
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles(`${ROOT}models/avatars/mira.vrm`));
    const [first, end] = await recordCameraTake(page, 2);
    await page.locator('.camera-button').click();
    const recorder = page.locator('.take-recorder');
    assert.doesNotMatch(await recorder.locator('.take-status').textContent(), /No \.glb/);
    const links = recorder.locator('.take-downloads a');
    assert.ok((await links.allTextContents()).includes('exprgen-take-mira.vrm'), await links.allTextContents());
    const download = async (name) => {
      const [file] = await Promise.all([page.waitForEvent('download'), links.filter({ hasText: name }).click()]);
      return readFileSync(await file.path());
    };

    // The JSON: the avatar's expressions, each frame what faces drive it to from Mira's rig of that frame.
    const take = JSON.parse(await download('exprgen-take.json'));
    const expected = await page.evaluate(([from, to]) => window.transfers.slice(from, to)
      .map((frame) => window.exprgenViewer.fileDriver.rigFromPrimary(frame.rigs.mira)), [first, end]);
    const avatar = take.characters['mira.vrm'];
    assert.equal(avatar.values.length, expected.length);
    avatar.values.forEach((values, frame) => avatar.parameters.forEach((name, index) => assert.ok(
      Math.abs(values[index] - expected[frame][name]) < 1e-6, `frame ${frame} ${name}: ${values[index]}, driven ${expected[frame][name]}`)));

    // The .vrm: the avatar's own file with the take as an animation of its face's morph targets, one key a
    // frame, each key the weights its expressions' binds give (three-vrm's), and still a VRM the viewer opens.
    const vrm = await download('exprgen-take-mira.vrm');
    const jsonLength = vrm.readUInt32LE(12);
    const json = JSON.parse(vrm.subarray(20, 20 + jsonLength).toString('utf8'));
    const [animation] = json.animations;
    assert.equal(animation.name, 'exprgen take');
    assert.deepEqual(animation.channels.map((channel) => json.nodes[channel.target.node].name), ['face']);
    const output = json.accessors[animation.samplers[0].output];
    const view = json.bufferViews[output.bufferView];
    const binary = vrm.subarray(20 + jsonLength + 8);
    const keys = new Float32Array(binary.buffer.slice(binary.byteOffset + view.byteOffset, binary.byteOffset + view.byteOffset + view.byteLength));
    const targetNames = json.meshes.find((mesh) => mesh.name === 'face').extras.targetNames;
    assert.equal(keys.length, expected.length * targetNames.length);
    const weights = await page.evaluate((rig) => window.exprgenViewer.panel('file').model.morphWeightsOf(rig),
      Object.fromEntries(avatar.parameters.map((name, index) => [name, avatar.values[0][index]])));
    targetNames.forEach((name, index) => assert.ok(Math.abs(keys[index] - weights[name]) < 1e-6, `${name}: key ${keys[index]}, binds ${weights[name]}`));
    assert.ok(keys.some((key) => key > 0.05), 'the animation keeps the face at rest');
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles({ name: 'exprgen-take-mira.vrm', mimeType: 'model/gltf-binary', buffer: vrm }));
    assert.match(await panel(page, 'file').locator('.subtitle').textContent(), /VRM 1\.0 avatar/);
    assert.deepEqual(page.errors, []);
    await page.context().close();
  });

  test('the generator\'s ARKit head follows the camera through Mira\'s rig, with no set-up', async () => {
    const page = await openCameraViewer(['camera']);
    await openModelFile(page, () => page.locator('.model-file-picker input').setInputFiles(`${ROOT}models/avatars/arkit-head.glb`));
    await page.locator('.camera-button').click();
    await page.waitForFunction(() => window.transfers.length >= 3, null, { timeout: LOAD_TIMEOUT_MS });
    // Live: the head goes where the latest frame drives it.
    await page.waitForFunction(() => {
      const rig = window.exprgenViewer.panel('file').model.getRig();
      const driven = window.exprgenViewer.fileDriver.rigFromPrimary(window.transfers.at(-1).rigs.mira);
      return Object.entries(driven).every(([name, value]) => Math.abs(rig[name] - value) < 0.05);
    }, null, { timeout: LOAD_TIMEOUT_MS });

    // Stopped, it keeps the last expression: each of its 52 shapes its controls' sum of Mira's rig.
    await page.locator('.camera-button').click();
    await page.waitForFunction(
      () => [...window.exprgenViewer.panels.values()].every((viewerPanel) => !viewerPanel.animator.isAnimating),
      null,
      { timeout: LOAD_TIMEOUT_MS },
    );
    const [mira, head] = await page.evaluate(() => ['mira', 'file'].map((key) => window.exprgenViewer.panel(key).model.getRig()));
    assert.deepEqual(Object.keys(head), Object.keys(ARKIT.shapes));
    for (const [shape, weight] of Object.entries(arkitShapes(mira))) {
      assert.ok(Math.abs(head[shape] - weight) < 1e-6, `${shape}: ${head[shape]}, from Mira's rig ${weight}`);
    }
    assert.ok(Object.values(head).filter((weight) => weight > 0.05).length >= 3, `the camera left the head near rest: ${JSON.stringify(head)}`);
    assert.deepEqual(page.errors, []);
    await page.context().close();
  });

  test('a camera the browser may not use gets a message saying what to do', async () => {
    const page = await openCameraViewer([]);
    await page.locator('.camera-button').click();
    await page.waitForFunction(() => window.exprgenViewer.photos.state === 'error', null, { timeout: LOAD_TIMEOUT_MS });
    assert.equal(
      await page.locator('.photo-message').textContent(),
      'Could not use the camera: CameraFeed: the browser was not allowed to use the camera; allow it in the site '
        + 'settings and try again. The characters keep their expression.',
    );
    assert.equal(await page.locator('.camera-button').textContent(), 'Use the camera');
    assert.deepEqual(page.errors, []);
    await page.context().close();
  });
});

describe('embeddable widget, <exprgen-character>, on another origin', { timeout: 5 * LOAD_TIMEOUT_MS }, () => {
  // Another origin on this machine, as a blog would be: a server of its own (a page that Playwright fulfils
  // counts as a public site, which Chromium does not let reach a loopback server at all).
  let embedder;
  let embedderOrigin;
  let embedderBody = '';

  before(async () => {
    embedder = createHttpServer((request, response) => {
      if (request.url === '/robot.glb') {
        response.writeHead(200, { 'Content-Type': 'model/gltf-binary' }).end(readFileSync(ROBOT));
        return;
      }
      if (request.url === '/broken.vrm') {
        response.writeHead(200, { 'Content-Type': 'model/gltf-binary' }).end(brokenVrm());
        return;
      }
      if (request.url === '/arkit-head.glb') {
        response.writeHead(200, { 'Content-Type': 'model/gltf-binary' }).end(arkitHead());
        return;
      }
      if (request.url.endsWith('-map.json')) {
        const map = ROBOT_MAPS[request.url.slice(1, -'-map.json'.length)];
        if (map) response.writeHead(200, { 'Content-Type': 'application/json' }).end(JSON.stringify(map));
        else response.writeHead(404).end();
        return;
      }
      // The test photos, as the embedder's own pictures.
      const photo = request.url.match(/^\/photos\/([a-z-]+\.png)$/);
      if (photo) {
        const file = join(photos, photo[1]);
        if (existsSync(file)) response.writeHead(200, { 'Content-Type': 'image/png' }).end(readFileSync(file));
        else response.writeHead(404).end();
        return;
      }
      response.writeHead(200, { 'Content-Type': 'text/html; charset=utf-8' }).end(`<!doctype html><html><body>${embedderBody}
        <script>
          window.widgetEvents = [];
          for (const element of document.querySelectorAll('exprgen-character')) {
            for (const type of ['load', 'error', 'transfer']) {
              element.addEventListener(type, (event) => window.widgetEvents.push({ id: element.id, type, detail: event.detail }));
            }
          }
        </script>
        <script type="module" src="${origin}/embed/exprgen-character.js"></script>
      </body></html>`);
    });
    const port = await freePort();
    await new Promise((resolve) => embedder.listen(port, '127.0.0.1', resolve));
    // localhost, not 127.0.0.1: another origin than the ExprGen server's, on the same loopback.
    embedderOrigin = `http://localhost:${port}`;
  });

  after(() => embedder?.close());

  /**
   * A page of the other origin with `body`, loading the widget from the ExprGen server; its events logged.
   * `permissions`: what the page may use (`['camera']`).
   */
  async function openEmbedder(body, { permissions = [] } = {}) {
    embedderBody = body;
    const page = await browser.newPage({ viewport: { width: 1000, height: 800 }, permissions });
    const errors = [];
    page.on('pageerror', (error) => errors.push(error.message));
    page.errors = errors;
    await page.goto(`${embedderOrigin}/post.html`);
    return page;
  }

  const settledWidget = (page, id) => page.waitForFunction(
    (elementId) => {
      const element = document.getElementById(elementId);
      return ['ready', 'error'].includes(element?.state) && !element.animator?.isAnimating;
    },
    id,
    { timeout: LOAD_TIMEOUT_MS },
  );
  const rigOf = (page, id) => page.evaluate((elementId) => document.getElementById(elementId).getRig(), id);
  const eventsOf = (page, id) => page.evaluate((elementId) => window.widgetEvents.filter((event) => event.id === elementId), id);
  const mira = MANIFEST.characters.find((entry) => entry.name === 'mira');
  const poseRig = (name) => mira.keyPoses.find((pose) => pose.name === name).rig;
  const fullRig = (rig) => Object.fromEntries(mira.parameters.map(({ name }) => [name, rig[name] ?? 0]));

  test('shows a character at an expression, animates to new attributes, and says what is wrong with bad ones', async () => {
    const page = await openEmbedder(`
      <exprgen-character id="joy" character="mira" expression="joy" camera-controls style="width: 280px; height: 280px"></exprgen-character>
      <exprgen-character id="nobody" character="nobody"></exprgen-character>`);
    await settledWidget(page, 'joy');
    const strongestJoy = mira.keyPoses.filter((pose) => pose.class === 'joy').sort((a, b) => b.intensity - a.intensity)[0];
    assert.deepEqual(await rigOf(page, 'joy'), fullRig(strongestJoy.rig));
    assert.deepEqual(await eventsOf(page, 'joy'), [
      { id: 'joy', type: 'load', detail: { character: 'mira', parameters: mira.parameters.map(({ name }) => name) } },
    ]);
    const shot = await page.locator('#joy').screenshot();
    const variance = luminanceVariance((await pngPixels(page, shot)).rgba);
    assert.ok(variance > 100, `the widget looks blank (variance ${variance.toFixed(1)})`);

    // A key pose by name, then a rig as JSON: each animates there.
    await page.evaluate(() => document.getElementById('joy').setAttribute('pose', 'surprise-2'));
    assert.equal(await page.evaluate(() => document.getElementById('joy').animator.isAnimating), true);
    await settledWidget(page, 'joy');
    assert.deepEqual(await rigOf(page, 'joy'), fullRig(poseRig('surprise-2')));
    await page.evaluate(() => {
      document.getElementById('joy').rig = { jawOpen: 0.5, eyeWide_L: 0.25 };
    });
    await settledWidget(page, 'joy');
    assert.deepEqual(await rigOf(page, 'joy'), fullRig({ jawOpen: 0.5, eyeWide_L: 0.25 }));

    // Without the rig, the pose shows again.
    await page.evaluate(() => document.getElementById('joy').removeAttribute('rig'));
    await settledWidget(page, 'joy');
    assert.deepEqual(await rigOf(page, 'joy'), fullRig(poseRig('surprise-2')));

    // Bad values: a notice and an error event each; the character keeps what it showed.
    const before = await rigOf(page, 'joy');
    const notice = page.locator('#joy').locator('.notice');
    await page.evaluate(() => document.getElementById('joy').setAttribute('rig', '{"jawOpen": 7}'));
    assert.match(await notice.textContent(), /^CharacterModel: .*jawOpen/);
    await page.evaluate(() => {
      const element = document.getElementById('joy');
      element.pose = 'surprise-9';
      element.removeAttribute('rig');
    });
    assert.match(await notice.textContent(), /^exprgen-character: mira has no key pose "surprise-9"; its key poses: anger-1, /);
    assert.equal(await notice.isVisible(), true);
    assert.deepEqual(await rigOf(page, 'joy'), before);
    const errors = (await eventsOf(page, 'joy')).filter((event) => event.type === 'error');
    // The bad rig, again when the pose changed under it (the rig wins), then the bad pose once the rig went.
    assert.deepEqual(errors.map((event) => /jawOpen/.test(event.detail.message)), [true, true, false]);
    assert.match(errors[2].detail.message, /no key pose "surprise-9"/);
    await page.evaluate(() => document.getElementById('joy').setAttribute('pose', 'anger-1'));
    await settledWidget(page, 'joy');
    assert.equal(await notice.isVisible(), false);
    assert.deepEqual(await rigOf(page, 'joy'), fullRig(poseRig('anger-1')));

    // An unknown character: the message names the known ones, and `error` says the same.
    await settledWidget(page, 'nobody');
    assert.equal(await page.locator('#nobody').getAttribute('data-state'), 'error');
    const message = await page.locator('#nobody').locator('.message').textContent();
    assert.match(message, /nobody/);
    for (const { name } of MANIFEST.characters) assert.ok(message.includes(name), `${name} missing from: ${message}`);
    assert.deepEqual(await eventsOf(page, 'nobody'), [{ id: 'nobody', type: 'error', detail: { message } }]);

    // camera-controls: a drag orbits; removing the attribute puts the camera back.
    const camera = () => page.evaluate(() => document.getElementById('joy').stage.camera.position.toArray());
    const home = await camera();
    const box = await page.locator('#joy').boundingBox();
    await page.mouse.move(box.x + box.width / 2, box.y + box.height / 2);
    await page.mouse.down();
    await page.mouse.move(box.x + box.width / 2 + 80, box.y + box.height / 2, { steps: 5 });
    await page.mouse.up();
    assert.notDeepEqual(await camera(), home, 'dragging did not orbit');
    await page.evaluate(() => { document.getElementById('joy').cameraControls = false; });
    (await camera()).forEach((value, axis) => assert.ok(Math.abs(value - home[axis]) < 1e-9, `camera axis ${axis}`));

    // Taken off the page, the widget frees its character and WebGL context; put back, it loads again.
    const removed = await page.evaluate(() => {
      window.removedWidget = document.getElementById('joy');
      window.removedWidget.remove();
      const { state, model, stage } = window.removedWidget;
      return { state, model, stage, canvases: window.removedWidget.shadowRoot.querySelectorAll('canvas').length };
    });
    assert.deepEqual(removed, { state: 'empty', model: null, stage: null, canvases: 0 });
    await page.evaluate(() => document.body.append(window.removedWidget));
    await settledWidget(page, 'joy');
    assert.deepEqual(await rigOf(page, 'joy'), fullRig(poseRig('anger-1')));

    // Another character in the same element: its own pose of the same name, and the orbit on its canvas.
    const bruno = MANIFEST.characters.find((entry) => entry.name === 'bruno');
    await page.evaluate(() => {
      const element = document.getElementById('joy');
      element.character = 'bruno';
      element.cameraControls = true;
    });
    await page.waitForFunction(() => window.widgetEvents.filter((event) => event.type === 'load').at(-1).detail.character === 'bruno', null, { timeout: LOAD_TIMEOUT_MS });
    await settledWidget(page, 'joy');
    const brunoPose = bruno.keyPoses.find((pose) => pose.name === 'anger-1').rig;
    assert.deepEqual(await rigOf(page, 'joy'), Object.fromEntries(bruno.parameters.map(({ name }) => [name, brunoPose[name] ?? 0])));
    const brunoHome = await camera();
    const moved = await page.locator('#joy').boundingBox(); // appended again, so further down the page
    await page.mouse.move(moved.x + moved.width / 2, moved.y + moved.height / 2);
    await page.mouse.down();
    await page.mouse.move(moved.x + moved.width / 2, moved.y + moved.height / 2 + 60, { steps: 5 });
    await page.mouse.up();
    assert.notDeepEqual(await camera(), brunoHome, 'dragging Bruno did not orbit');
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('shows a glTF of the page\'s own by `src`: a rig it has never seen', async () => {
    const page = await openEmbedder(`<exprgen-character id="robot" src="/robot.glb" rig='{"Surprised": 1}'></exprgen-character>`);
    await settledWidget(page, 'robot');
    assert.equal(await page.locator('#robot').getAttribute('data-state'), 'ready');
    const [loaded] = await eventsOf(page, 'robot');
    assert.deepEqual(loaded.detail.parameters, ['Angry', 'Surprised', 'Sad']);
    assert.deepEqual(await rigOf(page, 'robot'), { Angry: 0, Surprised: 1, Sad: 0 });
    // A picture of it, for the page to share: a PNG of the size asked for; a bad size is refused.
    const picture = await page.evaluate(async () => {
      const blob = await document.getElementById('robot').snapshot(256);
      const bitmap = await createImageBitmap(blob);
      let refused = '';
      await document.getElementById('robot').snapshot(10).catch((error) => { refused = error.message; });
      return { type: blob.type, width: bitmap.width, height: bitmap.height, refused };
    });
    assert.deepEqual(picture, { type: 'image/png', width: 256, height: 256, refused: 'CharacterView: a picture\'s size is a whole number of pixels in 64..4096, not 10' });
    // It has no key poses, so an expression is refused with the reason.
    await page.evaluate(() => {
      const element = document.getElementById('robot');
      element.removeAttribute('rig');
      element.expression = 'joy';
    });
    assert.match(await page.locator('#robot').locator('.notice').textContent(), /has no key pose of the expression "joy"; its expressions: none/);
    // A `src` that is not a character (a VRM with no avatar in it) leaves the robot on screen, with the reason.
    await page.evaluate(() => { document.getElementById('robot').src = '/broken.vrm'; });
    await page.waitForFunction(() => window.widgetEvents.some((event) => event.id === 'robot' && event.type === 'error'
      && /VRM/.test(event.detail.message)), null, { timeout: LOAD_TIMEOUT_MS });
    assert.equal(await page.locator('#robot').getAttribute('data-state'), 'ready');
    assert.match(await page.locator('#robot').locator('.notice').textContent(),
      /^CharacterModel: .*broken\.vrm says it is a VRM \(its VRMC_vrm extension\), but its avatar could not be read from it \(three-vrm found no meta or humanoid\)\. \S+ stays on screen\.$/);
    await settledWidget(page, 'robot');
    assert.deepEqual(Object.keys(await rigOf(page, 'robot')), ['Angry', 'Surprised', 'Sad'], 'the robot is still the one on screen');
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('a `src` .glb with ARKit blendshape names follows a picture through Mira\'s rig, as `exprgen transfer` gives it', async () => {
    const transfer = spawnSync(EXPRGEN, ['transfer', '--json', join(photos, 'one-face.png')], { encoding: 'utf8' });
    assert.equal(transfer.status, 0, `exprgen transfer failed: ${transfer.stderr}`);
    const reference = JSON.parse(transfer.stdout).rigs.mira;
    const page = await openEmbedder('<exprgen-character id="arkit" src="/arkit-head.glb" photo="/photos/one-face.png"></exprgen-character>');
    await page.waitForFunction(() => window.widgetEvents.some((event) => event.type === 'transfer'), null, { timeout: LOAD_TIMEOUT_MS });
    await settledWidget(page, 'arkit');
    const rig = await rigOf(page, 'arkit');
    for (const [control, shape] of Object.entries(ARKIT_NAMES)) {
      assert.ok(Math.abs(rig[shape] - reference[control]) < 2e-3, `${shape}: ${rig[shape]}, Mira's ${control} ${reference[control]}`);
    }
    const [event] = (await eventsOf(page, 'arkit')).filter((candidate) => candidate.type === 'transfer');
    assert.deepEqual(Object.keys(event.detail.rig).sort(), Object.values(ARKIT_NAMES).sort(), 'the event carries the file\'s own rig');
    assert.deepEqual((await eventsOf(page, 'arkit')).filter((candidate) => candidate.type === 'error'), []);
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('a `src` VRM avatar, 1.0 or 0.x, follows a picture by its expressions', async () => {
    const page = await openEmbedder([['vrm1', 'mira.vrm'], ['vrm0', 'mira-vrm0.vrm']].map(([id, file]) => `<exprgen-character `
      + `id="${id}" src="${origin}/models/avatars/${file}" photo="/photos/two-faces.png"></exprgen-character>`).join(''));
    await page.waitForFunction(() => window.widgetEvents.filter((event) => event.type === 'transfer').length === 2, null, { timeout: LOAD_TIMEOUT_MS });
    await settledWidget(page, 'vrm0');
    await settledWidget(page, 'vrm1');
    const [vrm1, vrm0] = [await rigOf(page, 'vrm1'), await rigOf(page, 'vrm0')];
    const [event] = (await eventsOf(page, 'vrm1')).filter((candidate) => candidate.type === 'transfer');
    const top = Object.entries(event.detail.expression).sort((a, b) => b[1] - a[1])[0][0];
    assert.equal(top, 'joy', `the picture reads as ${JSON.stringify(event.detail.expression)}`);
    assert.ok(vrm1.happy > 0.5, `a joyful face gives happy ${vrm1.happy}`);
    for (const expression of ['angry', 'sad', 'surprised', 'disgust', 'fear']) {
      assert.ok(vrm1[expression] < vrm1.happy / 4, `${expression} ${vrm1[expression]} beside happy ${vrm1.happy}`);
    }
    assert.deepEqual(event.detail.rig, vrm1, 'the event carries the avatar\'s own rig');
    assert.deepEqual(Object.keys(vrm0).sort(), Object.keys(vrm1).sort());
    for (const [expression, value] of Object.entries(vrm1)) {
      assert.ok(Math.abs(vrm0[expression] - value) < 1e-6, `${expression}: 0.x ${vrm0[expression]}, 1.0 ${value}`);
    }
    assert.deepEqual((await page.evaluate(() => window.widgetEvents)).filter((candidate) => candidate.type === 'error'), []);
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('a `src` .glb given a `pose-map` follows a picture through it; a map for another rig is refused', async () => {
    // Python's pose map reads the same saved map (exprgen transfer --pose-map).
    const mapFile = join(photos, 'robot-map.json');
    writeFileSync(mapFile, JSON.stringify(ROBOT_MAPS.robot));
    const transfer = spawnSync(EXPRGEN, ['transfer', '--json', '--pose-map', mapFile, join(photos, 'one-face.png')], { encoding: 'utf8' });
    assert.equal(transfer.status, 0, `exprgen transfer failed: ${transfer.stderr}`);
    const { mira: reference, 'robot-map': python } = JSON.parse(transfer.stdout).rigs;
    const page = await openEmbedder('<exprgen-character id="robot" src="/robot.glb" pose-map="/robot-map.json" photo="/photos/one-face.png"></exprgen-character>');
    await page.waitForFunction(() => window.widgetEvents.some((event) => event.type === 'transfer'), null, { timeout: LOAD_TIMEOUT_MS });
    await settledWidget(page, 'robot');
    const primary = MANIFEST.characters.find((entry) => entry.name === 'mira');
    const expected = PoseMap.fit({ primary, parameters: ['Angry', 'Surprised', 'Sad'], poses: ROBOT_POSES }).rigFromPrimary(reference);
    const rig = await rigOf(page, 'robot');
    for (const [name, value] of Object.entries(expected)) {
      assert.ok(Math.abs(rig[name] - value) < 5e-3, `${name}: ${rig[name]} in the widget, ${value} from exprgen transfer's rig and the poses`);
      assert.ok(Math.abs(rig[name] - python[name]) < 5e-3, `${name}: ${rig[name]} in the widget, ${python[name]} from exprgen transfer --pose-map`);
    }
    assert.ok(Object.values(python).some((value) => value > 0.05), `the face left the robot at rest: ${JSON.stringify(python)}`);
    // Another rig's map, then a missing one: each refused with the reason, the robot as it was.
    for (const [map, reason] of [['/other-map.json', /the pose map \/other-map\.json: PoseMap: this map is for another rig \(it has Happy; it lacks Angry, Surprised, Sad\)/],
      ['/missing-map.json', /could not fetch the pose map \/missing-map\.json: HTTP 404/]]) {
      const thrown = await page.evaluate(async (url) => {
        const element = document.getElementById('robot');
        element.poseMap = url;
        try {
          await element.showPhoto('/photos/one-face.png');
          return 'no error';
        } catch (error) {
          return error.message;
        }
      }, map);
      assert.match(thrown, reason);
      assert.deepEqual(await rigOf(page, 'robot'), rig);
    }
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('follows the face in a picture, as `exprgen transfer` does; a picture it cannot use leaves the character as it was', async () => {
    const transfer = spawnSync(EXPRGEN, ['transfer', '--json', join(photos, 'one-face.png'), join(photos, 'two-faces.png')], { encoding: 'utf8' });
    assert.equal(transfer.status, 0, `exprgen transfer failed: ${transfer.stderr}`);
    const [oneFace, twoFaces] = transfer.stdout.trim().split('\n').map((line) => JSON.parse(line));
    const assertNear = (shown, expected, what) => {
      assert.deepEqual(Object.keys(shown), Object.keys(expected), what);
      for (const [name, value] of Object.entries(expected)) {
        assert.ok(Math.abs(shown[name] - value) < 2e-3, `${what} ${name}: ${shown[name]} in the widget, ${value} from exprgen transfer`);
      }
    };
    const page = await openEmbedder(`
      <exprgen-character id="finn" character="finn" photo="/photos/one-face.png" photo-input></exprgen-character>
      <exprgen-character id="robot" src="/robot.glb"></exprgen-character>`);
    const requests = [];
    page.on('request', (request) => requests.push(request.url()));
    const transfers = async () => (await eventsOf(page, 'finn')).filter((event) => event.type === 'transfer');
    const nextTransfer = (count) => page.waitForFunction(
      (wanted) => window.widgetEvents.filter((event) => event.id === 'finn' && event.type === 'transfer').length === wanted,
      count,
      { timeout: LOAD_TIMEOUT_MS },
    );

    // The `photo` attribute: once the character and the networks have loaded, Finn follows the face.
    await nextTransfer(1);
    await settledWidget(page, 'finn');
    const [first] = await transfers();
    assertNear(first.detail.rig, oneFace.rigs.finn, 'rig');
    assertNear(first.detail.expression, oneFace.expression, 'expression');
    assert.equal(first.detail.face.count, 1);
    assertNear(await rigOf(page, 'finn'), oneFace.rigs.finn, 'shown rig');
    // onnxruntime's WebAssembly came from the ExprGen server beside the widget, as a file of its own, to the
    // networks' worker (started from a blob: URL, as a page of another origin must): the page itself has none.
    assert.ok(requests.includes(`${origin}/embed/ort/ort-wasm-simd-threaded.wasm`), requests.join('\n'));
    assert.deepEqual(networkFiles(await page.evaluate(resourceNames)), []);
    const workers = page.workers();
    assert.equal(workers.length, 1, 'one worker for the networks');
    assert.match(workers[0].url(), /^blob:/);
    assert.deepEqual(networkFiles(await workers[0].evaluate(resourceNames)), [
      '/embed/ort/ort-wasm-simd-threaded.mjs', '/embed/ort/ort-wasm-simd-threaded.wasm',
      '/models/face_detection_short_range.onnx', '/models/face_landmark.onnx', '/models/transfer.onnx',
    ]);

    // The visitor's own picture, through the widget's button: two faces, the larger is followed.
    const picker = page.locator('#finn').locator('.photo-input');
    assert.equal(await picker.isVisible(), true);
    await picker.locator('input').setInputFiles(join(photos, 'two-faces.png'));
    await nextTransfer(2);
    await settledWidget(page, 'finn');
    const second = (await transfers())[1];
    assert.equal(second.detail.face.count, 2);
    assertNear(await rigOf(page, 'finn'), twoFaces.rigs.finn, 'rig after the picker');

    // `expressiveness` reads the `photo` attribute's picture again at its strength, as `exprgen transfer
    // --expressiveness` does; a value out of range is refused with its notice, and the character stays.
    const subtler = spawnSync(EXPRGEN, ['transfer', '--json', '--expressiveness', '0.5', join(photos, 'one-face.png')], { encoding: 'utf8' });
    assert.equal(subtler.status, 0, `exprgen transfer --expressiveness failed: ${subtler.stderr}`);
    await page.locator('#finn').evaluate((element) => element.setAttribute('expressiveness', '0.5'));
    await nextTransfer(3);
    await settledWidget(page, 'finn');
    assertNear(await rigOf(page, 'finn'), JSON.parse(subtler.stdout).rigs.finn, 'rig at expressiveness 0.5');
    const subtlerShown = await rigOf(page, 'finn');
    await page.locator('#finn').evaluate((element) => element.setAttribute('expressiveness', '5'));
    await page.waitForFunction(() => window.widgetEvents.some((event) => event.id === 'finn' && event.type === 'error'
      && event.detail.message.includes('expressiveness must be a number from 0 to 2')), null, { timeout: LOAD_TIMEOUT_MS });
    assert.deepEqual(await rigOf(page, 'finn'), subtlerShown);
    await page.locator('#finn').evaluate((element) => element.removeAttribute('expressiveness'));
    await nextTransfer(4);
    await settledWidget(page, 'finn');

    // Pictures it cannot use: a notice and an `error` event each, and Finn keeps the expression.
    const kept = await rigOf(page, 'finn');
    const notice = page.locator('#finn').locator('.notice');
    assert.equal(await page.evaluate(() => document.getElementById('finn').showPhoto('/photos/no-face.png')), null);
    assert.match(await notice.textContent(), /^No face found in \/photos\/no-face\.png\. .*keeps its expression\.$/);
    const failure = (source) => page.evaluate(async (given) => {
      const element = document.getElementById(given.id ?? 'finn');
      const picture = given.text ? new File([given.text], 'notes.txt', { type: 'text/plain' }) : given.url;
      try {
        await element.showPhoto(picture);
        return 'no error';
      } catch (error) {
        return { thrown: error.message, notice: element.shadowRoot.querySelector('.notice').textContent };
      }
    }, source);
    const notes = await failure({ text: 'not a picture' });
    assert.match(notes.thrown, /^exprgen-character: could not read notes\.txt: pixels: the browser cannot decode this file/);
    assert.match(notes.notice, /keeps its expression\.$/);
    assert.match((await failure({ url: '/photos/missing.png' })).thrown, /^exprgen-character: could not fetch \/photos\/missing\.png: HTTP 404$/);
    assert.deepEqual(await rigOf(page, 'finn'), kept);
    const errors = (await eventsOf(page, 'finn')).filter((event) => event.type === 'error').map((event) => event.detail.message);
    // The refused expressiveness above, then the three pictures.
    assert.equal(errors.length, 4, errors.join('\n'));
    assert.match(errors[0], /expressiveness must be a number from 0 to 2/);

    // Dropped on the widget, a picture is read too; the next good picture clears the notice.
    await page.evaluate(async () => {
      const bytes = await (await fetch('/photos/one-face.png')).arrayBuffer();
      const data = new DataTransfer();
      data.items.add(new File([bytes], 'dropped.png', { type: 'image/png' }));
      const element = document.getElementById('finn');
      element.dispatchEvent(new DragEvent('dragover', { dataTransfer: data, bubbles: true, cancelable: true }));
      element.dispatchEvent(new DragEvent('drop', { dataTransfer: data, bubbles: true, cancelable: true }));
    });
    await nextTransfer(5);
    await settledWidget(page, 'finn');
    assertNear(await rigOf(page, 'finn'), oneFace.rigs.finn, 'rig after the drop');
    assert.equal(await notice.isVisible(), false);

    // A glTF of the page's own has no transfer network: the reason, and its rig stays.
    await settledWidget(page, 'robot');
    const robot = await failure({ id: 'robot', url: '/photos/one-face.png' });
    assert.match(robot.thrown, /^exprgen-character: faces drive the characters of the manifest, a glTF whose morph targets carry ARKit's blendshape names, a VRM avatar with VRM's expression presets, or a glTF given a `pose-map`; this `src` has none of these/);
    assert.deepEqual(await rigOf(page, 'robot'), { Angry: 0, Surprised: 0, Sad: 0 });
    assert.deepEqual(page.errors, []);
    await page.close();
  });

  test('follows the visitor\'s camera live until stopped; a camera it may not use gets the reason', async () => {
    const transfer = spawnSync(EXPRGEN, ['transfer', '--json', join(photos, 'one-face.png')], { encoding: 'utf8' });
    assert.equal(transfer.status, 0, `exprgen transfer failed: ${transfer.stderr}`);
    const reference = JSON.parse(transfer.stdout);
    const body = '<exprgen-character id="mira" character="mira" camera-input></exprgen-character>';
    const page = await openEmbedder(body, { permissions: ['camera'] });
    await settledWidget(page, 'mira');
    const transfers = async () => (await eventsOf(page, 'mira')).filter((event) => event.type === 'transfer');
    const button = page.locator('#mira').locator('.camera-input');
    assert.equal(await button.textContent(), 'Camera');
    await button.click();
    // Several frames read, one after another, each followed by Mira.
    await page.waitForFunction(() => window.widgetEvents.filter((event) => event.type === 'transfer').length >= 3, null, { timeout: LOAD_TIMEOUT_MS });
    assert.equal(await button.textContent(), 'Stop camera');
    assert.equal(await page.evaluate(() => document.getElementById('mira').cameraActive), true);
    const last = (await transfers()).at(-1).detail;
    assert.equal(last.source, 'camera');
    // 4:2:0 video of the PNG: a few hundredths of rig from what the PNG gives (as in the viewer's test).
    for (const [name, value] of Object.entries(reference.rigs.mira)) {
      assert.ok(Math.abs(last.rig[name] - value) < 0.08, `mira.${name}: ${last.rig[name]} live, ${value} from exprgen transfer`);
    }

    // Stopped, no frame is read any more and Mira keeps the last expression.
    await button.click();
    assert.equal(await button.textContent(), 'Camera');
    assert.equal(await page.evaluate(() => document.getElementById('mira').cameraActive), false);
    await settledWidget(page, 'mira');
    const count = (await transfers()).length;
    const rig = await rigOf(page, 'mira');
    await page.waitForTimeout(500);
    assert.equal((await transfers()).length, count, 'frames were still read after the stop');
    assert.deepEqual(await rigOf(page, 'mira'), rig);
    assert.deepEqual((await eventsOf(page, 'mira')).filter((event) => event.type === 'error'), []);
    assert.deepEqual(page.errors, []);
    await page.close();

    const denied = await openEmbedder(body);
    await settledWidget(denied, 'mira');
    const refused = await denied.evaluate(async () => {
      const element = document.getElementById('mira');
      try {
        await element.startCamera();
        return 'started';
      } catch (error) {
        return { thrown: error.message, notice: element.shadowRoot.querySelector('.notice').textContent, active: element.cameraActive };
      }
    });
    const reason = 'exprgen-character: could not use the camera: CameraFeed: the browser was not allowed to use the camera; allow it in the site settings and try again';
    assert.deepEqual(refused, { thrown: reason, notice: `${reason}. The character keeps its expression.`, active: false });
    assert.deepEqual(denied.errors, []);
    await denied.close();
  });
});
