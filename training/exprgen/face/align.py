"""Alignment: a similarity transform (rotation, uniform scale, shift) from the detector's eyes and mouth to
where they sit in a FER2013 image, so photo crops look like the images the expression network learns from.
web/src/face/align.js is the browser's twin.
"""

import numpy as np

from exprgen.face.warp import warp_affine

# Keypoints used (indices into networks.KEYPOINTS): both eyes and the mouth. The nose tip is left out: it
# moves with head yaw far more than the others.
ALIGN_KEYPOINTS = (0, 1, 3)
# Where those keypoints sit in a FER2013 image, as fractions of its side: the detector's mean keypoints over
# 2,000 FER2013 test images (eyes 0.318/0.674, 0.386; mouth 0.502, 0.768), made left-right symmetric.
# tests/python/test_face.py checks them against the data.
TEMPLATE = np.array([
    [0.322, 0.386],
    [0.678, 0.386],
    [0.500, 0.768],
])
# ITU-R BT.601 luma, as FER2013's gray images and Pillow's convert("L") use.
LUMA = (0.299, 0.587, 0.114)


def similarity_matrix(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The 2x3 similarity that maps source points onto target points with the least squared error."""
    (sx, sy), (tx, ty) = source.mean(axis=0), target.mean(axis=0)
    p, q = source - (sx, sy), target - (tx, ty)
    # Sums written out in the order web/src/face/align.js adds them, so both round alike.
    norm = (p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1]).sum()
    a = (p[:, 0] * q[:, 0] + p[:, 1] * q[:, 1]).sum() / norm
    b = (p[:, 0] * q[:, 1] - p[:, 1] * q[:, 0]).sum() / norm
    return np.array([
        [a, -b, tx - (a * sx - b * sy)],
        [b, a, ty - (b * sx + a * sy)],
    ])


def crop_matrix(keypoints: np.ndarray, size: int) -> np.ndarray:
    """Maps the size x size aligned crop to the image, from the detector's (6, 2) keypoints."""
    return similarity_matrix(TEMPLATE * size, keypoints[list(ALIGN_KEYPOINTS)])


def aligned_crop(rgb: np.ndarray, matrix: np.ndarray, size: int, grayscale: bool, equalize: bool) -> np.ndarray:
    """The crop as uint8, (size, size) gray or (size, size, 3) RGB; `equalize` spreads its histogram."""
    samples = warp_affine(rgb, matrix, size, size)
    if grayscale:
        # Written out rather than `samples @ LUMA`: BLAS may fuse or reorder, and the browser sums in this order.
        samples = LUMA[0] * samples[..., 0] + LUMA[1] * samples[..., 1] + LUMA[2] * samples[..., 2]
    crop = np.floor(samples + 0.5).clip(0, 255).astype(np.uint8)
    return equalize_histogram(crop) if equalize else crop


def equalize_histogram(pixels: np.ndarray) -> np.ndarray:
    """Histogram equalisation with the arithmetic of Pillow's ImageOps.equalize (how FER2013's train split
    was made), each channel on its own."""
    if pixels.ndim == 3:
        return np.stack([equalize_histogram(pixels[..., c]) for c in range(pixels.shape[2])], axis=2)
    histogram = np.bincount(pixels.ravel(), minlength=256)
    last = histogram[np.flatnonzero(histogram)[-1]]
    step = (histogram.sum() - last) // 255
    if step == 0:
        return pixels.copy()
    before = np.concatenate([[0], np.cumsum(histogram)[:-1]])
    lut = np.minimum(255, (before + step // 2) // step).astype(np.uint8)
    return lut[pixels]
