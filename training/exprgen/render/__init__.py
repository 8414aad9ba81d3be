"""Renders characters with the viewer's three.js stage in headless Chromium (`exprgen render`)."""
