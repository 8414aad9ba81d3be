"""Where things live in a checkout. Every module asks here instead of building paths itself."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
MODELS_DIR = REPO_ROOT / "models"
CHARACTERS_DIR = MODELS_DIR / "characters"
MANIFEST_PATH = MODELS_DIR / "manifest.json"
WEB_DIST_DIR = REPO_ROOT / "web" / "dist"
SHARED_DIR = REPO_ROOT.parent / "shared"
SHARED_DATA_DIR = SHARED_DIR / "data"
# Decoded copies of the research data sets (never committed: their terms forbid redistribution).
DATA_CACHE_DIR = REPO_ROOT / "var" / "data"
# Training runs: every stage's checkpoints (`exprgen train`).
RUNS_DIR = REPO_ROOT / "var" / "runs"
REPORTS_DIR = REPO_ROOT / "reports"
