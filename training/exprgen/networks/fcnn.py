"""The fused CNN (paper section 4.2, Fig. 4): how far a character image is from a human image, in
perception and in geometry at once.

Its two branches are the HCNN (on the human image) and the SCNN (on the character image); their average-pool
outputs are concatenated and two fully connected layers give a distance (lower = a better match). The
branches are trained before it and kept fixed here (exprgen.stages.fcnn says why), so the f-CNN is
trained, and run over many pairs, on their features:

    distances = fcnn.pairwise(human_features, character_features)   # (B, K) for every human, character pair
"""

from dataclasses import asdict, dataclass

import torch
from torch import nn


@dataclass(frozen=True)
class FcnnConfig:
    human_features: int = 192
    """Length of the HCNN's forward_features."""
    character_features: int = 192
    """Length of the SCNN's forward_features."""
    hidden: int = 128
    dropout: float = 0.2

    def as_dict(self) -> dict:
        return asdict(self)


class FusedSimilarity(nn.Module):
    def __init__(self, config: FcnnConfig) -> None:
        super().__init__()
        self.config = config
        # Each branch's features are standardized first (statistics set from the training images): the
        # average-pooled ReLU outputs are small and alike (mean about 0.4, spread 0.2), and on them as they are
        # the hinge collapsed to one distance for every pair.
        self.register_buffer("human_mean", torch.zeros(config.human_features))
        self.register_buffer("human_std", torch.ones(config.human_features))
        self.register_buffer("character_mean", torch.zeros(config.character_features))
        self.register_buffer("character_std", torch.ones(config.character_features))
        # The first layer on [human; character] is split in its two blocks: W [h; c] = W_h h + W_c c, so each
        # side is projected once and any pair costs an addition (pairwise over a batch of candidates).
        self.human = nn.Linear(config.human_features, config.hidden)
        self.character = nn.Linear(config.character_features, config.hidden, bias=False)
        self.dropout = nn.Dropout(config.dropout)
        self.out = nn.Linear(config.hidden, 1)

    def set_normalization(self, human: torch.Tensor, character: torch.Tensor) -> None:
        """Standardize each branch's features by the mean and spread of these (N, D) training features."""
        self.human_mean.copy_(human.mean(0))
        self.human_std.copy_(human.std(0).clamp(min=1e-6))
        self.character_mean.copy_(character.mean(0))
        self.character_std.copy_(character.std(0).clamp(min=1e-6))

    def _project(self, human: torch.Tensor, character: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return (self.human((human - self.human_mean) / self.human_std),
                self.character((character - self.character_mean) / self.character_std))

    def pairwise(self, human: torch.Tensor, character: torch.Tensor) -> torch.Tensor:
        """(B, Dh) human and (K, Dc) character features -> (B, K) distances."""
        h, c = self._project(human, character)
        hidden = h[:, None, :] + c[None, :, :]  # (B, K, hidden)
        return self.out(self.dropout(torch.relu(hidden))).squeeze(-1)  # (B, K, 1) -> (B, K)

    def forward(self, human: torch.Tensor, character: torch.Tensor) -> torch.Tensor:
        """(N, Dh) and (N, Dc) features of N pairs -> (N,) distances."""
        h, c = self._project(human, character)
        return self.out(self.dropout(torch.relu(h + c))).squeeze(-1)  # (N, hidden) -> (N,)


def hardest_triplets_hinge(distances: torch.Tensor, positive: torch.Tensor, negative: torch.Tensor, margin: float,
                           hardest: int) -> torch.Tensor:
    """Equation 1's data term over the hardest triplets of a mini-batch: for each human, of every (E+, E-)
    pair its masks allow, the `hardest` with the largest margin + d(E, E+) - d(E, E-); their mean hinge
    max(0, ...). The L2 term is the optimizer's weight decay.

    distances, positive, negative: (B, K) for B humans against K character images.
    """
    violation = margin + distances[:, :, None] - distances[:, None, :]  # (B, K+, K-): d(E, E+) - d(E, E-)
    allowed = positive[:, :, None] & negative[:, None, :]
    ranked = torch.where(allowed, violation, -torch.inf).flatten(1)  # (B, K * K)
    top = ranked.topk(min(hardest, ranked.shape[1]), dim=1).values  # (B, hardest)
    usable = torch.isfinite(top)  # a human with fewer allowed triplets than `hardest`
    return torch.relu(top[usable]).mean()
