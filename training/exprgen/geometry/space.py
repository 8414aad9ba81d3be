"""One scale for human and character geometry: each feature's deviation from that face's neutral, in units
of how far that face's expressions move it.

A human's brows sit higher above the eyes than Bolt's, and his mouth opens less than Mira's; comparing raw
features would match faces by proportions, not by expression. Deviations from neutral, divided per feature
by the face's own spread, compare what the expressions do.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exprgen.geometry.character import CharacterGeometry

# A feature a character's key poses never move gets this fraction of the median feature spread as its own:
# divided by zero it would weigh infinitely, and this keeps it near rest as the character's poses do.
SCALE_FLOOR = 0.05


@dataclass(frozen=True)
class GeometrySpace:
    neutral: np.ndarray
    """(F,) the face's features at rest."""
    scale: np.ndarray
    """(F,) how far its expressions move each feature (a standard deviation)."""

    def __call__(self, features: np.ndarray) -> np.ndarray:
        """(..., F) features -> (..., F) standardized deviations."""
        return (features - self.neutral) / self.scale

    def inverse(self, deviations: np.ndarray) -> np.ndarray:
        """(..., F) standardized deviations -> (..., F) this face's features."""
        return self.neutral + deviations * self.scale

    @classmethod
    def human(cls, features: np.ndarray, labels: np.ndarray, neutral_class: int) -> "GeometrySpace":
        """From many people's (N, F) features and labels: the mean of the neutral faces and the spread of all
        (people differ, so the scale includes their differences as well as their expressions)."""
        neutral = features[np.asarray(labels) == neutral_class]
        if len(neutral) == 0:
            raise ValueError(f"GeometrySpace.human: no face has the neutral label {neutral_class}")
        scale = features.std(0)
        if np.any(scale <= 0):
            raise ValueError("GeometrySpace.human: a feature does not vary over these faces")
        return cls(neutral.mean(0), scale)

    @classmethod
    def character(cls, geometry: CharacterGeometry, key_poses: np.ndarray) -> "GeometrySpace":
        """From the character's rest pose and the spread of its (K, parameters) key-pose rigs."""
        rest = geometry.features(np.zeros((1, len(geometry.parameters))))[0]
        spread = geometry.features(key_poses).std(0)
        return cls(rest, np.maximum(spread, SCALE_FLOOR * np.median(spread)))

    @classmethod
    def for_character(cls, entry: dict, models_dir: Path) -> "GeometrySpace":
        """From a models/manifest.json character entry: its geometry and its key poses."""
        from exprgen.data.characters import KeyPoseLibrary
        from exprgen_core.manifest import expression_classes

        key_poses = KeyPoseLibrary.from_entry(entry, expression_classes(models_dir / "manifest.json")).rigs
        return cls.character(CharacterGeometry.load(entry, models_dir), key_poses)
