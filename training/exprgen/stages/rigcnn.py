"""The 3D-CNN stage (paper section 4.2.1): human faces in, the rig of the primary character image the
f-CNN matches best out (targets made by exprgen.stages.fcnn.best_matches, within the HCNN's class and
among the primary images the SCNN reads as their class: `target_confidence`),
and fitting the geometric following that moves its rigs with the face's measured shape
(exprgen.networks.follow).

The HCNN's convolutions are frozen (exprgen.networks.rigcnn says why), so the head learns from their pooled
features, computed once, for each face and its mirror image (the mirror's rig has left and right swapped):
the squared error of each face's class expert against its target rig.
"""

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from exprgen.checkpoints import save_checkpoint
from exprgen.geometry.features import FEATURES, correlation_mean, geometric_correlation
from exprgen.geometry.space import GeometrySpace
from exprgen.networks.expressive import ExpressiveRig, middle_strengths
from exprgen.networks.fcnn import FusedSimilarity
from exprgen.networks.follow import FollowConfig, GeometricFollow
from exprgen.networks.hcnn import Hcnn
from exprgen.networks.preprocess import batched, network_input
from exprgen.networks.rigcnn import RigCnn, RigCnnConfig, mirror_permutation
from exprgen.stages.fcnn import Side, best_matches
from exprgen.stages.stage import Stage

STAGE = "rigcnn"


@dataclass(frozen=True)
class RigTrainConfig:
    epochs: int = 15
    batch_size: int = 100
    lr: float = 1e-3
    """Adam's: the head learns from fixed features."""
    weight_decay: float = 1e-5
    target_confidence: float = 0.98
    """The SCNN's least probability for its class in the primary images the f-CNN's matches (the targets) are
    drawn from (all of a class's images where none is read so surely)."""
    seed: int = 0
    follow: FollowConfig = field(default_factory=FollowConfig)

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class RigExamples:
    """Faces for the 3D-CNN, each with the class whose expert learns it and its target rig."""

    features: torch.Tensor  # (N, D) the HCNN's pooled features
    classes: torch.Tensor  # (N,) int64: the HCNN's class (the target rig is matched within it)
    rigs: torch.Tensor  # (N, P) the target rigs
    geometry: torch.Tensor  # (N, F) the human's raw geometric features (exprgen.geometry.features)

    def __len__(self) -> int:
        return len(self.classes)


def train_rigcnn(config: RigTrainConfig, hcnn: Hcnn, character: str, parameters: tuple[str, ...],
                 examples: RigExamples, validation: RigExamples, class_rigs: torch.Tensor,
                 database_rigs: np.ndarray, database_deviations: np.ndarray, human_space: GeometrySpace,
                 out_path: Path, command: str) -> tuple[RigCnn, GeometricFollow, dict]:
    """Train the head on `examples` and fit the following; `validation` is scored after every epoch by mean
    absolute rig error of the experts (beside what always answering the mean target rig would score) and by
    the mean correlation of each geometric feature between the humans and the character under the followed
    rigs (by the linear model of the character's features). `class_rigs` (classes, P) is each class's
    typical rig, where its expert starts; the character database's (N, P) rigs and their (N, F) feature
    deviations give the following its linear model."""
    model = RigCnn.from_hcnn(hcnn, character, parameters, config.seed)
    model.set_normalization(examples.features)
    model.start_experts_at(class_rigs)
    follow = GeometricFollow.fit(config.follow, database_rigs, database_deviations, human_space,
                                 examples.classes, examples.rigs, examples.geometry, len(class_rigs))
    optimizer = torch.optim.Adam(model.head.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    mean_rig_error = float((validation.rigs - examples.rigs.mean(0)).abs().mean())
    history: list[dict] = []
    generator = torch.Generator().manual_seed(config.seed)
    torch.manual_seed(config.seed)  # dropout
    began = time.perf_counter()
    for epoch in range(config.epochs):
        order = torch.randperm(len(examples), generator=generator)
        model.train()
        total_loss, total_error = 0.0, 0.0
        for start in tqdm(range(0, len(order), config.batch_size), desc=f"3D-CNN epoch {epoch + 1}/{config.epochs}",
                          leave=False):
            batch = order[start:start + config.batch_size]
            rigs = RigCnn.select(model.forward_head(examples.features[batch]), examples.classes[batch])
            # The whole rig's squared error per face, not per parameter: averaged over the parameters as well,
            # the gradient is a 29th as large.
            loss = (rigs - examples.rigs[batch]).square().sum(1).mean()
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total_loss += loss.item() * len(batch)
            total_error += float((rigs.detach() - examples.rigs[batch]).abs().mean(1).sum())
        metrics = _validate(model, follow, validation)
        history.append({"epoch": epoch + 1, "loss": round(total_loss / len(examples), 4),
                        "train_mae": round(total_error / len(examples), 4), **metrics,
                        "mean_rig_mae": round(mean_rig_error, 4), "seconds": round(time.perf_counter() - began, 1)})
        tqdm.write(f"3D-CNN epoch {epoch + 1}/{config.epochs}: validation rig error {metrics['validation_mae']:.4f} "
                   f"(the mean rig's {mean_rig_error:.4f}), geometric correlation "
                   f"{metrics['validation_geometry_correlation']:.3f} followed, "
                   f"{metrics['validation_expert_geometry_correlation']:.3f} as the experts give them")
    checkpoint = {"model_config": model.config.as_dict(), "train_config": config.as_dict(),
                  "model": model.state_dict(), "follow": follow.state_dict(), "history": history, "command": command}
    save_checkpoint(out_path, STAGE, checkpoint)
    return model.eval(), follow, checkpoint


@torch.no_grad()
def _validate(model: RigCnn, follow: GeometricFollow, validation: RigExamples) -> dict:
    model.eval()
    experts = RigCnn.select(model.forward_head(validation.features), validation.classes)
    followed = follow(experts, validation.classes, validation.geometry)
    human = follow.human_deviations(validation.geometry)
    return {"validation_mae": round(float((experts - validation.rigs).abs().mean()), 4),
            "validation_geometry_correlation": round(_mean_correlation(human, follow.linear(followed)), 4),
            "validation_expert_geometry_correlation": round(_mean_correlation(human, follow.linear(experts)), 4)}


def _mean_correlation(human: torch.Tensor, character: torch.Tensor) -> float:
    """The evaluation's mean geometric correlation of (N, F) human and character features."""
    return correlation_mean(geometric_correlation(human.numpy(), character.numpy()))


def rig_examples(hcnn: Hcnn, fcnn: FusedSimilarity, inputs: torch.Tensor, geometry: torch.Tensor,
                 characters: Side, rigs: np.ndarray, mirror: list[int] | None = None) -> RigExamples:
    """The 3D-CNN's examples from (N, 1, 48, 48) human network inputs and their (N, F) raw geometric
    features: the HCNN's features and class, and the rig of the primary image the f-CNN matches best among
    that class's; with `mirror` (the rig's left-right permutation), every face's mirror image as well."""
    features = batched(hcnn, inputs, "forward_features")
    classes = batched(hcnn, features, "forward_head").argmax(1)
    targets = torch.from_numpy(np.asarray(rigs, dtype=np.float32)[
        best_matches(fcnn, features, characters.features, (classes, characters.classes)).numpy()])
    if mirror is None:
        return RigExamples(features, classes, targets, geometry)
    mirrored = batched(hcnn, inputs.flip(-1), "forward_features")
    return RigExamples(torch.cat([features, mirrored]), classes.repeat(2), torch.cat([targets, targets[:, mirror]]),
                       geometry.repeat(2, 1))


@dataclass
class TrainedRig:
    """The 3D-CNN, and the primary's rig the transfer graph makes of its experts (ExpressiveRig)."""

    rigcnn: RigCnn
    primary_rig: ExpressiveRig
    """The primary's rig from the experts, the HCNN's logits and the face's geometry."""


class RigCnnStage(Stage):
    """The 3D-CNN: the training humans (each with its mirror image) against the primary rigs the f-CNN matches."""

    name = STAGE
    needs = ("fcnn",)

    def train(self, inputs, path: Path, command: str) -> dict:
        hcnn, fcnn, primary_images = inputs.networks["hcnn"], inputs.networks["fcnn"], inputs.primary_images
        humans = inputs.training_humans()
        examples = rig_examples(hcnn, fcnn, network_input(humans.images), torch.from_numpy(humans.features).float(),
                                inputs.target_side, primary_images.rigs,
                                mirror=mirror_permutation(primary_images.parameters))
        validation = inputs.validation
        validation_examples = rig_examples(hcnn, fcnn, inputs.validation_inputs,
                                           torch.from_numpy(validation.features).float(), inputs.target_side,
                                           primary_images.rigs)
        class_rigs = torch.stack([torch.from_numpy(primary_images.rigs[primary_images.labels == c].mean(0))
                                  for c in range(len(inputs.classes))]).float()
        return train_rigcnn(self.config, hcnn, inputs.primary, primary_images.parameters, examples,
                            validation_examples, class_rigs, primary_images.rigs,
                            inputs.primary_space(primary_images.features), inputs.human_space, path, command)[2]

    def from_checkpoint(self, checkpoint: dict, inputs) -> TrainedRig:
        rigcnn = RigCnn(RigCnnConfig.from_dict(checkpoint["model_config"]))
        rigcnn.load_state_dict(checkpoint["model"])
        parameters = list(inputs.primary_images.parameters)
        follow = GeometricFollow(FollowConfig(**checkpoint["train_config"]["follow"]), len(parameters),
                                 len(FEATURES), len(inputs.classes))
        follow.load_state_dict(checkpoint["follow"])
        middle = middle_strengths(inputs.entries[inputs.primary]["keyPoses"], parameters, inputs.classes)
        primary_rig = ExpressiveRig(inputs.config.expressive, follow, middle, inputs.classes.index("neutral"))
        return TrainedRig(rigcnn.eval(), primary_rig)
