import * as ort from 'onnxruntime-web';

import '../styles/viewer.css';
import { ViewerApp } from './ViewerApp.js';

// One WASM thread: a photo's networks take tens of milliseconds on one, and onnxruntime-web's worker threads
// would start from the bundled chunk's URL, which is this page's code, not onnxruntime's.
ort.env.wasm.numThreads = 1;

const viewer = new ViewerApp({ search: window.location.search });
viewer.connect(document.getElementById('viewer'));

// A handle for the console and the end-to-end tests: the panels, their models and their stages.
window.exprgenViewer = viewer;
