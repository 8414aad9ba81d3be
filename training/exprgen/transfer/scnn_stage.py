"""Training the SCNN on the character expression database (paper section 4.1).

    scnn, checkpoint = train_scnn(ScnnTrainConfig(), hcnn, database, out_path, command)

One character (`held_out`, Bolt by default) stays out of training, so the transfer has a character the SCNN
has not seen, the paper's second C-MLP path. The same code trains the evaluation's judge: an SCNN from
random weights on every character (`ScnnTrainConfig.judge()`), so that an agreement measured with it owes
nothing to the HCNN's weights.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from exprgen.data.characters import CharacterImages
from exprgen.networks.augment import AugmentConfig
from exprgen.networks.fit import SgdRecipe, fit_epochs
from exprgen.networks.hcnn import Hcnn
from exprgen.networks.scnn import scnn_from_hcnn
from exprgen.transfer.checkpoints import save_stage
from exprgen.transfer.data import batched, network_input, split

STAGE = "scnn"


@dataclass(frozen=True)
class ScnnTrainConfig(SgdRecipe):
    held_out: str | None = "bolt"
    validation_fraction: float = 0.1
    from_scratch: bool = False
    """Random initial weights instead of the HCNN's (the judge)."""
    augment: AugmentConfig = field(default_factory=lambda: AugmentConfig(max_rotation=10.0, max_zoom=1.15,
                                                                         max_shift=0.05))
    """Milder than the HCNN's: the renders are framed alike, so less is needed to look like one another."""

    @classmethod
    def judge(cls) -> "ScnnTrainConfig":
        """The evaluation's independent reader: every character, random weights, another seed; from scratch it
        needs the HCNN's learning rate and more epochs."""
        return cls(epochs=14, lr=0.05, warmup_epochs=1.0, seed=1, held_out=None, from_scratch=True)


def train_scnn(config: ScnnTrainConfig, hcnn: Hcnn, database: dict[str, CharacterImages], out_path: Path,
               command: str, stage: str = STAGE) -> tuple[Hcnn, dict]:
    """Train on every character of `database` but `config.held_out`; returns the model and its checkpoint
    (also written to `out_path`)."""
    torch.manual_seed(config.seed)
    model = Hcnn(hcnn.config) if config.from_scratch else scnn_from_hcnn(hcnn, config.seed)
    trained = [name for name in database if name != config.held_out]
    parts = {name: split(len(database[name]), config.validation_fraction, config.seed) for name in trained}
    images = np.concatenate([database[name].images[parts[name][0]] for name in trained])
    labels = np.concatenate([database[name].labels[parts[name][0]] for name in trained])
    validation = {name: database[name].subset(parts[name][1]) for name in trained}
    if config.held_out is not None and config.held_out in database:
        validation[config.held_out] = database[config.held_out]
    validation_inputs = {name: (network_input(v.images), torch.from_numpy(v.labels)) for name, v in validation.items()}
    optimizer = config.optimizer(model)

    def loss(logits: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, float]:
        return F.cross_entropy(logits, y), float((logits.argmax(1) == y).sum())

    def validate() -> dict:
        return {f"{name}_accuracy": float((batched(model, x).argmax(1) == y).float().mean())
                for name, (x, y) in validation_inputs.items()}

    checkpoint: dict = {}

    def save(history: list[dict]) -> None:
        checkpoint.update({
            "model_config": model.config.as_dict(),
            "train_config": config.as_dict(),
            "characters": trained,
            "model": model.state_dict(),
            "history": history,
            "command": command,
        })
        save_stage(out_path, stage, checkpoint)

    fit_epochs(model, optimizer, config.plan(), network_input(images), torch.from_numpy(labels), loss, validate,
               [], save, score_name="train_accuracy")
    return model.eval(), checkpoint
