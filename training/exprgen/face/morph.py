"""Morphing one face crop into another along their face meshes: the frames between two photos of one person
that a face changing its expression slowly would give, where a cross-dissolve gives a ghost of two mouths.

Each frame's landmarks are the two faces' landmarks interpolated; both images are warped onto them, piecewise
affinely over the landmarks' Delaunay triangles (with a fixed ring of points around the crop so the whole
image moves with the face), and then blended with the same weight.
"""

import numpy as np
from scipy.ndimage import map_coordinates
from scipy.spatial import Delaunay

RING_POINTS_PER_SIDE = 4
"""Fixed points on each side of a square around the crop, half a crop outside it: the triangles between them
and the face carry the background without folding when a landmark lies at the crop's edge."""


def _ring(size: int) -> np.ndarray:
    """(4 * RING_POINTS_PER_SIDE, 2) points evenly around the square of side 2 * size centred on the crop."""
    low, high = -size / 2, 1.5 * size
    along = np.linspace(low, high, RING_POINTS_PER_SIDE + 1)
    perimeter = {(a, b) for a in along for b in (low, high)} | {(b, a) for a in along for b in (low, high)}
    return np.array(sorted(perimeter))


def warp_to_points(image: np.ndarray, points: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(S, S) float64: gray `image` (S, S) whose landmarks are `points` (K, 2, crop pixels) moved so that they
    land on `target` (K, 2); bilinear sampling, the nearest edge pixel outside."""
    size = image.shape[0]
    ring = _ring(size)
    source, destination = np.concatenate([points, ring]), np.concatenate([target, ring])
    triangles = Delaunay(destination, qhull_options="QJ")
    xs, ys = np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5)
    centres = np.stack([xs.ravel(), ys.ravel()], 1)  # (S*S, 2)
    simplex = triangles.find_simplex(centres)
    transform = triangles.transform[simplex]  # (S*S, 3, 2): inverse of each pixel's triangle, then its origin
    partial = np.einsum("nij,nj->ni", transform[:, :2], centres - transform[:, 2])
    barycentric = np.concatenate([partial, 1 - partial.sum(1, keepdims=True)], 1)  # (S*S, 3)
    sampled = np.einsum("nk,nkd->nd", barycentric, source[triangles.simplices[simplex]])  # (S*S, 2) x, y
    return map_coordinates(image.astype(np.float64), [sampled[:, 1] - 0.5, sampled[:, 0] - 0.5], order=1,
                           mode="nearest").reshape(size, size)


def morph(start: np.ndarray, end: np.ndarray, start_points: np.ndarray, end_points: np.ndarray,
          steps: int) -> np.ndarray:
    """(steps + 1, S, S) uint8: gray crop `start` morphed into `end`, both ends as they are; `*_points` (K, 2)
    are each crop's landmarks (the face mesh's x, y) in crop pixels."""
    if start.shape != end.shape or start.ndim != 2 or start.shape[0] != start.shape[1]:
        raise ValueError(f"morph: two square gray crops of one size, not {start.shape} and {end.shape}")
    if start_points.shape != end_points.shape or start_points.ndim != 2 or start_points.shape[1] != 2:
        raise ValueError(f"morph: (K, 2) landmarks for both crops, not {start_points.shape} and {end_points.shape}")
    frames = [start.copy()]
    for weight in np.linspace(0.0, 1.0, steps + 1)[1:-1]:
        target = (1 - weight) * start_points + weight * end_points
        blended = ((1 - weight) * warp_to_points(start, start_points, target)
                   + weight * warp_to_points(end, end_points, target))
        frames.append(np.clip(np.round(blended), 0, 255).astype(np.uint8))
    frames.append(end.copy())
    return np.stack(frames)
