"""Where things live in a checkout. Every module asks here instead of building paths itself."""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
MODELS_DIR = REPO_ROOT / "models"
CHARACTERS_DIR = MODELS_DIR / "characters"
# Sample avatars in other people's conventions (an ARKit head, VRM files): `exprgen characters build` writes them.
AVATARS_DIR = MODELS_DIR / "avatars"
# ARKit's 52 blendshape names and how the primary's rig drives them; the web app reads the same file.
ARKIT_SHAPES_PATH = Path(__file__).resolve().parent / "arkit.json"
# How a VRM avatar's expressions follow the primary's rig; the web app reads the same file.
VRM_EXPRESSIONS_PATH = Path(__file__).resolve().parent / "vrm.json"
MANIFEST_PATH = MODELS_DIR / "manifest.json"
WEB_DIST_DIR = REPO_ROOT / "web" / "dist"
SHARED_DIR = REPO_ROOT.parent / "shared"
SHARED_DATA_DIR = SHARED_DIR / "data"
# Decoded copies of the research data sets (never committed: their terms forbid redistribution).
DATA_CACHE_DIR = REPO_ROOT / "var" / "data"
# Training runs: every stage's checkpoints (`exprgen train`).
RUNS_DIR = REPO_ROOT / "var" / "runs"
REPORTS_DIR = REPO_ROOT / "reports"
