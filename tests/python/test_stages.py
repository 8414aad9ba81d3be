"""Training as a list of stages: the one checkpoint format, a stage's key, and the order of `exprgen train all`
(the quick pipeline itself is test_transfer's)."""

from dataclasses import replace

import pytest
import torch

from exprgen.checkpoints import FORMAT, load_checkpoint, save_checkpoint
from exprgen.stages.inputs import DATA_KEYS, StageInputs
from exprgen.stages.pipeline import PipelineConfig, stages
from exprgen.stages.stage import Stage
from exprgen_core.errors import UserError
from exprgen_core.manifest import read_manifest
from exprgen_core.paths import MANIFEST_PATH


class Counting(Stage):
    """A stage whose network is the number of times it trained."""

    name = "counting"

    def __init__(self) -> None:
        super().__init__(PipelineConfig().cmlp)
        self.trained = 0

    def train(self, inputs, path, command):
        self.trained += 1
        return {"model": {"weight": torch.full((2,), float(self.trained))}, "history": [{"epoch": 1}],
                "command": command}

    def from_checkpoint(self, checkpoint, inputs):
        return int(checkpoint["model"]["weight"][0])


def test_a_checkpoint_is_read_back_as_its_stage_and_refused_as_another(tmp_path):
    path = tmp_path / "fcnn" / "last.pt"
    save_checkpoint(path, "fcnn", {"model": {"w": torch.ones(3)}, "history": [{"epoch": 1, "loss": 0.5}]})
    checkpoint = load_checkpoint(path, "fcnn")
    assert checkpoint["format"] == FORMAT and checkpoint["stage"] == "fcnn"
    assert torch.equal(checkpoint["model"]["w"], torch.ones(3)) and checkpoint["history"][0]["loss"] == 0.5
    with pytest.raises(UserError, match=r"is not a scnn checkpoint \(written by `exprgen train all`\)"):
        load_checkpoint(path, "scnn")
    assert list(path.parent.iterdir()) == [path], "the atomic writer leaves nothing beside the checkpoint"


def test_checkpoints_of_the_earlier_formats_are_still_read(tmp_path):
    torch.save({"format": "exprgen-hcnn-checkpoint/1", "model": {}, "history": []}, tmp_path / "hcnn.pt")
    torch.save({"format": "exprgen-stage-checkpoint/1", "stage": "rigcnn", "history": []}, tmp_path / "rig.pt")
    assert load_checkpoint(tmp_path / "hcnn.pt", "hcnn")["stage"] == "hcnn"
    assert load_checkpoint(tmp_path / "rig.pt", "rigcnn")["stage"] == "rigcnn"
    with pytest.raises(UserError, match="is not a fcnn checkpoint"):
        load_checkpoint(tmp_path / "rig.pt", "fcnn")


def test_a_missing_or_broken_checkpoint_names_what_makes_it(tmp_path):
    with pytest.raises(UserError, match=r"does not exist; `exprgen train hcnn` or `exprgen train all` writes it"):
        load_checkpoint(tmp_path / "none.pt", "hcnn")
    (tmp_path / "broken.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="is not a readable checkpoint"):
        load_checkpoint(tmp_path / "broken.pt", "judge")


def test_a_stage_is_up_to_date_only_with_its_own_key(tmp_path):
    stage, path = Counting(), tmp_path / "counting" / "last.pt"
    assert stage.finished(path, "key-1") is None
    checkpoint = stage.run(None, path, "exprgen train all", "key-1")
    assert stage.from_checkpoint(checkpoint, None) == 1
    found = stage.finished(path, "key-1")
    assert found is not None and found["key"] == "key-1" and stage.from_checkpoint(found, None) == 1
    assert stage.finished(path, "key-2") is None, "another configuration or anything upstream changed"
    path.write_bytes(b"half a file")
    assert stage.finished(path, "key-1") is None
    assert stage.key(["a", "b"]) != stage.key(["b", "a"]), "the upstream keys count in their order"
    assert stage.key(["a"]) == Counting().key(["a"]), "a key follows the configuration and the upstream keys only"
    other = Counting()
    other.config = replace(other.config, epochs=other.config.epochs + 1)
    assert other.key(["a"]) != stage.key(["a"])


def test_every_stage_comes_after_what_it_needs_and_each_secondary_has_its_cmlp(tmp_path):
    config = PipelineConfig.quick()
    inputs = StageInputs(config, tmp_path, MANIFEST_PATH)
    ordered = stages(config, inputs)
    names = [stage.name for stage in ordered]
    assert names[0] == "hcnn" and len(set(names)) == len(names)
    for index, stage in enumerate(ordered):
        for need in stage.needs:
            assert need in names[:index] or need in DATA_KEYS, (stage.name, need)
    secondaries = [entry["name"] for entry in read_manifest(MANIFEST_PATH)["characters"]
                   if entry["role"] == "secondary"]
    assert [name for name in names if name.startswith("cmlp-")] == [f"cmlp-{name}" for name in secondaries]
    assert {stage.name: stage.config for stage in ordered}["judge"] == config.judge
