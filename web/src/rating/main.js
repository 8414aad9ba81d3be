import '../styles/rating.css';
import { RatingApp } from './RatingApp.js';

const app = new RatingApp({ search: window.location.search });
app.connect(document.getElementById('rating'));

// A handle for the end-to-end tests.
window.exprgenRating = app;
