"""The f-CNN stage: training on triplets (paper section 4.2, equation 1), and matching humans to character
images.

A triplet (E, E+, E-) is a human image E, a character image E+ that shows E's expression as the HCNN
predicts it with the nearest geometry, and a character image E- that is wrong in perception (another class)
or in geometry (the right class, far from E's shape). Hard examples are mined within each mini-batch: every
human of the batch meets a pool of character images, and its loss takes the farthest of its positives and
the nearest of its negatives.

The HCNN and SCNN branches are kept as trained (their features are computed once): fine-tuning both
convolution stacks on every pair is what the paper's GPU afforded, and on this CPU it would cost hours for
a head that learns from the same features; the fused layers, the part that learns the similarity, are
trained in full.
"""

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from exprgen.checkpoints import save_checkpoint
from exprgen.networks.fcnn import FcnnConfig, FusedSimilarity, hardest_triplets_hinge
from exprgen.stages.fit import cosine_rate
from exprgen.stages.stage import Stage

STAGE = "fcnn"
MATCH_BATCH = 100


@dataclass(frozen=True)
class FcnnTrainConfig:
    epochs: int = 12
    batch_size: int = 50
    """Humans per mini-batch."""
    pool: int = 256
    """Character images each mini-batch's humans are compared with (where hard examples are mined)."""
    positives: int = 3
    """A human's positives: the pool's images of its class with the nearest geometry, this many."""
    geometry_negative_quantile: float = 0.5
    """Images of the right class farther in geometry than this quantile of that class are negatives."""
    hardest: int = 32
    """Triplets per human that count in the loss: the ones that violate the margin most."""
    margin: float = 1.0
    lr: float = 0.05
    momentum: float = 0.9
    weight_decay: float = 5e-4
    """Equation 1's L2 regularisation."""
    seed: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Side:
    """Features, class and standardized geometry of a set of images (humans or one character's)."""

    features: torch.Tensor  # (N, D) branch features
    classes: torch.Tensor  # (N,) int64: the HCNN's prediction for humans, the sampled class for characters
    geometry: torch.Tensor  # (N, F) exprgen.geometry.space deviations

    def __len__(self) -> int:
        return len(self.classes)

    def subset(self, index: torch.Tensor) -> "Side":
        return Side(self.features[index], self.classes[index], self.geometry[index])


def triplet_masks(humans: Side, pool: Side, config: FcnnTrainConfig) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, K) positive and negative masks of a batch of humans against a pool of character images."""
    same = humans.classes[:, None] == pool.classes[None, :]  # (B, K)
    distance = torch.cdist(humans.geometry, pool.geometry)  # (B, K)
    ranked = torch.where(same, distance, torch.inf)
    nearest = ranked.topk(min(config.positives, ranked.shape[1]), dim=1, largest=False).indices  # (B, positives)
    positive = torch.zeros_like(same).scatter_(1, nearest, True) & same
    # The geometry quantile among each human's own class in the pool (nan where the class is missing).
    cut = torch.nanquantile(torch.where(same, distance, torch.nan), config.geometry_negative_quantile, dim=1)
    negative = ~same | (same & (distance > cut[:, None]))
    return positive, negative


def train_fcnn(config: FcnnTrainConfig, humans: Side, validation: Side, characters: Side, out_path: Path,
               command: str) -> tuple[FusedSimilarity, dict]:
    """Train on `humans` against `characters` (the primary's images); returns the model and its checkpoint."""
    torch.manual_seed(config.seed)
    model = FusedSimilarity(FcnnConfig(humans.features.shape[1], characters.features.shape[1]))
    model.set_normalization(humans.features, characters.features)
    optimizer = torch.optim.SGD(model.parameters(), lr=config.lr, momentum=config.momentum,
                                weight_decay=config.weight_decay)
    steps = len(humans) // config.batch_size
    history: list[dict] = []
    checkpoint: dict = {}
    for epoch in range(config.epochs):
        generator = torch.Generator().manual_seed(config.seed * 100_003 + epoch)
        order = torch.randperm(len(humans), generator=generator)
        model.train()
        total = 0.0
        for step in tqdm(range(steps), desc=f"f-CNN epoch {epoch + 1}/{config.epochs}", leave=False):
            batch = humans.subset(order[step * config.batch_size:(step + 1) * config.batch_size])
            pool = characters.subset(torch.randperm(len(characters), generator=generator)[:config.pool])
            positive, negative = triplet_masks(batch, pool, config)
            distance = model.pairwise(batch.features, pool.features)  # (B, K)
            for group in optimizer.param_groups:
                group["lr"] = cosine_rate(config.lr, epoch + step / steps, config.epochs, 0.5)
            loss = hardest_triplets_hinge(distance, positive, negative, config.margin, config.hardest)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += loss.item()
        metrics = match_quality(model, validation, characters)
        history.append({"epoch": epoch + 1, "loss": round(total / steps, 4), **metrics})
        tqdm.write(f"f-CNN epoch {epoch + 1}/{config.epochs}: loss {total / steps:.3f}, match class agreement "
                   f"{metrics['match_class_agreement']:.3f}, match geometry percentile "
                   f"{metrics['match_geometry_percentile']:.3f}")
        checkpoint.update({"model_config": model.config.as_dict(), "train_config": config.as_dict(),
                           "model": model.state_dict(), "history": history, "command": command})
        save_checkpoint(out_path, STAGE, checkpoint)
    return model.eval(), checkpoint


@torch.no_grad()
def best_matches(model: FusedSimilarity, humans: torch.Tensor, characters: torch.Tensor,
                 classes: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
    """(N,) index of the character image (rows of `characters`' features) nearest to each human's features.

    With `classes`, the (N,) humans' and (K,) character images' classes, only images of the human's class
    compete, as only they are positives in training: the 3D-CNN's targets then never cross classes (the
    nearest image overall has another class for 9% of FER2013's training faces). A human whose class no image
    has gets the nearest overall."""
    model.eval()
    matches = []
    for i in range(0, len(humans), MATCH_BATCH):
        distance = model.pairwise(humans[i:i + MATCH_BATCH], characters)  # (B, K)
        if classes is not None:
            same = classes[0][i:i + MATCH_BATCH, None] == classes[1][None, :]  # (B, K)
            distance = torch.where(same | ~same.any(1, keepdim=True), distance, torch.inf)
        matches.append(distance.argmin(1))
    return torch.cat(matches)


def match_quality(model: FusedSimilarity, humans: Side, characters: Side) -> dict:
    """How the best match of each human reads: the share whose match has the human's class, and where the
    match's geometry ranks among the images of that class (0 = the nearest, 0.5 = a random one)."""
    match = best_matches(model, humans.features, characters.features)
    agreement = float((characters.classes[match] == humans.classes).float().mean())
    percentiles = []
    for i, j in enumerate(match.tolist()):
        same = characters.classes == humans.classes[i]
        if not same.any():
            continue
        distances = torch.linalg.vector_norm(characters.geometry[same] - humans.geometry[i], dim=1)
        percentiles.append(float((distances < torch.linalg.vector_norm(characters.geometry[j] - humans.geometry[i]))
                                 .float().mean()))
    return {"match_class_agreement": round(agreement, 4),
            "match_geometry_percentile": round(float(np.mean(percentiles)), 4)}


class FcnnStage(Stage):
    """The f-CNN: the training humans (by their HCNN features) against the primary's images (by their SCNN's)."""

    name = STAGE
    needs = ("scnn", "humans")

    def train(self, inputs, path: Path, command: str) -> dict:
        return train_fcnn(self.config, inputs.geometry_side, inputs.validation_side, inputs.character_side, path,
                          command)[1]

    def from_checkpoint(self, checkpoint: dict, inputs) -> FusedSimilarity:
        model = FusedSimilarity(FcnnConfig(**checkpoint["model_config"]))
        model.load_state_dict(checkpoint["model"])
        return model.eval()
