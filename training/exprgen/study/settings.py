"""A study's settings as a file a researcher edits: TOML with a comment on every field (or JSON), read and
checked as the server checks them, and written from a study that exists (to copy it).

    exprgen study template > study.toml       # every field, its meaning and default (study_template)
    exprgen study create study.toml           # read_study_file, then POST /api/studies
    exprgen study show 3 --settings           # study 3's settings in the same form (settings_toml)

The fields, their descriptions, defaults and examples are the server's (`exprgen_server.schemas.StudyCreate`),
so the file and the API cannot drift apart.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from exprgen_core.errors import UserError

CHECKS = "attention_checks"


def _fields():
    from exprgen_server.schemas import AttentionCheck, StudyCreate

    return StudyCreate, AttentionCheck


def _value(value) -> str:
    """A TOML value: JSON's strings, integers and booleans are TOML's too."""
    return json.dumps(value, ensure_ascii=False)


def _comment(info) -> str:
    text = (info.description or "").rstrip(".")
    if info.is_required():
        text += ". Required."
    else:
        default = info.get_default(call_default_factory=True)
        text += f". Default: {_value(default)}." if default != [] else ". Optional."
    return f"# {text[0].upper()}{text[1:]}"


def settings_toml(values: dict, header: str) -> str:
    """`values` (a study's settings) as commented TOML, `header` as its first comment lines."""
    model, check_model = _fields()
    lines = [f"# {line}" if line else "#" for line in header.splitlines()] + [""]
    for name, info in model.model_fields.items():
        if name == CHECKS:
            continue
        lines += [_comment(info), f"{name} = {_value(values[name])}", ""]
    lines.append(_comment(model.model_fields[CHECKS]) + " One [[attention_checks]] table each.")
    for check in values[CHECKS]:
        lines.append("[[attention_checks]]")
        lines += [f"{name} = {_value(check[name])}  {_comment(info)}"
                  for name, info in check_model.model_fields.items()]
    return "\n".join(lines).rstrip() + "\n"


def study_template() -> str:
    """Every field with its example or default, ready to edit."""
    model, check_model = _fields()

    def example(info):
        return info.examples[0] if info.examples else info.get_default(call_default_factory=True)

    values = {name: example(info) for name, info in model.model_fields.items()}
    values[CHECKS] = [{name: example(info) for name, info in check_model.model_fields.items()}]
    return settings_toml(values, "A rating study's settings: edit, then `exprgen study create THIS_FILE`.\n"
                                 "Strings take \\n for a new line; delete a field that has a default to keep it.")


def read_study_file(path: Path) -> dict:
    """The settings in `path` (.toml or .json), checked as the server checks them; UserError naming the file, the
    field and what is wrong."""
    from pydantic import ValidationError

    model, _ = _fields()
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UserError(f"{path} is not UTF-8 text; save it as UTF-8 TOML or JSON") from None
    try:
        values = json.loads(text) if path.suffix.lower() == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as error:
        kind = "JSON" if path.suffix.lower() == ".json" else "TOML"
        raise UserError(f"{path} is not valid {kind} ({error}); `exprgen study template` writes a file to start "
                        "from") from None
    try:
        return model.model_validate(values).model_dump(mode="json")
    except ValidationError as error:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'the file'}: {e['msg']}" for e in error.errors())
        raise UserError(f"{path}: {problems}") from None
