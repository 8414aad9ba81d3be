"""The SCNN stage and the judge's: training a reader on the character expression database (paper section 4.1).

    scnn, checkpoint = train_scnn(ScnnTrainConfig(), hcnn, database, out_path, command)

One character (`held_out`, Bolt by default) stays out of training, so the transfer has a character the SCNN
has not seen, the paper's second C-MLP path. The SCNN reads every image against its character's rest pose
(exprgen.networks.scnn.RestRelative); the pipeline adds the training variants (exprgen.characters.variants)
to its database, more faces to learn that reading from. The same code trains the evaluation's judge: a
plain reader from random weights on every shipped character and no variant (`ScnnTrainConfig.judge()`), so
that an agreement measured with it owes nothing to the HCNN's weights or to the rest-pose reading.
"""

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from exprgen.characters.specs import character
from exprgen.characters.variants import variant_specs, write_variants
from exprgen.checkpoints import save_checkpoint
from exprgen.data.characters import CharacterImages, build_character_database
from exprgen_core.paths import DATA_CACHE_DIR
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.networks.preprocess import batched, network_input, pair_input
from exprgen.networks.scnn import RestRelative, scnn_from_hcnn
from exprgen.stages.augment import AugmentConfig
from exprgen.stages.fit import SgdRecipe, fit_epochs, split
from exprgen.stages.stage import Stage

STAGE = "scnn"
VARIANTS_DIR = DATA_CACHE_DIR / "variants"  # the training variants' GLBs and manifest, rebuilt in seconds


@dataclass(frozen=True)
class ScnnTrainConfig(SgdRecipe):
    held_out: str | None = "bolt"
    validation_fraction: float = 0.1
    from_scratch: bool = False
    """Random initial weights instead of the HCNN's (the judge)."""
    rest_relative: bool = True
    """Read each image against its character's rest pose (RestRelative); the judge reads images alone."""
    augment: AugmentConfig = field(default_factory=lambda: AugmentConfig(max_rotation=10.0, max_zoom=1.15,
                                                                         max_shift=0.05))
    """Milder than the HCNN's: the renders are framed alike, so less is needed to look like one another."""
    read_size: int | None = None
    """Side the reader's convolutions read the 48x48 character crops at (HcnnConfig.read_size); None: as they
    are, whatever side the HCNN reads faces at. A character's cues are a few pixels of a brow bar or a mouth
    corner: read at the HCNN's 36, the SCNN took the unseen Bolt's sadness rigs for neutral (docs/transfer.md)."""

    @classmethod
    def judge(cls) -> "ScnnTrainConfig":
        """The evaluation's independent reader: every character, random weights, another seed; from scratch it
        needs the HCNN's learning rate and more epochs."""
        return cls(epochs=14, lr=0.05, warmup_epochs=1.0, seed=1, held_out=None, from_scratch=True,
                   rest_relative=False)


def reader_input(images: CharacterImages, rest_relative: bool) -> torch.Tensor:
    """A character's images as a reader takes them: stacked with the rest pose's crop (RestRelative), or alone."""
    return pair_input(images.images, images.rest) if rest_relative else network_input(images.images)


def load_reader(checkpoint: dict) -> Hcnn | RestRelative:
    """The trained reader (SCNN or judge) of a checkpoint train_scnn wrote, in evaluation mode."""
    network = Hcnn(HcnnConfig.from_dict(checkpoint["model_config"]))
    model = RestRelative(network) if checkpoint["train_config"]["rest_relative"] else network
    model.load_state_dict(checkpoint["model"])
    return model.eval()


def train_scnn(config: ScnnTrainConfig, hcnn: Hcnn, database: dict[str, CharacterImages], out_path: Path,
               command: str, stage: str = STAGE, variants: dict[str, CharacterImages] | None = None,
               ) -> tuple[Hcnn | RestRelative, dict]:
    """Train on every character of `database` but `config.held_out`, validating on a share of each, and on
    every image of `variants` (training variants: no validation of their own); returns the model and its
    checkpoint (also written to `out_path`)."""
    variants = variants or {}
    torch.manual_seed(config.seed)
    network = (Hcnn(replace(hcnn.config, read_size=config.read_size)) if config.from_scratch
               else scnn_from_hcnn(hcnn, config.seed, config.read_size))
    model = RestRelative(network) if config.rest_relative else network
    trained = [name for name in database if name != config.held_out]
    parts = {name: split(len(database[name]), config.validation_fraction, config.seed) for name in trained}
    training = [database[name].subset(parts[name][0]) for name in trained] + list(variants.values())
    inputs = torch.cat([reader_input(images, config.rest_relative) for images in training])
    labels = torch.from_numpy(np.concatenate([images.labels for images in training]))
    validation = {name: database[name].subset(parts[name][1]) for name in trained}
    if config.held_out is not None and config.held_out in database:
        validation[config.held_out] = database[config.held_out]
    validation_inputs = {name: (reader_input(v, config.rest_relative), torch.from_numpy(v.labels))
                         for name, v in validation.items()}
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
            "variants": list(variants),
            "model": model.state_dict(),
            "history": history,
            "command": command,
        })
        save_checkpoint(out_path, stage, checkpoint)

    fit_epochs(model, optimizer, config.plan(), inputs, labels, loss, validate,
               [], save, score_name="train_accuracy")
    return model.eval(), checkpoint


class ScnnStage(Stage):
    """The SCNN: the HCNN's weights read characters, on the database and the training variants."""

    name = STAGE
    needs = ("hcnn", "database", "variants")

    def train(self, inputs, path: Path, command: str) -> dict:
        return train_scnn(self.config, inputs.networks["hcnn"], inputs.database, path, command,
                          variants=self.training_variants(inputs))[1]

    def training_variants(self, inputs) -> dict[str, CharacterImages]:
        """The training variants' images: drawn around every trained character, built and rendered (or read
        from the database cache) only to train on, in a folder per draw (the quick one and the full one apart)."""
        bases = [character(name) for name in inputs.database if name != self.config.held_out]
        variants = inputs.config.variants
        variants_dir = VARIANTS_DIR / inputs.keys["variants"][:16]
        return build_character_database(
            replace(inputs.config.database, images_per_character=variants.images_per_variant),
            manifest_path=write_variants(variant_specs(bases, variants), variants_dir), models_dir=variants_dir)

    def from_checkpoint(self, checkpoint: dict, inputs) -> Hcnn | RestRelative:
        return load_reader(checkpoint)


class JudgeStage(ScnnStage):
    """The evaluation's judge: a plain reader from random weights on every shipped character (no variants)."""

    name = "judge"
    needs = ("hcnn", "database")

    def train(self, inputs, path: Path, command: str) -> dict:
        return train_scnn(self.config, inputs.networks["hcnn"], inputs.database, path, command, stage=self.name)[1]
