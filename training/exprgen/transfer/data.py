"""What the transfer stages share: network inputs from uint8 crops, frozen features, train/validation splits."""

import numpy as np
import torch

from exprgen.networks.preprocess import equalize, to_tensor

BATCH = 500


def network_input(crops: np.ndarray) -> torch.Tensor:
    """(N, 48, 48) uint8 crops, human or character -> (N, 1, 48, 48) network input: the one preprocessing."""
    return to_tensor(equalize(crops))


def pair_input(crops: np.ndarray, rest: np.ndarray) -> torch.Tensor:
    """(N, 48, 48) uint8 crops of one character and its (48, 48) rest-pose crop -> (N, 2, 48, 48), the SCNN's
    input (exprgen.networks.scnn.RestRelative): each crop stacked with the rest, both preprocessed alike."""
    images = network_input(crops)
    return torch.cat([images, network_input(rest[None]).expand(len(images), -1, -1, -1)], dim=1)


@torch.no_grad()
def batched(model: torch.nn.Module, inputs: torch.Tensor, method: str = "forward") -> torch.Tensor:
    """model.<method> over `inputs` in evaluation mode, BATCH at a time (the model is left in evaluation mode)."""
    model.eval()
    run = getattr(model, method)
    return torch.cat([run(inputs[i:i + BATCH]).float() for i in range(0, len(inputs), BATCH)])


def split(count: int, validation_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of a random (train, validation) split of `count` items."""
    order = np.random.default_rng(seed).permutation(count)
    cut = int(round(count * validation_fraction))
    return np.sort(order[cut:]), np.sort(order[:cut])
