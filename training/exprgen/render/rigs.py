"""Reading rigs that users hand to `exprgen render`, with errors that name the file, line and problem.

The render page checks rigs too; checking here as well means a bad line 90,000 of a data set fails in a
second, before Chromium starts and before any image is written.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from exprgen_core.errors import UserError


def character_entry(manifest: dict[str, Any], name: str) -> dict[str, Any]:
    """The manifest entry of character `name`; UserError listing the known characters otherwise."""
    for entry in manifest["characters"]:
        if entry["name"] == name:
            return entry
    known = ", ".join(entry["name"] for entry in manifest["characters"])
    raise UserError(f"unknown character {name!r}; known characters: {known}")


def check_rig(rig: Any, parameters: list[str], where: str) -> dict[str, float]:
    """`rig` with every parameter filled in (missing = 0), in rig order.

    UserError, prefixed with `where`, for anything but an object of known parameter names to numbers in
    [0, 1].
    """
    if not isinstance(rig, dict):
        raise UserError(f"{where}: a rig must be a JSON object of parameter name to value, got {_kind(rig)}")
    known = set(parameters)
    for name, value in rig.items():
        if name not in known:
            raise UserError(f"{where}: unknown parameter {name!r}; known parameters: {', '.join(parameters)}")
        # bool is an int in Python, but `true` is not a weight.
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise UserError(f"{where}: parameter {name!r} must be a number in [0, 1], got {json.dumps(value)}")
        if not 0 <= value <= 1:
            raise UserError(f"{where}: parameter {name!r} is {value}, outside [0, 1]")
    return {name: float(rig.get(name, 0.0)) for name in parameters}


def read_rig_file(path: Path, parameters: list[str]) -> dict[str, float]:
    """One rig from a JSON file."""
    text = _read_text(path)
    try:
        rig = json.loads(text)
    except json.JSONDecodeError as error:
        raise UserError(f"{path}: not valid JSON ({error})") from None
    return check_rig(rig, parameters, str(path))


def read_rig_lines(path: Path, parameters: list[str]) -> list[dict[str, float]]:
    """Rigs from a JSON Lines file: one rig object per line, line N is image N (so no blank lines inside)."""
    rigs = []
    for number, line in enumerate(_read_text(path).rstrip().splitlines(), start=1):
        where = f"{path}, line {number}"
        if not line.strip():
            raise UserError(f"{where}: empty line; each line must hold one rig object")
        try:
            rig = json.loads(line)
        except json.JSONDecodeError as error:
            raise UserError(f"{where}: not valid JSON ({error})") from None
        rigs.append(check_rig(rig, parameters, where))
    if not rigs:
        raise UserError(f"{path}: no rigs in the file")
    return rigs


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a rig file") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a UTF-8 text file") from None


def _kind(value: Any) -> str:
    return {list: "an array", str: "a string", type(None): "null", bool: "a boolean"}.get(type(value), "a number")
