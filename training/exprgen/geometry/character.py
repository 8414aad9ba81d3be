"""A character's landmark vertices under rigs, seen through the viewer's camera: its geometric features and
where its eyes and mouth sit in a render (for the same alignment human photos get)."""

import math
from pathlib import Path

import numpy as np

from exprgen.characters.glb import read_face_mesh
from exprgen.characters.landmarks import LANDMARKS
from exprgen.geometry.features import alignment_keypoints, geometric_features
from exprgen_core.paths import MODELS_DIR


def project(view: dict, positions: np.ndarray, size: int) -> np.ndarray:
    """(..., 3) scene positions -> (..., 2) pixels of a size x size render (x right, y down, pixel centres at
    .5): the camera of web/src/stage/CharacterStage.js, at view.target + (0, 0, distance) looking at the
    target, with a vertical field of view of view.fov degrees."""
    target = np.asarray(view["target"], dtype=np.float64)
    camera = target + (0.0, 0.0, view["distance"])
    offset = positions - camera
    depth = -offset[..., 2]  # the camera looks down -z
    focal = 1 / math.tan(math.radians(view["fov"]) / 2)
    ndc = offset[..., :2] * focal / depth[..., None]
    return np.stack([(ndc[..., 0] + 1) / 2 * size, (1 - ndc[..., 1]) / 2 * size], axis=-1)


class CharacterGeometry:
    """One character's landmark points and geometric features under rigs.

        geometry = CharacterGeometry.load(manifest_entry)
        geometry.features(rigs)      # (N, len(FEATURES)) for rigs (N, parameters) in parameter order
    """

    def __init__(self, entry: dict, glb: bytes) -> None:
        """`entry`: the character's models/manifest.json entry; `glb`: its file's bytes."""
        mesh = read_face_mesh(glb)
        self.name = entry["name"]
        self.parameters = [p["name"] for p in entry["parameters"]]
        self.view = entry["view"]
        order = [mesh.target_names.index(name) for name in self.parameters]
        index = np.array([entry["landmarks"][name] for name in LANDMARKS])
        self.rest = mesh.positions[index]  # (24, 3)
        self.deltas = mesh.targets[order][:, index]  # (parameters, 24, 3)

    @classmethod
    def load(cls, entry: dict, models_dir: Path = MODELS_DIR) -> "CharacterGeometry":
        return cls(entry, (models_dir / entry["file"]).read_bytes())

    def positions(self, rigs: np.ndarray) -> np.ndarray:
        """(N, parameters) rigs -> (N, 24, 3) landmark positions in the scene."""
        return self.rest + np.tensordot(np.asarray(rigs, dtype=np.float64), self.deltas, axes=1)

    def points(self, rigs: np.ndarray, size: int = 1) -> np.ndarray:
        """(N, parameters) rigs -> (N, 24, 2) landmark pixels in a size x size render."""
        return project(self.view, self.positions(rigs), size)

    def features(self, rigs: np.ndarray) -> np.ndarray:
        """(N, parameters) rigs -> (N, len(FEATURES)) geometric features (independent of render size)."""
        return geometric_features(self.points(rigs))

    def keypoints(self, size: int) -> np.ndarray:
        """(6, 2) pixels of the rest pose in a size x size render, in the face detector's keypoint order (the
        face's right eye, left eye, nose tip, mouth centre, right ear, left ear; the ears are the outer eye
        corners, as alignment never reads them): what exprgen.face.align.crop_matrix takes."""
        return alignment_keypoints(self.points(np.zeros((1, len(self.parameters))), size)[0])
