"""The 3D-CNN (paper section 4.2.1): an aligned human face in, the primary character's rig out.

It has the HCNN's convolutions (configuration and weights, kept frozen) and a new head: one rig expert per
expression class, each regressing one value in [0, 1] per rig parameter. The face's rig is the expert of the
class the HCNN gives the face.

Why experts, and why frozen convolutions (measured on 400 FER2013 PublicTest faces, each rig rendered and
read by the SCNN, agreement with the HCNN's class as a class mean; docs/transfer.md):
- One regression head answers the average of its targets, and the targets of faces that look alike differ
  in class (surprise and fear share open eyes, sadness and neutral a still mouth): the average reads as
  neither. A plain head on the HCNN's features agrees for 74.6% of the faces; one expert per class, chosen
  by the HCNN, for 83.4%, and for 99.1% once each face's target is matched among its class's images
  (exprgen.stages.fcnn.best_matches). Mixing the experts by the HCNN's probabilities instead of
  choosing one brings the average back: 67.3% where choosing gave 91.7% in the same setting (82.5% with
  the probabilities cubed).
- Fine-tuning the convolutions on the rig targets, as the paper does, gave 47% with one head: the
  regression wore away the class information. Frozen, they are the HCNN's, so the exported graph runs them
  once for the expression and the rig.
"""

from dataclasses import dataclass

import torch
from torch import nn

from exprgen.networks.hcnn import Hcnn, HcnnConfig


@dataclass(frozen=True)
class RigCnnConfig:
    hcnn: HcnnConfig
    character: str
    parameters: tuple[str, ...]
    """The character's rig parameters, in the order of the output."""
    classes: int = 7
    """Experts: one per expression class, in the HCNN's class order."""
    hidden: int = 128

    def as_dict(self) -> dict:
        return {"hcnn": self.hcnn.as_dict(), "character": self.character, "parameters": list(self.parameters),
                "classes": self.classes, "hidden": self.hidden}

    @classmethod
    def from_dict(cls, values: dict) -> "RigCnnConfig":
        return cls(HcnnConfig.from_dict(values["hcnn"]), values["character"], tuple(values["parameters"]),
                   values["classes"], values["hidden"])


class RigCnn(nn.Module):
    """Input (N, 1, 48, 48) in [0, 1], equalized, as the HCNN's; output (N, classes, parameters) in [0, 1]:
    every class's expert rig (`select` picks each face's)."""

    def __init__(self, config: RigCnnConfig) -> None:
        super().__init__()
        self.config = config
        self.trunk = Hcnn(config.hcnn)  # its head is unused: forward_features only
        del self.trunk.head
        self.trunk.requires_grad_(False)
        features = self.trunk.feature_size
        # The HCNN's pooled features, standardized by their spread over the training faces (set_normalization):
        # a few channels dominate them raw.
        self.register_buffer("feature_mean", torch.zeros(features))
        self.register_buffer("feature_std", torch.ones(features))
        self.head = nn.Sequential(
            nn.Dropout(config.hcnn.dropout),
            nn.Linear(features, config.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(config.hidden, config.classes * len(config.parameters)),
        )

    @classmethod
    def from_hcnn(cls, hcnn: Hcnn, character: str, parameters: tuple[str, ...], seed: int) -> "RigCnn":
        """The HCNN's convolutions, copied, under a new head initialised from `seed`."""
        torch.manual_seed(seed)
        model = cls(RigCnnConfig(hcnn.config, character, parameters, hcnn.config.num_classes))
        model.trunk.stages.load_state_dict(hcnn.stages.state_dict())
        return model

    def set_normalization(self, features: torch.Tensor) -> None:
        """Standardize the head's input by the mean and spread of these (N, D) training features."""
        self.feature_mean.copy_(features.mean(0))
        self.feature_std.copy_(features.std(0).clamp(min=1e-6))

    def start_experts_at(self, rigs: torch.Tensor) -> None:
        """Bias each expert's output to a (classes, parameters) rig, its class's typical one: an expert with
        few training faces (the HCNN rarely answers disgust) stays near it."""
        with torch.no_grad():
            self.head[-1].bias.copy_(torch.logit(rigs.clamp(0.01, 0.99)).flatten())

    def forward_features(self, images: torch.Tensor) -> torch.Tensor:
        return self.trunk.forward_features(images)  # (N, widths[-1])

    def forward_head(self, features: torch.Tensor) -> torch.Tensor:
        out = self.head((features - self.feature_mean) / self.feature_std)  # (N, classes * parameters)
        return torch.sigmoid(out.view(-1, self.config.classes, len(self.config.parameters)))  # (N, classes, parameters)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.forward_head(self.forward_features(images))

    @staticmethod
    def select(experts: torch.Tensor, classes: torch.Tensor) -> torch.Tensor:
        """(N, classes, parameters) experts and (N,) class indices -> (N, parameters): each face's expert."""
        index = classes.view(-1, 1, 1).expand(-1, 1, experts.shape[2])  # (N, 1, parameters)
        return experts.gather(1, index).squeeze(1)


def mirror_permutation(parameters: tuple[str, ...]) -> list[int]:
    """Index map that swaps each `_L` parameter with its `_R` twin (others stay): a mirrored face's rig."""
    index = {name: i for i, name in enumerate(parameters)}
    twin = {"_L": "_R", "_R": "_L"}
    return [index.get(name[:-2] + twin[name[-2:]], i) if name[-2:] in twin else i
            for i, name in enumerate(parameters)]
