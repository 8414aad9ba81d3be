"""The C-MLP (paper section 4.2.2): the primary character's rig in, one secondary character's rig out.

As the paper has it: M inputs, one hidden layer of (M + N) / 2 tanh units, N outputs; a sigmoid keeps the
outputs in the rig's [0, 1] range.
"""

from dataclasses import dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class CmlpConfig:
    primary: str
    secondary: str
    inputs: tuple[str, ...]
    """The primary's rig parameters (M)."""
    outputs: tuple[str, ...]
    """The secondary's rig parameters (N)."""

    @property
    def hidden(self) -> int:
        return (len(self.inputs) + len(self.outputs)) // 2

    def as_dict(self) -> dict:
        return {"primary": self.primary, "secondary": self.secondary, "inputs": list(self.inputs),
                "outputs": list(self.outputs)}

    @classmethod
    def from_dict(cls, values: dict) -> "CmlpConfig":
        return cls(values["primary"], values["secondary"], tuple(values["inputs"]), tuple(values["outputs"]))


class Cmlp(nn.Module):
    def __init__(self, config: CmlpConfig) -> None:
        super().__init__()
        self.config = config
        self.layers = nn.Sequential(
            nn.Linear(len(config.inputs), config.hidden),
            nn.Tanh(),
            nn.Linear(config.hidden, len(config.outputs)),
        )

    def forward(self, rigs: torch.Tensor) -> torch.Tensor:
        """(N, M) primary rigs -> (N, N_secondary) secondary rigs in [0, 1]."""
        return torch.sigmoid(self.layers(rigs))
