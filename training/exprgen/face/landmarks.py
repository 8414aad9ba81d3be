"""MediaPipe's face mesh: 468 landmarks (x, y, z) of one detected face, in image pixels.

The region of interest follows MediaPipe's face_landmark graph: the detection box's centre, a square of
1.5 times its longer side, turned so that the eyes are level. web/src/face/FaceMesh.js is the browser's twin.
"""

import math

import numpy as np

from exprgen.face.detector import Detection
from exprgen.face.warp import to_tensor, warp_affine

INPUT_SIZE = 192
ROI_SCALE = 1.5
LANDMARK_COUNT = 468


def roi_matrix(detection: Detection) -> np.ndarray:
    """Maps the 192x192 crop to the image: centred on the box, its x axis along the eye line."""
    right_eye, left_eye = detection.keypoints[0], detection.keypoints[1]
    angle = math.atan2(left_eye[1] - right_eye[1], left_eye[0] - right_eye[0])
    box = detection.box
    side = ROI_SCALE * max(box[2] - box[0], box[3] - box[1])
    scale = side / INPUT_SIZE
    cos, sin = scale * math.cos(angle), scale * math.sin(angle)
    centre_x, centre_y = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
    half = INPUT_SIZE / 2
    return np.array([
        [cos, -sin, centre_x - cos * half + sin * half],
        [sin, cos, centre_y - sin * half - cos * half],
    ])


class FaceMesh:
    """The landmark network in an onnxruntime session."""

    def __init__(self, session) -> None:
        self.session = session

    def landmarks(self, rgb: np.ndarray, detection: Detection) -> np.ndarray:
        """(468, 3) landmarks in image pixels; z is on the x scale, smaller towards the camera."""
        matrix = roi_matrix(detection)
        tensor = to_tensor(warp_affine(rgb, matrix, INPUT_SIZE, INPUT_SIZE), 0.0, 1.0)
        raw, _face_flag = self.session.run(None, {"input": tensor})
        points = raw.reshape(LANDMARK_COUNT, 3).astype(np.float64)
        xy = points[:, :2] @ matrix[:, :2].T + matrix[:, 2]
        z = points[:, 2:] * math.hypot(matrix[0, 0], matrix[1, 0])
        return np.concatenate([xy, z], axis=1)
