import { RenderHarness } from './RenderHarness.js';

// `render.html?antialias=0` trades smooth edges for speed (see CharacterStage); the default is the viewer's look.
const antialias = new URLSearchParams(window.location.search).get('antialias') !== '0';

// The handle `exprgen render` (training/exprgen/render/renderer.py) waits for and drives.
window.exprgenRender = new RenderHarness(document.getElementById('stage'), { antialias });
