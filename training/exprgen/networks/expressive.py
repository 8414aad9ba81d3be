"""The primary character's rig from the 3D-CNN's class experts: blended across the classes the face is
between, followed to the face's geometry, and as strong as a stylized character shows what the face shows.

Choosing the expert of the HCNN's top class made the rig jump where the top class changed (one parameter
0.47 at once on a face cross-dissolved from neutral to sadness), and the experts regress to the mean of
many matches, so their rigs were about two thirds as strong as the class's middle key pose: faint on
screen. So:

    e_c     = exp((logit_c - max logit) / blend_temperature)        the HCNN's logits (tempered if asked)
    w_c     = max(e_c - blend_floor, 0) / sum                        classes far below the top get none
    blended = sum_c w_c expert_c
    rig     = GeometricFollow.blended(blended, w, geometry)          (exprgen.networks.follow)
    target  = gain * sum_{c != neutral} w_c middle_c  +  w_neutral * |rig|
    rig     = clip(rig * clamp(target / |rig|, 1, max_scale), 0, 1)

where |r| is a rig's strength (the sum of its parameters) and middle_c the strength of class c's middle key
pose. The weights are continuous in the logits (the floor cuts a class off where its weight is already 0),
so a face between two classes gets a mix of both experts rather than a jump at the tie; the temperature and
the floor set how wide the mix is. The HCNN's logits themselves move fast on a slowly changing face (a few
steps of a ten-step cross-dissolve carry the whole change of class), so a blend wide enough to spread that
over many steps mixes most faces' experts, and mixed rigs read as their class far less often: the defaults
blend near-ties only. A clear expression gets at least `gain` times its class's middle key
pose, a neutral face keeps its followed rig (near rest), and a face that departs from its class's geometry
more than the target keeps the extra strength the following gave it: the strength grows with the HCNN's
confidence (through w) and with the face's departure (through the following).
"""

from dataclasses import asdict, dataclass

import torch
from torch import nn

from exprgen.networks.follow import GeometricFollow

STRENGTH_EPSILON = 1e-3
"""Rigs weaker than this (every parameter near rest) are left as they are rather than divided by ~0."""


@dataclass(frozen=True)
class ExpressiveConfig:
    blend_temperature: float = 1.0
    """Divides the HCNN's logits before they weigh the experts: 1 keeps the HCNN's own sharpness, higher
    spreads a change of class over more of a slow change of face."""
    blend_floor: float = 0.9
    """A class whose tempered weight (the top class's is 1) is below this gets none: a clear expression
    is its own class's expert, not a mix of every class's. With the temperature at 1, 0.9 blends the classes
    within 0.1 of the top logit: near-ties only. Wider blends cost readability more than they gave
    continuity (docs/transfer.md has the measured trade-off)."""
    gain: float = 1.1
    """The stylized character's exaggeration: a clear expression's rig strength, in middle key poses of its
    class."""
    max_scale: float = 3.0
    """The most a rig is scaled up (a face the HCNN reads as expressive whose expert is near rest)."""

    def as_dict(self) -> dict:
        return asdict(self)


class ExpressiveRig(nn.Module):
    """(N, classes, P) expert rigs, (N, classes) HCNN logits and (N, F) the faces' raw geometric features ->
    (N, P) primary rigs. Every constant is a buffer, so the exported graph carries them.

        primary = ExpressiveRig(ExpressiveConfig(), follow, middle_strength, neutral)
        rigs = primary(experts, logits, geometry)
    """

    def __init__(self, config: ExpressiveConfig, follow: GeometricFollow, middle_strength: torch.Tensor,
                 neutral: int) -> None:
        """`middle_strength`: (classes,) the strength of each class's middle key pose of the primary
        character; `neutral`: the neutral class's index."""
        super().__init__()
        if not 0 <= config.blend_floor < 1 or config.blend_temperature <= 0 or config.gain <= 0:
            raise ValueError(f"ExpressiveRig: blend_floor must be in [0, 1), blend_temperature and gain above 0; "
                             f"got {config}")
        self.config = config
        self.follow = follow
        self.intensity = Intensity(config, middle_strength, neutral)

    def weights(self, logits: torch.Tensor) -> torch.Tensor:
        """(N, classes) logits -> (N, classes) blend weights, non-negative, summing to 1 (the top class's > 0)."""
        tempered = torch.exp((logits - logits.amax(1, keepdim=True)) / self.config.blend_temperature)
        kept = (tempered - self.config.blend_floor).clamp_min(0.0)
        return kept / kept.sum(1, keepdim=True)

    def forward(self, experts: torch.Tensor, logits: torch.Tensor, geometry: torch.Tensor) -> torch.Tensor:
        weights = self.weights(logits)  # (N, classes)
        blended = torch.einsum("nc,ncp->np", weights, experts)  # (N, P)
        followed = self.follow.blended(blended, weights, geometry)  # (N, P)
        return self.intensity(followed, weights)


class Intensity(nn.Module):
    """(N, P) rigs of one character and the (N, classes) blend weights they were made with -> (N, P) rigs at
    least as strong as the target (gain x the blended middle key pose of the expressive classes, plus the
    neutral share of the rig's own strength), clipped to [0, 1]. The primary's rig passes it after the
    following; each secondary's after its C-MLP, against its own key poses (the C-MLPs regress towards the
    mean too: about two thirds of the middle pose without it)."""

    def __init__(self, config: ExpressiveConfig, middle_strength: torch.Tensor, neutral: int) -> None:
        super().__init__()
        self.config = config
        self.neutral = neutral
        expressive = torch.ones(len(middle_strength))
        expressive[neutral] = 0.0
        self.register_buffer("middle_strength", torch.as_tensor(middle_strength, dtype=torch.float32))
        self.register_buffer("expressive", expressive)

    def forward(self, rigs: torch.Tensor, weights: torch.Tensor, target_scale: torch.Tensor | None = None
                ) -> torch.Tensor:
        """`target_scale`: (N,) multiplies the expressive part of the target (an expressiveness)."""
        strength = rigs.sum(1)  # (N,)
        expressive = self.config.gain * (weights * self.expressive) @ self.middle_strength
        if target_scale is not None:
            expressive = expressive * target_scale
        target = expressive + weights[:, self.neutral] * strength
        scale = (target / strength.clamp_min(STRENGTH_EPSILON)).clamp(1.0, self.config.max_scale)
        scale = torch.where(strength > STRENGTH_EPSILON, scale, torch.ones_like(scale))
        return (rigs * scale[:, None]).clamp(0.0, 1.0)


def middle_strengths(key_poses: list[dict], parameters: list[str], classes: tuple[str, ...]) -> torch.Tensor:
    """(classes,) the strength (sum of parameters) of each class's middle key pose by intensity, from a
    manifest character entry's `keyPoses`; ValueError for a class with none."""
    out = []
    for name in classes:
        poses = sorted((pose for pose in key_poses if pose["class"] == name), key=lambda pose: pose["intensity"])
        if not poses:
            raise ValueError(f"middle_strengths: no key pose of class {name!r}")
        middle = poses[len(poses) // 2]
        out.append(sum(float(middle["rig"].get(p, 0.0)) for p in parameters))
    return torch.tensor(out, dtype=torch.float32)
