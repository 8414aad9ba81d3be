"""Training the 3D-CNN (paper section 4.2.1): human images in, the rig of the primary character image the
f-CNN matches best out (targets made by exprgen.transfer.fcnn_stage.best_matches)."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from exprgen.networks.fit import SgdRecipe, fit_epochs
from exprgen.networks.hcnn import Hcnn
from exprgen.networks.rigcnn import RigCnn, mirror_permutation
from exprgen.transfer.checkpoints import save_stage
from exprgen.transfer.data import batched

STAGE = "rigcnn"


@dataclass(frozen=True)
class RigTrainConfig(SgdRecipe):
    """SgdRecipe with the HCNN's augmentation; a mirrored face gets its rig mirrored (left and right controls
    swapped)."""

    epochs: int = 6


def train_rigcnn(config: RigTrainConfig, hcnn: Hcnn, character: str, parameters: tuple[str, ...],
                 inputs: torch.Tensor, targets: torch.Tensor, validation_inputs: torch.Tensor,
                 validation_targets: torch.Tensor, out_path: Path, command: str) -> tuple[RigCnn, dict]:
    """Train on (N, 1, 48, 48) network inputs and their (N, parameters) target rigs; the validation set is
    scored by mean absolute error, beside what always answering the mean target rig would score."""
    model = RigCnn.from_hcnn(hcnn, character, parameters, config.seed)
    with torch.no_grad():  # start at the mean target rig rather than 0.5 everywhere (most controls rest near 0)
        model.head[-1].bias.copy_(torch.logit(targets.mean(0).clamp(0.01, 0.99)))
    optimizer = config.optimizer(model)
    permutation = torch.tensor(mirror_permutation(parameters))
    mean_rig_error = float((validation_targets - targets.mean(0)).abs().mean())

    def loss(rigs: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, float]:
        # The squared error of the whole rig per face, not per parameter: averaged over the 29 parameters as
        # well, the gradient was a 29th as large and the network never left the mean rig (validation error
        # 0.102 against the mean's 0.100 after two epochs, where this learned 0.075 in one).
        return (rigs - y).square().sum(1).mean(), float((rigs - y).abs().mean(1).sum())

    def validate() -> dict:
        error = float((batched(model, validation_inputs) - validation_targets).abs().mean())
        return {"validation_mae": error, "mean_rig_mae": mean_rig_error}

    checkpoint: dict = {}

    def save(history: list[dict]) -> None:
        checkpoint.update({"model_config": model.config.as_dict(), "train_config": config.as_dict(),
                           "model": model.state_dict(), "history": history, "command": command})
        save_stage(out_path, STAGE, checkpoint)

    fit_epochs(model, optimizer, config.plan(), inputs, targets, loss, validate, [], save,
               mirror_targets=lambda rigs: rigs[:, permutation], score_name="train_mae")
    return model.eval(), checkpoint


def rig_targets(rigs: np.ndarray, matches: torch.Tensor) -> torch.Tensor:
    """(N, parameters) float32 targets: the rigs of the matched character images."""
    return torch.from_numpy(np.asarray(rigs, dtype=np.float32)[matches.numpy()])
