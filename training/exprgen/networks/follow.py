"""Geometric following: the 3D-CNN's class expert rig, moved so the character's geometric features follow the
human's as the face mesh measured them (exprgen.geometry), by as little as that takes.

The expert gives a rig that reads as the class; alone it follows the face's shape weakly (a mean
correlation of 0.33 between human and character features on 400 FER2013 PublicTest faces), because its
targets, the f-CNN's matches, do (0.32). Trained to follow the geometry from the image alone, the rigs
reached 0.62 only where they no longer read as their class (38%). So the measured geometry is used: the
character's features are pulled towards

    target = the class's mean character geometry + follow * (human geometry - the class's mean human geometry)

(on exprgen.geometry.space's scale), i.e. the character departs from its own version of the expression as
the human departs from theirs, and the rig solves

    min_r |features(r) - target|^2 + stiffness * |r - expert|^2,   then clipped to [0, 1],

in closed form: over a character's expression database its features are a linear function of its rig to
R^2 > 0.999 (its landmarks move linearly with the morph weights and the camera is far),
`features(r) = r @ weight + bias`. `follow` sets how far the rig moves, `stiffness` how much of the expert
it keeps.
"""

from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from exprgen.geometry.space import GeometrySpace

GEOMETRY_CLIP = 4.0
"""Human geometry beyond this many spreads is a face-mesh failure (a turned head, a hand on the mouth), not
an expression: it is clipped so that no face pulls a rig to the edge of its range."""


@dataclass(frozen=True)
class FollowConfig:
    follow: float = 0.64
    """Character spreads per human spread of departure from the class's mean geometry. More follows the
    face's shape more closely and reads as the class less often; docs/transfer.md has the measured trade-off
    and why this value."""
    stiffness: float = 1.0
    """Weight of staying at the expert's rig against reaching the target geometry."""

    def as_dict(self) -> dict:
        return asdict(self)


def linear_features(rigs: np.ndarray, deviations: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares of (N, F) feature deviations on (N, P) rigs (a character database's): (P, F) weight,
    (F,) bias, and (F,) R^2, how much of each feature's variance the fit explains."""
    design = np.c_[rigs, np.ones(len(rigs))]
    solution, *_ = np.linalg.lstsq(design, deviations, rcond=None)
    residual = deviations - design @ solution
    r2 = 1 - residual.var(0) / np.maximum(deviations.var(0), 1e-12)
    return solution[:-1], solution[-1], r2


class GeometricFollow(nn.Module):
    """(N, P) expert rigs, (N,) their classes and (N, F) the humans' raw geometric features (FEATURES order)
    -> (N, P) rigs whose features follow the humans'. Every constant is a buffer, so checkpoints and the
    exported graph carry them.

        follow = GeometricFollow.fit(FollowConfig(), database_rigs, database_deviations, human_space, ...)
        rigs = follow(expert_rigs, classes, geometric_features(points))
    """

    def __init__(self, config: FollowConfig, parameters: int, features: int, classes: int) -> None:
        super().__init__()
        self.config = config
        self.register_buffer("human_neutral", torch.zeros(features))
        self.register_buffer("human_scale", torch.ones(features))
        self.register_buffer("weight", torch.zeros(parameters, features))
        self.register_buffer("bias", torch.zeros(features))
        self.register_buffer("character_means", torch.zeros(classes, features))
        self.register_buffer("human_means", torch.zeros(classes, features))
        self.register_buffer("solve", torch.eye(parameters))  # (weight weight^T + stiffness I)^-1

    @classmethod
    def fit(cls, config: FollowConfig, rigs: np.ndarray, deviations: np.ndarray, human_space: GeometrySpace,
            classes: torch.Tensor, target_rigs: torch.Tensor, human_features: torch.Tensor,
            class_count: int) -> "GeometricFollow":
        """From the character database's (N, P) rigs and their (N, F) feature deviations (the linear model),
        the humans' GeometrySpace, and the 3D-CNN's training faces: their (M,) classes, (M, P) target rigs and
        (M, F) raw geometric features (the class means). A class no face has gets the means over every face."""
        weight, bias, _ = linear_features(rigs, deviations)
        model = cls(config, weight.shape[0], weight.shape[1], class_count)
        model.human_neutral.copy_(torch.as_tensor(human_space.neutral))
        model.human_scale.copy_(torch.as_tensor(human_space.scale))
        model.weight.copy_(torch.as_tensor(weight))
        model.bias.copy_(torch.as_tensor(bias))
        character = model.linear(target_rigs.float())  # (M, F)
        human = model.human_deviations(human_features.float())
        for c in range(class_count):
            members = classes == c
            if not members.any():
                members = torch.ones_like(classes, dtype=torch.bool)
            model.character_means[c], model.human_means[c] = character[members].mean(0), human[members].mean(0)
        gram = model.weight @ model.weight.T  # (P, P)
        model.solve.copy_(torch.linalg.inv(gram + config.stiffness * torch.eye(len(gram))))
        return model

    def linear(self, rigs: torch.Tensor) -> torch.Tensor:
        """(N, P) rigs -> (N, F) the character's feature deviations, by the linear model."""
        return rigs @ self.weight + self.bias

    def human_deviations(self, human_features: torch.Tensor) -> torch.Tensor:
        """(N, F) raw human features -> (N, F) on the humans' exprgen.geometry.space scale, clipped."""
        return ((human_features - self.human_neutral) / self.human_scale).clamp(-GEOMETRY_CLIP, GEOMETRY_CLIP)

    def forward(self, rigs: torch.Tensor, classes: torch.Tensor, human_features: torch.Tensor) -> torch.Tensor:
        """(N, P) rigs of (N,) classes' experts and (N, F) raw human features -> (N, P) followed rigs."""
        weights = nn.functional.one_hot(classes, len(self.character_means)).to(rigs.dtype)
        return self.blended(rigs, weights, human_features)

    def blended(self, rigs: torch.Tensor, weights: torch.Tensor, human_features: torch.Tensor) -> torch.Tensor:
        """The same for rigs blended from several classes' experts by (N, classes) weights summing to 1: the
        class means are blended by the same weights (one-hot weights are `forward`)."""
        human = self.human_deviations(human_features)
        character_mean = weights @ self.character_means  # (N, F)
        human_mean = weights @ self.human_means  # (N, F)
        target = character_mean + self.config.follow * (human - human_mean)  # (N, F)
        pulled = (target - self.bias) @ self.weight.T + self.config.stiffness * rigs  # (N, P)
        return (pulled @ self.solve).clamp(0.0, 1.0)
