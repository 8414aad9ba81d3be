import '../styles/viewer.css';
import { ViewerApp } from './ViewerApp.js';

const viewer = new ViewerApp({ search: window.location.search });
viewer.connect(document.getElementById('viewer'));

// A handle for the console and the end-to-end tests: the panels, their models and their stages.
window.exprgenViewer = viewer;
