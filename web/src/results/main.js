import '../styles/results.css';
import { ResultsApp } from './ResultsApp.js';

const app = new ResultsApp({ search: window.location.search });
app.connect(document.getElementById('results'));

// A handle for the end-to-end tests.
window.exprgenResults = app;
