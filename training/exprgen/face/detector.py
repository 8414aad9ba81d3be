"""BlazeFace short-range: every face in a photo, with its box, score and six keypoints, in image pixels.

The steps follow MediaPipe's face_detection_short_range graph: letterbox to 128x128, run the network,
decode the 896 anchors, keep scores over the threshold, merge overlapping boxes by weighted NMS. The same
steps run on zoomed squares of the photo (tile_matrices) for faces too small for the whole-photo letterbox.
web/src/face/BlazeFace.js is the browser's twin.
"""

import math
from dataclasses import dataclass

import numpy as np

from exprgen.face.warp import to_tensor, warp_affine

INPUT_SIZE = 128
# MediaPipe's SSD anchors for this model: (stride, anchors per cell); every anchor is 1x1, so only centres.
ANCHOR_LAYERS = ((8, 2), (16, 6))
# MediaPipe clips logits at +-100; 80 keeps exp() inside float32 as well as float64.
LOGIT_LIMIT = 80.0
# The second pass's tiles (tile_matrices) start every 1 / 1.5 = 2/3 of their side: neighbours overlap by a
# third. 1.5 is exact in binary, so a 3:2 photo's (length - side) / side = 2 gives its count without rounding.
STEPS_PER_TILE = 1.5


@dataclass(frozen=True)
class Detection:
    """One face: box (x0, y0, x1, y1), score in [0, 1], keypoints (6, 2) (networks.KEYPOINTS), image pixels."""

    box: np.ndarray
    score: float
    keypoints: np.ndarray

    @property
    def area(self) -> float:
        return float((self.box[2] - self.box[0]) * (self.box[3] - self.box[1]))


def anchor_centres() -> np.ndarray:
    """(896, 2) anchor centres in letterbox units (0..1), in the network's output order."""
    centres = []
    for stride, per_cell in ANCHOR_LAYERS:
        cells = INPUT_SIZE // stride
        grid = (np.arange(cells) + 0.5) / cells
        ys, xs = np.meshgrid(grid, grid, indexing="ij")
        centres.append(np.repeat(np.stack([xs.ravel(), ys.ravel()], axis=1), per_cell, axis=0))
    return np.concatenate(centres)


def square_matrix(x: float, y: float, side: float) -> np.ndarray:
    """Maps the 128x128 network input to the square of `side` pixels whose top left corner is (x, y) in the
    image (scale and offset only, as decode() needs)."""
    scale = side / INPUT_SIZE
    return np.array([[scale, 0.0, x], [0.0, scale, y]])


def letterbox_matrix(width: int, height: int) -> np.ndarray:
    """Maps the 128x128 letterbox to the image: the image fills it along its longer side, centred."""
    side = max(width, height)
    return square_matrix((width - side) / 2, (height - side) / 2, side)


def tile_matrices(width: int, height: int) -> list[np.ndarray]:
    """The zoomed squares of the second pass (square_matrix each), row by row: their side is half the
    photo's shorter side, or a quarter of its longer side if that is more; neighbours overlap by a third.

    The whole-photo letterbox shrinks a 640x480 photo 5 times, so a 60 px face reaches the network at
    12 px, smaller than the faces short-range BlazeFace was trained on (faces filling much of a selfie); a
    240 px tile shows it at 32 px. Overlapping by a third, some tile holds whole every face up to a third of
    its side; the NMS merges what two tiles see of one face. The quarter of the longer side bounds the cost
    on a panorama: at most 6 x 3 = 18 squares (12 for 4:3, 15 for 16:9, 9 for a square photo).
    """
    side = max(min(width, height) / 2, max(width, height) / 4)
    return [square_matrix(x, y, side) for y in _tile_starts(height, side) for x in _tile_starts(width, side)]


def _tile_starts(length: int, side: float) -> list[float]:
    """Where tiles of `side` begin along an edge of `length`: the fewest whose starts are at most
    side / STEPS_PER_TILE apart, the first and last flush with the ends."""
    if side >= length:
        return [(length - side) / 2]
    steps = math.ceil(STEPS_PER_TILE * (length - side) / side)
    return [i * (length - side) / steps for i in range(steps + 1)]


class BlazeFace:
    """The detector network in an onnxruntime session; `detect` gives every face, strongest first."""

    def __init__(self, session, min_score: float, nms_threshold: float) -> None:
        self.session = session
        self.min_score = min_score
        self.nms_threshold = nms_threshold
        self.anchors = anchor_centres()

    def detect(self, rgb: np.ndarray, squares: list[np.ndarray] | None = None) -> list[Detection]:
        """Every face in rgb (as_rgb), strongest first. `squares`: where to look, each a square_matrix (the
        network runs once a square); the whole image letterboxed when None. The candidates of all squares
        are merged by one weighted NMS, so a face two overlapping squares see is one detection."""
        if squares is None:
            squares = [letterbox_matrix(rgb.shape[1], rgb.shape[0])]
        return weighted_nms([found for matrix in squares for found in self.candidates(rgb, matrix)],
                            self.nms_threshold)

    def candidates(self, rgb: np.ndarray, matrix: np.ndarray) -> list[Detection]:
        """The network on the square `matrix` maps to; its candidates before NMS, in image pixels."""
        tensor = to_tensor(warp_affine(rgb, matrix, INPUT_SIZE, INPUT_SIZE), -1.0, 1.0)
        regressors, classificators = self.session.run(None, {"input": tensor})
        return self.decode(regressors[0], classificators[0, :, 0], matrix)

    def decode(self, regressors: np.ndarray, logits: np.ndarray, matrix: np.ndarray) -> list[Detection]:
        """Raw outputs to candidates in image pixels, before NMS; `matrix` maps input pixels to the image."""
        scores = 1.0 / (1.0 + np.exp(-np.clip(logits.astype(np.float64), -LOGIT_LIMIT, LOGIT_LIMIT)))
        keep = np.flatnonzero(scores >= self.min_score)
        raw = regressors[keep].astype(np.float64) / INPUT_SIZE
        anchors = self.anchors[keep]
        centres, sizes = anchors + raw[:, 0:2], raw[:, 2:4]
        points = anchors[:, None, :] + raw[:, 4:16].reshape(-1, 6, 2)
        # Box corners then keypoints, in input pixels, mapped to the image (scale and offset only).
        corners = np.concatenate([centres - sizes / 2, centres + sizes / 2], axis=1).reshape(-1, 2, 2)
        mapped = np.concatenate([corners, points], axis=1) * INPUT_SIZE * matrix[0, 0] + matrix[:, 2]
        return [
            Detection(mapped[i, :2].ravel(), float(scores[index]), mapped[i, 2:])
            for i, index in enumerate(keep)
            if sizes[i, 0] > 0 and sizes[i, 1] > 0
        ]


def weighted_nms(candidates: list[Detection], threshold: float) -> list[Detection]:
    """MediaPipe's weighted NMS: the strongest box absorbs every box overlapping it by IoU >= threshold;
    the merged box and keypoints are the score-weighted means, the score is the strongest one's."""
    remaining = sorted(candidates, key=lambda detection: -detection.score)
    merged = []
    while remaining:
        best = remaining[0]
        overlaps = [iou(best.box, other.box) >= threshold for other in remaining]
        cluster = [d for d, overlap in zip(remaining, overlaps) if overlap]
        remaining = [d for d, overlap in zip(remaining, overlaps) if not overlap]
        # Plain sums in score order (not numpy's pairwise sum), as the browser adds them.
        total = sum(d.score for d in cluster)
        box = sum(d.score * d.box for d in cluster) / total
        keypoints = sum(d.score * d.keypoints for d in cluster) / total
        merged.append(Detection(box, best.score, keypoints))
    return merged


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two (x0, y0, x1, y1) boxes."""
    width = min(a[2], b[2]) - max(a[0], b[0])
    height = min(a[3], b[3]) - max(a[1], b[1])
    if width <= 0 or height <= 0:
        return 0.0
    intersection = width * height
    return float(intersection / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - intersection))
