"""models/manifest.json and its schema (core/exprgen_core/manifest.schema.json): the committed manifest keeps it,
writers refuse to write what breaks it and keep the file as it was, readers name what is wrong."""

import copy
import json

import pytest

from exprgen_core.errors import UserError
from exprgen_core.manifest import SCHEMA_PATH, manifest_problems, read_manifest, update_manifest
from exprgen_core.paths import MANIFEST_PATH


@pytest.fixture
def committed() -> dict:
    return json.loads(MANIFEST_PATH.read_text())


def test_the_committed_manifest_keeps_the_schema(committed):
    assert manifest_problems(committed) == []
    assert read_manifest() == committed


def broken(manifest: dict, change) -> dict:
    manifest = copy.deepcopy(manifest)
    change(manifest)
    return manifest


@pytest.mark.parametrize("change, problem", [
    (lambda m: m.update(version=2), "version: 1 was expected"),
    (lambda m: m.update(classes=["joy", "joy"]), "classes: ['joy', 'joy'] has non-unique elements"),
    (lambda m: m["characters"][0]["view"].update(fov=200), "characters[0].view.fov: 200 is greater than or equal "
                                                           "to the maximum of 180"),
    (lambda m: m["characters"][1]["keyPoses"][0]["rig"].update(blink=3), "characters[1].keyPoses[0].rig.blink: 3 "
                                                                         "is greater than the maximum of 1"),
    (lambda m: m["characters"][2].pop("parameters"), "characters[2]: 'parameters' is a required property"),
    (lambda m: m["characters"][0].update(role="hero"), "characters[0].role: 'hero' is not one of"),
    (lambda m: m["networks"][2].pop("outputs"), "networks[2]: 'outputs' is a required property"),
    (lambda m: m["networks"][2]["inputs"][0].update(shape=[0, 1]), "networks[2].inputs[0].shape[0]: 0 is not "
                                                                   "valid under any of the given schemas"),
    (lambda m: m["networks"][0].update(sha256="abc"), "networks[0].sha256: 'abc' does not match"),
])
def test_each_break_of_the_schema_is_named_where_it_is(committed, change, problem):
    problems = manifest_problems(broken(committed, change))
    assert len(problems) == 1 and problems[0].startswith(problem), problems


def test_a_quoted_value_is_cut_short():
    problems = manifest_problems({"version": 1, "characters": [{"name": "x" * 1000}]})
    assert problems and all(len(problem) < 300 for problem in problems)


def test_reading_a_broken_manifest_names_the_file_the_schema_and_the_first_problem(tmp_path, committed):
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(broken(committed, lambda m: (m.pop("version"), m["characters"][0].pop("file")))))
    with pytest.raises(UserError) as raised:
        read_manifest(path)
    assert str(raised.value) == (f"{path} is not a valid manifest ({SCHEMA_PATH.name}): the manifest: 'version' is "
                                 "a required property (and 1 more)")


def test_a_write_that_would_break_it_leaves_the_file_as_it_was(tmp_path, committed):
    path = tmp_path / "manifest.json"
    path.write_text(json.dumps(committed))
    before = path.read_bytes()
    with pytest.raises(UserError, match=r"networks\[\d\]: 'inputs' is a required property"):
        update_manifest(path, networks=[{"name": "hcnn", "file": "hcnn.onnx"}])
    assert path.read_bytes() == before
    written = update_manifest(path, networks=[{"name": "calibration", "note": "no file, no tensors"}])
    assert written["networks"][-1]["name"] == "calibration" and read_manifest(path) == written


def test_a_first_write_starts_a_manifest_of_this_version(tmp_path):
    written = update_manifest(tmp_path / "manifest.json", {"classes": ["joy", "neutral"]})
    assert written == {"version": 1, "classes": ["joy", "neutral"], "networks": []}
