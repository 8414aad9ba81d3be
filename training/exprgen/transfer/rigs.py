"""One face's rigs for every character, by either method, as `exprgen transfer --json` prints them and
`exprgen study add-stimuli` uploads them."""

import numpy as np

from exprgen.geometry.features import geometric_features, human_points
from exprgen.geometry.retarget import GeometricRetargeter
from exprgen.transfer.runtime import TransferNetworks, TransferResult


def face_geometry(landmarks: np.ndarray) -> np.ndarray:
    """One face's (468, 3) face-mesh landmarks -> (1, features) geometric features, what both methods follow."""
    return geometric_features(human_points(landmarks))[None]


def network_rigs(networks: TransferNetworks, result: TransferResult) -> dict[str, dict[str, float]]:
    """Every character's rig for the (one) face of `result`, as `exprgen transfer --json` prints it."""
    return {name: networks.rig_dict(name, rig[0]) for name, rig in result.rigs.items()}


def geometric_rigs(networks: TransferNetworks, retargeters: dict[str, GeometricRetargeter],
                   features: np.ndarray) -> dict[str, dict[str, float]]:
    """Every character's rig from the geometric baseline, fitted to one face's (1, features) geometric
    features, as `exprgen transfer --method geometric --json` prints it."""
    return {name: networks.rig_dict(name, fit.fit(features)[0]) for name, fit in retargeters.items()}
