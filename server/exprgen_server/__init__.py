"""ExprGen's thin web server: the built web app, `models/`, and a small JSON API under `/api/`."""
