"""The one checkpoint format of every trained network (exprgen.stages): what a stage wrote, written whole.

    save_checkpoint(path, "fcnn", {"model_config": ..., "train_config": ..., "model": ..., "history": ...,
                                   "command": ...})
    checkpoint = load_checkpoint(path, "fcnn")   # UserError for a missing file, another stage's, or no checkpoint

A checkpoint is a dict saved by torch (plain tensors and JSON-like values: `weights_only` loading reads it):
its format, its stage's name, the network's and the recipe's configuration, the weights, the history of the
epochs trained and the command that makes it; the pipeline adds its cache key once the stage is finished.
It is written atomically (exprgen_core.files.write_atomically): a kill mid-save keeps the previous one.
"""

import io
from pathlib import Path

import torch

from exprgen_core.errors import UserError
from exprgen_core.files import write_atomically

FORMAT = "exprgen-checkpoint/1"
# What earlier versions wrote, still read: the HCNN's own format, and the later stages' (same fields).
EARLIER_FORMATS = {"exprgen-hcnn-checkpoint/1": "hcnn", "exprgen-stage-checkpoint/1": None}


def save_checkpoint(path: Path, stage: str, contents: dict) -> None:
    """Write `contents` (model_config, train_config, model, history, command, ...) as `stage`'s checkpoint."""
    buffer = io.BytesIO()
    torch.save({**contents, "format": FORMAT, "stage": stage}, buffer)
    write_atomically(path, buffer.getvalue())


def load_checkpoint(path: Path, stage: str) -> dict:
    """The checkpoint `save_checkpoint` wrote for `stage` (or an earlier version's); UserError for anything
    else, naming the command that makes it."""
    command = "`exprgen train hcnn` or `exprgen train all`" if stage == "hcnn" else "`exprgen train all`"
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise UserError(f"checkpoint {path} does not exist; {command} writes it") from None
    except Exception as error:  # torch raises many types for files that are no checkpoint
        raise UserError(f"{path} is not a readable checkpoint ({error})") from None
    if isinstance(checkpoint, dict) and checkpoint.get("format") in EARLIER_FORMATS:
        checkpoint = {**checkpoint, "format": FORMAT,
                      "stage": EARLIER_FORMATS[checkpoint["format"]] or checkpoint.get("stage")}
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != FORMAT or checkpoint.get("stage") != stage:
        raise UserError(f"{path} is not a {stage} checkpoint (written by {command})")
    return checkpoint
