"""models/manifest.json, the one description of models/ that clients read, and atomic file writes.

Several commands write into models/ (`exprgen characters build`, `exprgen face convert`, the network
exports); each replaces only its own part of the manifest and keeps the rest as it is.
"""

import json
import os
from pathlib import Path

from exprgen_core import paths
from exprgen_core.errors import UserError


def write_atomically(path: Path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path`, then rename it: readers (the server, a concurrent
    build) see the old file or the new one, never half of one. OSError if it cannot be written."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary.write_bytes(data)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


def read_manifest(manifest_path: Path = paths.MANIFEST_PATH) -> dict:
    """The parsed manifest; UserError when it is missing or not JSON."""
    try:
        return json.loads(manifest_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{manifest_path} is missing; run `exprgen characters build`") from None
    except json.JSONDecodeError as error:
        raise UserError(f"{manifest_path} is not valid JSON: {error}") from None


def update_manifest(manifest_path: Path, fields: dict | None = None, networks: list[dict] = ()) -> dict:
    """Set top-level `fields` and replace (by name) or append `networks` entries; keep everything else.

    Returns the manifest as written.
    """
    manifest = read_manifest(manifest_path) if manifest_path.exists() else {}
    manifest.update(fields or {})
    by_name = {entry["name"]: entry for entry in manifest.get("networks", [])}
    by_name.update({entry["name"]: entry for entry in networks})
    manifest["networks"] = list(by_name.values())
    write_atomically(manifest_path, (json.dumps(manifest, indent=2) + "\n").encode())
    return manifest


def expression_classes(manifest_path: Path = paths.MANIFEST_PATH) -> tuple[str, ...]:
    """The seven classes in the order every network and client uses: models/manifest.json `classes`."""
    classes = read_manifest(manifest_path).get("classes")
    if not isinstance(classes, list):
        raise UserError(f"{manifest_path} has no `classes` list; run `exprgen characters build`")
    return tuple(classes)
