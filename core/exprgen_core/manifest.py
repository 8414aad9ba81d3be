"""models/manifest.json, the one description of models/ that clients read.

Several commands write into models/ (`exprgen characters build`, `exprgen face convert`, the network
exports); each replaces only its own part of the manifest and keeps the rest as it is. Its shape is
`manifest.schema.json` beside this file, which the browser's reader validates against too: writing checks the
whole manifest before anything is written, reading checks it before anything uses it.
"""

import functools
import json
from pathlib import Path

from exprgen_core import paths
from exprgen_core.errors import UserError
from exprgen_core.files import write_atomically


SCHEMA_PATH = Path(__file__).with_name("manifest.schema.json")
MESSAGE_LIMIT = 200
"""A schema error's message quotes the offending value, which can be a whole character: cut it there."""


@functools.cache
def _validator():
    from jsonschema import Draft202012Validator

    schema = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def manifest_problems(manifest: object) -> list[str]:
    """Each way `manifest` breaks manifest.schema.json, as `where: what` (`characters[0].view.fov: ...`), in
    document order; empty when it keeps it."""
    errors = sorted(_validator().iter_errors(manifest), key=lambda error: [str(part) for part in error.absolute_path])
    problems = []
    for error in errors:
        where = "".join(f"[{part}]" if isinstance(part, int) else f".{part}" for part in error.absolute_path)
        message = error.message if len(error.message) <= MESSAGE_LIMIT else error.message[:MESSAGE_LIMIT] + "..."
        problems.append(f"{where.lstrip('.') or 'the manifest'}: {message}")
    return problems


def check_manifest(manifest: object, source: Path) -> None:
    """UserError naming the first of `manifest`'s problems (and how many more) unless it keeps the schema."""
    problems = manifest_problems(manifest)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise UserError(f"{source} is not a valid manifest ({SCHEMA_PATH.name}): {problems[0]}{more}")


def read_manifest(manifest_path: Path = paths.MANIFEST_PATH) -> dict:
    """The parsed manifest; UserError when it is missing, not JSON, or not the schema's shape."""
    try:
        manifest = json.loads(manifest_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{manifest_path} is missing; run `exprgen characters build`") from None
    except json.JSONDecodeError as error:
        raise UserError(f"{manifest_path} is not valid JSON: {error}") from None
    check_manifest(manifest, manifest_path)
    return manifest


def update_manifest(manifest_path: Path, fields: dict | None = None, networks: list[dict] = ()) -> dict:
    """Set top-level `fields` and replace (by name) or append `networks` entries; keep everything else.

    Returns the manifest as written. UserError, with the file left as it was, when the result would not keep
    the schema.
    """
    manifest = read_manifest(manifest_path) if manifest_path.exists() else {"version": 1}
    manifest.update(fields or {})
    by_name = {entry["name"]: entry for entry in manifest.get("networks", [])}
    by_name.update({entry["name"]: entry for entry in networks})
    manifest["networks"] = list(by_name.values())
    check_manifest(manifest, manifest_path)
    write_atomically(manifest_path, (json.dumps(manifest, indent=2) + "\n").encode())
    return manifest


def expression_classes(manifest_path: Path = paths.MANIFEST_PATH) -> tuple[str, ...]:
    """The seven classes in the order every network and client uses: models/manifest.json `classes`."""
    classes = read_manifest(manifest_path).get("classes")
    if not isinstance(classes, list):
        raise UserError(f"{manifest_path} has no `classes` list; run `exprgen characters build`")
    return tuple(classes)
