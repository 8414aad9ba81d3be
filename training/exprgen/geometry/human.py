"""A human face's 24 landmark points from an image that is already an aligned face crop, with no detection.

FER2013's 48x48 images, the data sets' crops (load_faces) and `exprgen transfer --face-crop` inputs have
the eyes and mouth where exprgen.face.align.TEMPLATE puts them, so the detection the face mesh needs (its
region of interest is 1.5 times the detector's box) follows from the crop's side alone: crop_detection.

    with CropLandmarker() as landmarker:
        landmarks = landmarker.landmarks(crop)   # (468, 3) in crop pixels
    points = crop_points(crops)                  # (N, 24, 2) in LANDMARKS order, crop pixels
    points = face_set_points("fer2013-train")    # the same for a data set, cached under var/data
"""

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from exprgen.caches import file_digest, save_npz
from exprgen.characters.landmarks import LANDMARKS
from exprgen.data.expressions import CACHE_VERSION as FACES_CACHE_VERSION
from exprgen_core.manifest import expression_classes
from exprgen.data.expressions import face_set_key, load_faces
from exprgen_core.errors import UserError
from exprgen.face.align import TEMPLATE
from exprgen.face.detector import Detection
from exprgen.face.networks import LANDMARKER
from exprgen.face.pipeline import FacePipeline, FacePipelineOptions
from exprgen.face.warp import as_rgb
from exprgen.geometry.features import MOUTH, eye_centres, human_points
from exprgen_core.paths import DATA_CACHE_DIR, MODELS_DIR, SHARED_DATA_DIR

# Where BlazeFace puts its box on a face aligned to TEMPLATE: centred halfway from the eyes' midpoint to
# the mouth, with a side of 2.2 eye-to-mouth distances. Measured on 200 FER2013 and 200 effectnet test faces
# pasted into photos, each detection mapped into its own TEMPLATE frame: mean centre (0.50, 0.58) and side
# 0.85 of the crop in both sets; measured from the mesh's own eyes and mouth instead, 0.53 and 2.25.
# tests/python/test_geometry.py checks that the face mesh places landmarks from this box where it places
# them from a real detection.
BOX_CENTRE_ALONG = 0.5
BOX_SIDE = 2.2
# Crops are never aligned exactly (FER2013's faces sit up to a tenth of the side off TEMPLATE; effectnet's
# are 8% larger and 5% of the side higher), so after the first pass the region is placed again from the
# mesh's own eyes and mouth, as MediaPipe's tracking places a frame's region from the landmarks of the one
# before. Against the detector path on the same 150 faces pasted into photos this brings the mean landmark
# error from 9.1% to 6.2% of the inter-ocular distance on FER2013 and from 3.3% to 2.8% on effectnet (48x48
# gray), and the features' correlation with the detector path's to 0.81..0.97 and 0.92..0.97 (the detector
# path disagrees with itself by 2.8% and 1.9% when the photo is pasted at another size). A third pass
# changes no figure by more than 0.5 points.
PASSES = 2
# Bump when the points change in a way the cache key does not show, so stale caches are rebuilt.
POINTS_CACHE_VERSION = 1
# crop_points shows a progress bar from this many crops on.
PROGRESS_FROM = 1000


def crop_detection(size: int) -> Detection:
    """The detection an aligned size x size crop implies, in crop pixels."""
    return face_detection(*(TEMPLATE * size))


def face_detection(right_eye: np.ndarray, left_eye: np.ndarray, mouth: np.ndarray) -> Detection:
    """The detection BlazeFace would give a face with these eye and mouth centres. The nose sits at the box's
    centre (where the detector puts it on aligned faces); the ears, which nothing downstream reads, at the eyes."""
    eyes = (right_eye + left_eye) / 2
    centre = eyes + BOX_CENTRE_ALONG * (mouth - eyes)
    half = BOX_SIDE * np.linalg.norm(mouth - eyes) / 2
    keypoints = np.stack([right_eye, left_eye, centre, mouth, right_eye, left_eye])
    return Detection(np.concatenate([centre - half, centre + half]), 1.0, keypoints)


def eyes_and_mouth(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The right eye, left eye and mouth centres (2,) of (24, 2) points: each eye's corners' midpoint and the
    mean of the mouth corners and inner lips, which sit within 3% of the eye-to-mouth distance of the
    detector's keypoints."""
    right_eye, left_eye = eye_centres(points)
    mouth = points[[LANDMARKS.index(name) for name in MOUTH]].mean(axis=0)
    return right_eye, left_eye, mouth


class CropLandmarker:
    """The face mesh on aligned face crops, in one onnxruntime session. Not thread-safe; one per thread."""

    def __init__(self, threads: int = 1, models_dir: Path = MODELS_DIR) -> None:
        # The pipeline opens the mesh's session as every other client does; its detector goes unused.
        self.mesh = FacePipeline(FacePipelineOptions(landmarks=True, threads=threads, models_dir=models_dir)).mesh

    def landmarks(self, crop: np.ndarray) -> np.ndarray:
        """(468, 3) face-mesh landmarks of a square (S, S) gray or (S, S, 3) RGB uint8 crop, in crop pixels."""
        if crop.ndim < 2 or crop.shape[0] != crop.shape[1]:
            raise UserError(f"a face crop must be square with the face aligned like FER2013's, not {crop.shape}; "
                            "crop it so, or give the whole photo and let the detector find the face")
        rgb, detection = as_rgb(crop), crop_detection(crop.shape[0])
        for _ in range(PASSES - 1):
            detection = face_detection(*eyes_and_mouth(human_points(self.mesh.landmarks(rgb, detection))))
        return self.mesh.landmarks(rgb, detection)

    def close(self) -> None:
        self.mesh = None

    def __enter__(self) -> "CropLandmarker":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


def crop_points(crops: np.ndarray, models_dir: Path = MODELS_DIR, threads: int = 1) -> np.ndarray:
    """(N, S, S) gray or (N, S, S, 3) RGB uint8 aligned crops -> (N, 24, 2) points in LANDMARKS order, crop
    pixels. `threads` face meshes of one onnxruntime thread each, on contiguous shares of the crops (one by
    default, as the machine is often shared); a progress bar from PROGRESS_FROM crops on."""
    points = np.empty((len(crops), len(LANDMARKS), 2))
    shares = np.array_split(np.arange(len(crops)), max(1, min(threads, len(crops))))
    with tqdm(total=len(crops), desc="face mesh", unit=" faces", leave=False,
              disable=len(crops) < PROGRESS_FROM) as progress:
        def measure(indices: np.ndarray) -> None:
            # onnxruntime lets go of the GIL while it runs, so the threads' meshes run side by side.
            with CropLandmarker(threads=1, models_dir=models_dir) as landmarker:
                for i in indices:
                    points[i] = human_points(landmarker.landmarks(crops[i]))
                    progress.update()

        with ThreadPoolExecutor(len(shares)) as pool:
            list(pool.map(measure, shares))  # list(): a share's exception is raised here
    return points


def face_set_points(
    name: str, data_dir: Path = SHARED_DATA_DIR, cache_dir: Path = DATA_CACHE_DIR, models_dir: Path = MODELS_DIR
) -> np.ndarray:
    """(N, 24, 2) points of load_faces(name)'s images, in its order, in 48x48 crop pixels; cached as
    DATA_CACHE_DIR/<name>.points.npz, rebuilt when the tarball's content (not its date: copies keep the cache),
    the class order or the landmark model changes."""
    model = file_digest(LANDMARKER.path(models_dir))
    key = (f"points v{POINTS_CACHE_VERSION} faces v{FACES_CACHE_VERSION} {face_set_key(name, data_dir)} "
           f"{' '.join(expression_classes())} {model} box {BOX_CENTRE_ALONG} {BOX_SIDE} passes {PASSES}")
    cache = cache_dir / f"{name}.points.npz"
    if cache.is_file():
        with np.load(cache) as cached:
            if str(cached["key"]) == key:
                return cached["points"]
    points = crop_points(load_faces(name, data_dir, cache_dir).images, models_dir)  # only now: 70 MB for FER2013
    save_npz(cache, key=key, points=points)
    return points
