"""The 3D-CNN (paper section 4.2.1): an aligned human face in, the primary character's rig out.

It has the HCNN's convolutions (configuration and starting weights) and a new head that regresses one value
in [0, 1] per rig parameter.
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
    hidden: int = 128

    def as_dict(self) -> dict:
        return {"hcnn": self.hcnn.as_dict(), "character": self.character, "parameters": list(self.parameters),
                "hidden": self.hidden}

    @classmethod
    def from_dict(cls, values: dict) -> "RigCnnConfig":
        return cls(HcnnConfig.from_dict(values["hcnn"]), values["character"], tuple(values["parameters"]),
                   values["hidden"])


class RigCnn(nn.Module):
    """Input (N, 1, 48, 48) in [0, 1], equalized, as the HCNN's; output (N, parameters) in [0, 1]."""

    def __init__(self, config: RigCnnConfig) -> None:
        super().__init__()
        self.config = config
        self.trunk = Hcnn(config.hcnn)  # its head is unused: forward_features only
        self.head = nn.Sequential(
            nn.Dropout(config.hcnn.dropout),
            nn.Linear(self.trunk.feature_size, config.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(config.hidden, len(config.parameters)),
        )
        del self.trunk.head

    @classmethod
    def from_hcnn(cls, hcnn: Hcnn, character: str, parameters: tuple[str, ...], seed: int) -> "RigCnn":
        """The HCNN's convolutions, copied, under a new head initialised from `seed`."""
        torch.manual_seed(seed)
        model = cls(RigCnnConfig(hcnn.config, character, parameters))
        model.trunk.stages.load_state_dict(hcnn.stages.state_dict())
        return model

    def forward_features(self, images: torch.Tensor) -> torch.Tensor:
        return self.trunk.forward_features(images)  # (N, widths[-1])

    def forward_head(self, features: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.head(features))  # (N, parameters), each in [0, 1] like a rig control

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.forward_head(self.forward_features(images))


def mirror_permutation(parameters: tuple[str, ...]) -> list[int]:
    """Index map that swaps each `_L` parameter with its `_R` twin (others stay): a mirrored face's rig."""
    index = {name: i for i, name in enumerate(parameters)}
    twin = {"_L": "_R", "_R": "_L"}
    return [index.get(name[:-2] + twin[name[-2:]], i) if name[-2:] in twin else i
            for i, name in enumerate(parameters)]
