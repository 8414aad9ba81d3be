"""The characters the server knows: names and rig parameters, from `models/manifest.json`."""

from pathlib import Path

from fastapi import HTTPException

from exprgen_core.errors import UserError
from exprgen_core.manifest import read_manifest


def character_parameters(models_dir: Path) -> dict[str, set[str]]:
    """{character name: its rig parameter names}; 503 when the manifest cannot be read or is not valid."""
    try:
        characters = read_manifest(models_dir / "manifest.json").get("characters", [])
    except UserError as error:
        raise HTTPException(503, f"The characters' manifest cannot be used: {error}") from None
    return {c["name"]: {p["name"] for p in c["parameters"]} for c in characters}
