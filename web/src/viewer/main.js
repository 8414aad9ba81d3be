import '../styles/viewer.css';
import { configureOnnxRuntime } from '../transfer/configureOnnxRuntime.js';
import { ViewerApp } from './ViewerApp.js';

// The app's build puts onnxruntime's loader and WebAssembly in ort/ beside its pages (web/vite.config.js).
configureOnnxRuntime(new URL('ort/', document.baseURI));

const viewer = new ViewerApp({ search: window.location.search });
viewer.connect(document.getElementById('viewer'));

// A handle for the console and the end-to-end tests: the panels, their models and their stages.
window.exprgenViewer = viewer;
