"""The characters the server knows: names and rig parameters, from `models/manifest.json`."""

import json
from pathlib import Path

from fastapi import HTTPException


def character_parameters(models_dir: Path) -> dict[str, set[str]]:
    """{character name: its rig parameter names}; 503 when the manifest cannot be read."""
    manifest = models_dir / "manifest.json"
    try:
        characters = json.loads(manifest.read_text())["characters"]
        return {c["name"]: {p["name"] for p in c["parameters"]} for c in characters}
    except (OSError, ValueError, KeyError, TypeError) as error:
        raise HTTPException(503, f"The characters' manifest {manifest} cannot be read ({error}).") from None
