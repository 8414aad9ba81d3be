"""The one preprocessing every HCNN input gets, in training, evaluation and the browser.

A 48x48 gray face crop (a FER2013-style image, or the face pipeline's aligned crop of a photo) is
histogram-equalized with Pillow's ImageOps.equalize arithmetic (exprgen.face.align.equalize_histogram,
which web/src/face mirrors), then scaled to [0, 1]. FER2013's train split ships equalized; equalizing it
again changes it little and keeps one rule for every input, whatever its source.
"""

import numpy as np
import torch

from exprgen.face.align import equalize_histogram

BATCH = 500

# What models/manifest.json says, so the browser can reproduce it.
PREPROCESSING = {
    "layout": "NCHW",
    "color": "gray: ITU-R BT.601 luma (Pillow's convert('L')), one channel",
    "crop": "the face pipeline's aligned 48x48 crop (face-detector keypoints to FER2013's eye and mouth "
    "positions); FER2013-style 48x48 face images as they are",
    "equalize": "histogram equalization as Pillow's ImageOps.equalize, on the 48x48 uint8 crop",
    "range": [0, 1],
    "scale": "pixel / 255",
    "output": "logits in `classes` order, averaged inside the graph over the crop and its mirror image; "
    "softmax gives probabilities",
}


def equalize(images: np.ndarray) -> np.ndarray:
    """(N, H, W) uint8 -> (N, H, W) uint8, each image equalized on its own."""
    if images.dtype != np.uint8 or images.ndim != 3:
        raise ValueError(f"equalize: expected (N, H, W) uint8 images, got {images.shape} {images.dtype}")
    return np.stack([equalize_histogram(image) for image in images]) if len(images) else images.copy()


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """(N, H, W) uint8 equalized images -> (N, 1, H, W) float32 in [0, 1]: the network's input."""
    return torch.from_numpy(images).unsqueeze(1).float().div_(255)  # (N, H, W) -> (N, 1, H, W)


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
