"""Geometric features of a face, defined once on 24 named 2D points, for humans and characters alike.

The points are `exprgen.characters.landmarks.LANDMARKS`, in that order, in image pixels (x right, y down).
A human gets them from the face mesh (HUMAN_LANDMARKS picks the 24 of its 468); a character from its
landmark vertices posed by a rig and projected through the viewer's camera (CharacterGeometry).

Every feature is measured in the face's own frame, so a tilted head reads like an upright one: the origin is
the midpoint between the eye centres, x runs from the face's right eye to its left eye, y points up (towards
the brows), and lengths are divided by the distance between the eye centres.
"""

import numpy as np

from exprgen.characters.landmarks import LANDMARKS

FEATURES = (
    "brow_inner_height",  # inner brow ends above the eye line (AU1 raises, AU4 lowers)
    "brow_outer_height",  # outer brow ends above the eye line (AU2)
    "brow_gap",  # distance between the inner brow ends (AU4 draws them together)
    "eye_opening",  # upper to lower lid (AU5 opens, AU7 and AU43 close)
    "mouth_width",  # corner to corner (AU20 stretches, AU18 and AU23 narrow)
    "mouth_opening",  # inner lips apart (AU25, AU26, AU27)
    "lip_corner_height",  # corners above the inner lips' midpoint (AU12 up, AU15 down)
    "upper_lip_raise",  # upper lip towards the nose tip, as minus their distance (AU10)
    "jaw_drop",  # nose tip to chin (AU26, AU27)
)
"""Names of geometric_features' columns, in order."""

# MediaPipe face-mesh indices of the 24 landmarks. "_L" is the face's own left (the image's right for a
# photo of someone facing the camera), as for the characters.
HUMAN_LANDMARKS = {
    "browInner_L": 336, "browMid_L": 334, "browOuter_L": 300,
    "browInner_R": 107, "browMid_R": 105, "browOuter_R": 70,
    "upperLid_L": 386, "lowerLid_L": 374, "eyeInner_L": 362, "eyeOuter_L": 263,
    "upperLid_R": 159, "lowerLid_R": 145, "eyeInner_R": 133, "eyeOuter_R": 33,
    "cheek_L": 425, "cheek_R": 205, "noseTip": 1,
    "mouthCorner_L": 291, "mouthCorner_R": 61,
    "upperLipInner": 13, "lowerLipInner": 14, "upperLipOuter": 0, "lowerLipOuter": 17,
    "chin": 152,
}
_HUMAN_INDEX = np.array([HUMAN_LANDMARKS[name] for name in LANDMARKS])
_AT = {name: i for i, name in enumerate(LANDMARKS)}
MOUTH = ("mouthCorner_L", "mouthCorner_R", "upperLipInner", "lowerLipInner")
"""The points whose mean is the mouth's centre."""


def human_points(landmarks: np.ndarray) -> np.ndarray:
    """(..., 468, 2 or 3) face-mesh landmarks -> (..., 24, 2) points in LANDMARKS order."""
    return landmarks[..., _HUMAN_INDEX, :2]


def eye_centres(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The face's right and left eye centres, (..., 2) each: the midpoints of each eye's corners."""
    right = (points[..., _AT["eyeInner_R"], :] + points[..., _AT["eyeOuter_R"], :]) / 2
    left = (points[..., _AT["eyeInner_L"], :] + points[..., _AT["eyeOuter_L"], :]) / 2
    return right, left


def alignment_keypoints(points: np.ndarray) -> np.ndarray:
    """(..., 24, 2) points in LANDMARKS order -> (..., 6, 2) in the face detector's keypoint order (the face's
    right eye, left eye, nose tip, mouth centre, right ear, left ear), what exprgen.face.align.crop_matrix
    takes: the eye centres, the nose tip, the mean of the mouth's corners and inner lips, and the outer eye
    corners for the ears (alignment never reads them)."""
    right, left = eye_centres(points)
    mouth = sum(points[..., _AT[name], :] for name in MOUTH) / len(MOUTH)
    return np.stack([right, left, points[..., _AT["noseTip"], :], mouth, points[..., _AT["eyeOuter_R"], :],
                     points[..., _AT["eyeOuter_L"], :]], axis=-2)


def face_frame(points: np.ndarray) -> np.ndarray:
    """(..., 24, 2) image points -> (..., 24, 2) in the face frame: eye midpoint at the origin, x towards the
    face's left eye, y up, one unit between the eye centres."""
    right, left = eye_centres(points)
    axis = left - right  # (..., 2)
    scale = np.linalg.norm(axis, axis=-1, keepdims=True)  # (..., 1)
    if np.any(scale < 1e-9):
        raise ValueError("geometric features: the eye centres coincide; these are no face's landmarks")
    x_axis = axis / scale
    y_axis = np.stack([x_axis[..., 1], -x_axis[..., 0]], axis=-1)  # x turned 90 degrees: up in a y-down image
    centred = (points - ((right + left) / 2)[..., None, :]) / scale[..., None, :]  # (..., 24, 2)
    return np.stack([np.sum(centred * x_axis[..., None, :], -1), np.sum(centred * y_axis[..., None, :], -1)], -1)


def geometric_features(points: np.ndarray) -> np.ndarray:
    """(..., 24, 2) image points in LANDMARKS order -> (..., len(FEATURES)) features."""
    p = face_frame(np.asarray(points, dtype=np.float64))

    def at(name: str) -> np.ndarray:
        return p[..., _AT[name], :]  # (..., 2)

    def up(name: str) -> np.ndarray:
        return at(name)[..., 1]

    def distance(a: str, b: str) -> np.ndarray:
        return np.linalg.norm(at(a) - at(b), axis=-1)

    inner_lips_middle = (up("upperLipInner") + up("lowerLipInner")) / 2
    columns = {
        "brow_inner_height": (up("browInner_L") + up("browInner_R")) / 2,
        "brow_outer_height": (up("browOuter_L") + up("browOuter_R")) / 2,
        "brow_gap": distance("browInner_L", "browInner_R"),
        "eye_opening": (distance("upperLid_L", "lowerLid_L") + distance("upperLid_R", "lowerLid_R")) / 2,
        "mouth_width": distance("mouthCorner_L", "mouthCorner_R"),
        "mouth_opening": distance("upperLipInner", "lowerLipInner"),
        "lip_corner_height": (up("mouthCorner_L") + up("mouthCorner_R")) / 2 - inner_lips_middle,
        "upper_lip_raise": -distance("noseTip", "upperLipOuter"),
        "jaw_drop": distance("noseTip", "chin"),
    }
    return np.stack([columns[name] for name in FEATURES], axis=-1)


def geometric_correlation(human: np.ndarray, character: np.ndarray) -> dict[str, float | None]:
    """Per feature, the Pearson correlation over images of the human's and the character's values (None for a
    feature that does not vary on one side)."""
    out = {}
    for k, name in enumerate(FEATURES):
        h, c = human[:, k], character[:, k]
        out[name] = None if h.std() < 1e-9 or c.std() < 1e-9 else float(np.corrcoef(h, c)[0, 1])
    return out


def correlation_mean(correlation: dict[str, float | None]) -> float | None:
    """The mean of geometric_correlation's per-feature values, leaving out the features it could not measure."""
    valid = [v for v in correlation.values() if v is not None]
    return float(np.mean(valid)) if valid else None
