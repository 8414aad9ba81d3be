"""One stage of `exprgen train all`: a network, how it trains and how it is rebuilt from its checkpoint.

    class FcnnStage(Stage):
        name = "fcnn"
        needs = ("scnn", "humans")   # whose keys make this stage's key, in order: stages, or StageInputs.keys
        def train(self, inputs, path, command) -> dict: ...       # the checkpoint's contents
        def from_checkpoint(self, checkpoint, inputs): ...         # the trained network

The pipeline (exprgen.stages.pipeline) runs the stages in order. A stage's key is a digest of its
configuration and of the keys of what it needs; a checkpoint carrying that key is loaded, anything else
(missing, unreadable, another configuration, something upstream changed) is trained again.
"""

import hashlib
import json
from abc import ABC, abstractmethod
from dataclasses import asdict
from pathlib import Path

from exprgen.checkpoints import load_checkpoint, save_checkpoint
from exprgen_core.errors import UserError


def stage_key(config: dict | None, upstream: list | dict) -> str:
    """A digest of a configuration and of the keys (or values) it builds on."""
    text = json.dumps({"config": config, "upstream": upstream}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


class Stage(ABC):
    """A stage trained from its configuration and the networks and data of the stages before it."""

    name: str
    """Its checkpoint folder under the runs folder, and the checkpoint's `stage`."""
    needs: tuple[str, ...] = ()
    """The stages (and StageInputs.keys entries) it builds on, in the order their keys enter its own."""

    def __init__(self, config) -> None:
        self.config = config

    def key(self, upstream: list) -> str:
        """This stage's key from the keys of `needs`, in that order."""
        return stage_key(asdict(self.config), upstream)

    def finished(self, path: Path, key: str) -> dict | None:
        """The checkpoint at `path` if this stage finished it with `key`; None where it must train."""
        try:
            checkpoint = load_checkpoint(path, self.name)
        except UserError:
            return None  # missing, unreadable or another stage's: train it again
        return checkpoint if checkpoint.get("key") == key else None

    def run(self, inputs, path: Path, command: str, key: str) -> dict:
        """Train, then write the checkpoint with its key (only a finished stage counts as up to date)."""
        checkpoint = {**self.train(inputs, path, command), "key": key}
        save_checkpoint(path, self.name, checkpoint)
        return checkpoint

    def output_key(self, path: Path, key: str) -> str:
        """The key the stages that need this one build on."""
        return key

    @abstractmethod
    def train(self, inputs, path: Path, command: str) -> dict:
        """Train from `inputs` (exprgen.stages.inputs.StageInputs), writing checkpoints to `path` as it goes;
        return the last one's contents. `command` is recorded as the way to make it again."""

    @abstractmethod
    def from_checkpoint(self, checkpoint: dict, inputs):
        """The trained network (in evaluation mode) of one of this stage's checkpoints."""
