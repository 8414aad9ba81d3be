"""The geometric retargeting baseline: a character's rig fitted by least squares so that its geometric
features move from rest as the human's move from neutral, the way blendshape-mapping tools (Faceware and
the like) retarget. No perception is involved: this is what ExprGen's networks must beat.

    train = load_faces("fer2013-train")
    human = GeometrySpace.human(geometric_features(face_set_points("fer2013-train")), train.labels,
                                expression_classes().index("neutral"))
    retargeter = GeometricRetargeter.for_character(manifest_entry, human)
    rigs = retargeter.fit(geometric_features(points))  # (N, parameters) in [0, 1], the manifest's order

The human's deviation from the neutral mean is measured in human standard deviations (over all faces of
a data set) and given to the character in its own: the standard deviation of its features over its key
poses (exprgen.geometry.space), so a character whose brows barely move still raises them as far, for it,
as the human did.
"""

from pathlib import Path

import numpy as np
from scipy.optimize import least_squares, lsq_linear

from exprgen.geometry.character import CharacterGeometry
from exprgen.geometry.space import GeometrySpace
from exprgen_core.paths import MODELS_DIR

# Weight of the pull towards the rest pose, per parameter squared, against feature errors measured in the
# character's standard deviations: a control at 1 costs what a feature 0.03 deviations off does, enough to
# leave controls no feature asks for at 0 and to choose among controls that move the same features.
REGULARIZATION = 1e-3
# Central-difference step for the Jacobian: features are smooth in the rig (morph targets seen through a
# perspective camera), so this is exact to about 1e-8.
STEP = 1e-4
# least_squares' evaluations per face at most: real faces need a median of 4 to 26 (by character), but a
# target far outside what the rig reaches can take over a thousand (seconds a face) while moving the rig
# by less than the regularisation's pull.
MAX_EVALUATIONS = 100


class GeometricRetargeter:
    """Fits one character's rigs to human geometric features (see the module docstring)."""

    def __init__(
        self,
        geometry: CharacterGeometry,
        human: GeometrySpace,
        character: GeometrySpace,
        regularization: float = REGULARIZATION,
    ) -> None:
        """`human`: how human features are measured (neutral and spread); `character`: the character's own
        (GeometrySpace.character of `geometry`)."""
        self.geometry = geometry
        self.human = human
        self.character = character
        self.parameter_count = len(geometry.parameters)
        self.regularization = regularization
        self._steps = np.concatenate([np.eye(self.parameter_count), -np.eye(self.parameter_count)]) * STEP  # (2P, P)
        self._rest_jacobian = self._jacobian(np.zeros(self.parameter_count))

    @classmethod
    def for_character(cls, entry: dict, human: GeometrySpace, models_dir: Path = MODELS_DIR) -> "GeometricRetargeter":
        """From a models/manifest.json character entry: its geometry and its key poses."""
        return cls(CharacterGeometry.load(entry, models_dir), human, GeometrySpace.for_character(entry, models_dir))

    def targets(self, human_features: np.ndarray) -> np.ndarray:
        """(N, len(FEATURES)) human features -> the character features they ask for, (N, len(FEATURES))."""
        return self.character.inverse(self.human(np.asarray(human_features, np.float64)))

    def fit(self, human_features: np.ndarray) -> np.ndarray:
        """(N, len(FEATURES)) human features -> (N, parameters) rigs in [0, 1], one bounded least-squares
        fit per face."""
        targets = self.targets(human_features)
        rigs = np.zeros((len(targets), self.parameter_count))
        for i, target in enumerate(targets):
            rigs[i] = self._fit_one(target)
        return rigs

    def _residuals(self, rig: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Feature errors in character standard deviations, then the pull towards rest: (F + P,)."""
        error = (self.geometry.features(rig[None])[0] - target) / self.character.scale
        return np.concatenate([error, np.sqrt(self.regularization) * rig])

    def _jacobian(self, rig: np.ndarray, target: np.ndarray | None = None) -> np.ndarray:
        """(F + P, P) derivatives of _residuals by central differences (the target does not enter)."""
        # Every shifted rig in one call: one projection of (2P, 24, 3) points instead of 2P small ones.
        shifted = self.geometry.features(rig + self._steps)  # (2P, F)
        count = self.parameter_count
        slopes = (shifted[:count] - shifted[count:]).T / (2 * STEP) / self.character.scale[:, None]  # (F, P)
        return np.concatenate([slopes, np.sqrt(self.regularization) * np.eye(count)])

    def _fit_one(self, target: np.ndarray) -> np.ndarray:
        # Started from the bounded fit of the features' linearisation at rest (they move almost linearly with
        # morph weights), which saves least_squares most of its evaluations: a median of 4 to 26 a face
        # over effectnet faces, by character, instead of 30 to 100 from rest.
        linear_target = -self._residuals(np.zeros(self.parameter_count), target)
        start = lsq_linear(self._rest_jacobian, linear_target, bounds=(0.0, 1.0), method="bvls").x.clip(0.0, 1.0)
        return least_squares(self._residuals, start, self._jacobian, bounds=(0.0, 1.0), method="trf",
                             max_nfev=MAX_EVALUATIONS, args=(target,)).x
