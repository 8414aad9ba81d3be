"""Pixel sampling shared by every stage: composite, then warp through an affine map with antialiasing.

web/src/face/warp.js implements the same arithmetic step for step (integer compositing and box sums,
double-precision bilinear weights), so the browser feeds the networks the same tensors as Python.

Coordinates are continuous: pixel (i, j) covers [j, j+1) x [i, i+1), its centre is (j + 0.5, i + 0.5).
A warp matrix is 2x3 and maps output coordinates to source coordinates.
"""

import math

import numpy as np


def composite_over_black(rgba: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 RGBA to (H, W, 3) uint8 RGB over black, rounded: (c * a + 127) // 255."""
    # c * a + 127 <= 65152 fits uint16: half the memory of uint32 on a large photo.
    return ((rgba[..., :3].astype(np.uint16) * rgba[..., 3:4] + 127) // 255).astype(np.uint8)


def as_rgb(pixels: np.ndarray) -> np.ndarray:
    """(H, W) gray, (H, W, 3) RGB or (H, W, 4) RGBA uint8 pixels as what warp_affine samples: RGB, or
    RGBA left as it is when it is opaque (its alpha is then ignored; summing a contiguous RGBA array is
    ten times faster than summing an RGB view of it)."""
    if pixels.dtype != np.uint8 or pixels.ndim not in (2, 3) or (pixels.ndim == 3 and pixels.shape[2] not in (3, 4)):
        raise ValueError("FacePipeline: pixels must be uint8 (H, W), (H, W, 3) or (H, W, 4), "
                         f"not {pixels.dtype} {pixels.shape}")
    if pixels.ndim == 2:
        return np.repeat(pixels[..., None], 3, axis=2)
    if pixels.shape[2] == 4 and not _opaque(pixels):
        return composite_over_black(pixels)
    return pixels


def _opaque(rgba: np.ndarray) -> bool:
    # Read as little-endian 32-bit words, alpha is the top byte: one contiguous pass instead of a strided one.
    words = np.ascontiguousarray(rgba).view("<u4")
    return bool(words.min() >= 0xFF000000)


def warp_affine(rgb: np.ndarray, matrix: np.ndarray, width: int, height: int) -> np.ndarray:
    """Sample rgb (from as_rgb) at matrix @ (output pixel centre); (height, width, 3) float64 in [0, 255],
    black outside.

    Bilinear sampling alone aliases when it shrinks; where an output pixel spans k >= 2 source pixels the
    source is first averaged over k x k blocks (aligned to the image origin, so the result does not depend
    on which part of the image is read).
    """
    matrix = np.asarray(matrix, dtype=np.float64)
    scale = math.sqrt(abs(matrix[0, 0] * matrix[1, 1] - matrix[0, 1] * matrix[1, 0]))
    block = max(1, math.floor(scale))
    xs, ys = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    # Source positions in (block-averaged) pixel-index space, where pixel centres are integers.
    sx = (matrix[0, 0] * xs + matrix[0, 1] * ys + matrix[0, 2]) / block - 0.5
    sy = (matrix[1, 0] * xs + matrix[1, 1] * ys + matrix[1, 2]) / block - 0.5
    x0, y0 = np.floor(sx).astype(np.int64), np.floor(sy).astype(np.int64)
    fx, fy = (sx - x0)[..., None], (sy - y0)[..., None]

    # Only the blocks the taps touch are averaged: the bounding box of (x0, y0) .. (x0 + 1, y0 + 1).
    rows, cols = rgb.shape[0], rgb.shape[1]
    left, top = max(0, int(x0.min())), max(0, int(y0.min()))
    right = min(-(-cols // block), int(x0.max()) + 2)
    bottom = min(-(-rows // block), int(y0.max()) + 2)
    if right <= left or bottom <= top:
        return np.zeros((height, width, 3))
    # Two rows and columns of zeros around the averaged blocks: a tap outside the image lands on them (the
    # clipping below moves it no further in) and reads black.
    source = np.zeros((bottom - top + 4, right - left + 4, 3))
    region = rgb[top * block:bottom * block, left * block:right * block]
    source[2:-2, 2:-2] = box_average(region, block)[..., :3]
    flat = source.reshape(-1, 3)
    tx = np.clip(x0 - left + 2, 0, source.shape[1] - 2)
    ty = np.clip(y0 - top + 2, 0, source.shape[0] - 2)
    index = ty * source.shape[1] + tx

    def tap(offset: int) -> np.ndarray:
        return np.take(flat, index + offset, axis=0)

    upper = (1 - fx) * tap(0) + fx * tap(1)
    lower = (1 - fx) * tap(source.shape[1]) + fx * tap(source.shape[1] + 1)
    return (1 - fy) * upper + fy * lower


def box_average(pixels: np.ndarray, block: int) -> np.ndarray:
    """Mean of every block x block tile of (H, W, C) uint8 pixels as float64; tiles cut by the right or
    bottom edge average what is there."""
    if block == 1:
        return pixels.astype(np.float64)
    # Rows first, over the whole (contiguous) image: up to 257 levels of 255 fit uint16.
    rows = block_sums(pixels, block, np.uint16 if block <= 257 else np.uint32)
    sums = block_sums(rows.transpose(1, 0, 2), block, np.uint32).transpose(1, 0, 2)
    row_counts = np.minimum(block, pixels.shape[0] - np.arange(sums.shape[0]) * block)
    col_counts = np.minimum(block, pixels.shape[1] - np.arange(sums.shape[1]) * block)
    return sums / (row_counts[:, None] * col_counts[None, :])[..., None]


def block_sums(values: np.ndarray, block: int, dtype: type) -> np.ndarray:
    """Sums of every `block` consecutive rows (the last group may be shorter)."""
    sums = np.zeros((-(-values.shape[0] // block),) + values.shape[1:], dtype=dtype)
    for offset in range(block):
        part = values[offset::block]
        sums[:part.shape[0]] += part
    return sums


def to_tensor(rgb: np.ndarray, low: float, high: float) -> np.ndarray:
    """(H, W, 3) values in [0, 255] to a (1, 3, H, W) float32 tensor in [low, high]."""
    scaled = rgb * ((high - low) / 255.0) + low
    return np.ascontiguousarray(scaled.transpose(2, 0, 1)[None], dtype=np.float32)
