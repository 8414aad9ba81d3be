"""The one preprocessing every HCNN input gets, in training, evaluation and the browser.

A 48x48 gray face crop (a FER2013-style image, or the face pipeline's aligned crop of a photo) is
histogram-equalized with Pillow's ImageOps.equalize arithmetic (exprgen.face.align.equalize_histogram,
which web/src/face mirrors), then scaled to [0, 1]. FER2013's train split ships equalized; equalizing it
again changes it little and keeps one rule for every input, whatever its source.
"""

import numpy as np
import torch

from exprgen.face.align import equalize_histogram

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
