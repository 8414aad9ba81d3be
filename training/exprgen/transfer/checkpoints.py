"""Checkpoints of the transfer stages: each carries its stage, configurations, weights, history and the
command that makes it, and is written atomically (a kill mid-save keeps the previous one)."""

from pathlib import Path

import torch

from exprgen.caches import write_torch_atomically
from exprgen_core.errors import UserError

FORMAT = "exprgen-stage-checkpoint/1"


def save_stage(path: Path, stage: str, contents: dict) -> None:
    """Write `contents` (model_config, train_config, model, history, ... ) as `stage`'s checkpoint."""
    write_torch_atomically(path, {"format": FORMAT, "stage": stage, **contents})


def load_stage(path: Path, stage: str) -> dict:
    """The checkpoint `save_stage` wrote for `stage`; UserError for anything else."""
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise UserError(f"checkpoint {path} does not exist; run `exprgen train {stage}` (or `exprgen train all`)") \
            from None
    except Exception as error:  # torch raises many types for files that are no checkpoint
        raise UserError(f"{path} is not a readable checkpoint ({error})") from None
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != FORMAT or checkpoint.get("stage") != stage:
        raise UserError(f"{path} is not a {stage} checkpoint (written by `exprgen train {stage}`)")
    return checkpoint
