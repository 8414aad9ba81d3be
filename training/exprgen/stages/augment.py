"""Training augmentation as in the paper: horizontal flips, rotations, random crops followed by scaling.

All three are one random similarity transform per image, applied to the whole batch at once with
grid_sample (a few milliseconds for 50 images on one core, so the data never waits on Python).
"""

import math
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class AugmentConfig:
    flip: bool = True
    max_rotation: float = 15.0
    """Degrees either way."""
    max_zoom: float = 1.25
    """Random crops of side 1/zoom of the image, zoom uniform in [1, max_zoom], scaled back to full size."""
    max_shift: float = 0.08
    """Extra shift either way as a fraction of the side, on top of where the crop may sit inside the image."""

    def as_dict(self) -> dict:
        return asdict(self)


def augment(images: torch.Tensor, config: AugmentConfig, generator: torch.Generator) -> torch.Tensor:
    """(N, C, H, W) images -> the same shape, each image flipped, rotated, cropped and scaled at random."""
    return augment_with_flips(images, config, generator)[0]


def augment_with_flips(
    images: torch.Tensor, config: AugmentConfig, generator: torch.Generator, size: int | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Like `augment`, and which images were mirrored ((N,) bool): a target with a left and a right side
    (a rig's _L and _R controls) has to be mirrored with its image. With `size`, the crops are scaled to
    (size, size) instead of back to (H, W): the same faces, fewer pixels (progressive resizing trains its
    first epochs so)."""
    n, channels, height, width = images.shape

    def uniform(low: float, high: float) -> torch.Tensor:
        return low + (high - low) * torch.rand(n, generator=generator)

    angle = uniform(-config.max_rotation, config.max_rotation) * (math.pi / 180)
    zoom = uniform(1.0, config.max_zoom)
    # The crop stays inside the image (normalised coordinates span [-1, 1]), plus max_shift of jitter.
    room = 1 - 1 / zoom + 2 * config.max_shift
    shift = torch.stack([uniform(-1, 1) * room, uniform(-1, 1) * room], dim=1)  # (N, 2)
    mirror = torch.where(torch.rand(n, generator=generator) < 0.5, -1.0, 1.0) if config.flip else torch.ones(n)
    cos, sin = torch.cos(angle) / zoom, torch.sin(angle) / zoom
    # theta maps output coordinates to input coordinates: rotate and shrink (zoom in), mirror x, shift.
    theta = torch.stack([
        torch.stack([cos * mirror, -sin, shift[:, 0]], dim=1),
        torch.stack([sin * mirror, cos, shift[:, 1]], dim=1),
    ], dim=1)  # (N, 2, 3)
    out_height, out_width = (size, size) if size else (height, width)
    grid = F.affine_grid(theta, [n, channels, out_height, out_width], align_corners=False)  # (N, H', W', 2)
    warped = F.grid_sample(images, grid, mode="bilinear", padding_mode="border", align_corners=False)
    return warped, mirror < 0
