import { RenderHarness } from './RenderHarness.js';

// The handle `exprgen render` (training/exprgen/render/renderer.py) waits for and drives.
window.exprgenRender = new RenderHarness(document.getElementById('stage'));
