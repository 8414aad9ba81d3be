"""The face pipeline: photo pixels in, the largest face out, with its aligned crop (and landmarks if asked).

    with FacePipeline(FacePipelineOptions(crop_size=48, equalize=True)) as pipeline:
        face = pipeline.detect(load_image("photo.jpg"))
        if face is None: ...  # no face found

web/src/face/FacePipeline.js runs the same steps in the browser and gives the same numbers.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exprgen.face.align import aligned_crop, crop_matrix
from exprgen.face.detector import BlazeFace, tile_matrices
from exprgen.face.landmarks import FaceMesh
from exprgen.face.networks import DETECTOR, LANDMARKER, Network
from exprgen.face.warp import as_rgb
from exprgen_core.paths import MODELS_DIR


@dataclass(frozen=True)
class FacePipelineOptions:
    """How FacePipeline finds and crops faces; the defaults suit the expression network's 48x48 gray input."""

    crop_size: int = 48
    """Side of the aligned crop in pixels."""
    grayscale: bool = True
    """Crop in gray (BT.601 luma, as FER2013) rather than RGB."""
    equalize: bool = False
    """Equalize the crop's histogram as Pillow's ImageOps.equalize does (FER2013's train split is equalized)."""
    landmarks: bool = False
    """Also run the face mesh for 468 landmarks (costs about as much again as detection)."""
    min_score: float = 0.5
    """Detections scoring lower are dropped (MediaPipe's default)."""
    nms_threshold: float = 0.3
    """Detections overlapping a stronger one by at least this IoU are merged into it (MediaPipe's default)."""
    tiles: bool = True
    """When the whole photo shows no face, look again in zoomed tiles (detector.tile_matrices): faces under
    100 px in a 640x480 photo are too small for the whole-photo pass. Up to 18 more detector runs."""
    threads: int = 1
    """onnxruntime intra-op threads; 1 matches the browser and the benchmark."""
    models_dir: Path = field(default=MODELS_DIR)
    """Where the converted networks are (`exprgen face convert` writes them)."""

    def __post_init__(self) -> None:
        if not 8 <= self.crop_size <= 1024:
            raise ValueError(f"FacePipelineOptions: crop_size must be 8..1024, not {self.crop_size}")
        if not 0 < self.min_score < 1 or not 0 < self.nms_threshold <= 1:
            raise ValueError("FacePipelineOptions: min_score must be in (0, 1) and nms_threshold in (0, 1]")
        if self.threads < 1:
            raise ValueError(f"FacePipelineOptions: threads must be at least 1, not {self.threads}")


@dataclass(frozen=True)
class Face:
    """The largest face of a photo. Coordinates are image pixels; the box may reach past the image's edge
    for a face the edge cuts."""

    box: tuple[float, float, float, float]
    """x0, y0, x1, y1."""
    score: float
    """Detector confidence in [0, 1]."""
    count: int
    """How many faces the photo has (this is the largest)."""
    keypoints: np.ndarray
    """(6, 2): networks.KEYPOINTS, the person's right eye first."""
    crop: np.ndarray
    """The aligned crop, uint8 (size, size) or (size, size, 3)."""
    crop_matrix: np.ndarray
    """(2, 3): maps crop coordinates to image coordinates."""
    landmarks: np.ndarray | None
    """(468, 3) face-mesh landmarks when FacePipelineOptions.landmarks is set."""

    def summary(self) -> dict:
        """The JSON the command line prints: box, score, count."""
        return {"box": [round(float(v), 1) for v in self.box], "score": round(self.score, 4), "count": self.count}


class FacePipeline:
    """Detects, picks the largest face, aligns it. Not thread-safe; one per thread."""

    def __init__(self, options: FacePipelineOptions | None = None) -> None:
        self.options = options or FacePipelineOptions()
        self.detector = BlazeFace(self._session(DETECTOR), self.options.min_score, self.options.nms_threshold)
        self.mesh = FaceMesh(self._session(LANDMARKER)) if self.options.landmarks else None

    def _session(self, network: Network):
        import onnxruntime

        settings = onnxruntime.SessionOptions()
        settings.intra_op_num_threads = self.options.threads
        settings.inter_op_num_threads = 1
        settings.log_severity_level = 3  # errors only: ort's notes on unused initializers are not ours
        path = network.path(self.options.models_dir)
        return onnxruntime.InferenceSession(str(path), settings, providers=["CPUExecutionProvider"])

    def detect(self, pixels: np.ndarray) -> Face | None:
        """The largest face in (H, W) gray, (H, W, 3) RGB or (H, W, 4) RGBA uint8 pixels; None if there is none."""
        if self.detector is None:
            raise RuntimeError("FacePipeline: detect() after close()")
        rgb = as_rgb(pixels)
        detections = self.detector.detect(rgb)
        if not detections and self.options.tiles:
            detections = self.detector.detect(rgb, tile_matrices(rgb.shape[1], rgb.shape[0]))
        if not detections:
            return None
        largest = max(detections, key=lambda detection: detection.area)
        options = self.options
        matrix = crop_matrix(largest.keypoints, options.crop_size)
        return Face(
            box=tuple(float(v) for v in largest.box),
            score=largest.score,
            count=len(detections),
            keypoints=largest.keypoints,
            crop=aligned_crop(rgb, matrix, options.crop_size, options.grayscale, options.equalize),
            crop_matrix=matrix,
            landmarks=self.mesh.landmarks(rgb, largest) if self.mesh else None,
        )

    def close(self) -> None:
        """Release the networks; detect() fails after this."""
        self.detector = None
        self.mesh = None

    def __enter__(self) -> "FacePipeline":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
