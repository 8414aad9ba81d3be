"""Facial actions: the anatomical deformations every face supports, one displacement field each.

Actions follow FACS action units (see ../shared/design/expressions.md). A character's rig controls are
weighted sums of actions (`rig.py`): the primary's controls are the actions themselves, the secondaries
combine them differently, so no two rigs share parameters. Unilateral actions end with _L or _R (the
character's left is +X) and move only vertices on their own side, fading out across the midline.
"""

from collections.abc import Callable

import numpy as np

from exprgen.characters.face import FaceModel, Region
from exprgen.characters.geometry import smoothstep

SIDES = {"L": 1, "R": -1}
BILATERAL = ("AU1", "AU2", "AU4", "AU5", "AU43", "AU7", "AU6", "AU9", "AU10", "AU12", "AU15", "AU20")
CENTRAL = ("AU18", "AU24", "AU16", "AU17", "AU26")
ACTION_NAMES = tuple(f"{au}_{s}" for au in BILATERAL for s in SIDES) + CENTRAL

ACTION_DESCRIPTIONS = {
    "AU1": "inner brow raiser",
    "AU2": "outer brow raiser",
    "AU4": "brow lowerer",
    "AU5": "upper lid raiser",
    "AU43": "eye closure",
    "AU7": "lid tightener",
    "AU6": "cheek raiser",
    "AU9": "nose wrinkler",
    "AU10": "upper lip raiser",
    "AU12": "lip corner puller",
    "AU15": "lip corner depressor",
    "AU20": "lip stretcher",
    "AU18": "lip pucker",
    "AU24": "lip pressor",
    "AU16": "lower lip depressor",
    "AU17": "chin raiser",
    "AU26": "jaw drop",
}


def falloff(points: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """A smooth bump, 1 at `center` and exactly 0 from `radius` on, so every action stays in its region."""
    d2 = np.sum((points - center) ** 2, axis=-1) / (radius * radius)
    return np.clip(1.0 - d2, 0.0, 1.0) ** 3


class ActionField:
    """Computes the displacement of every face vertex for each action of one FaceModel."""

    def __init__(self, model: FaceModel):
        self.model = model
        face = model.face
        self.p = face.positions
        self.region = face.labels["region"]
        self.w = model.mouth_half_width
        self.skin = self.region == Region.SKIN
        self.cavity = self.region == Region.CAVITY
        self.mouth = np.nan_to_num(face.labels["mouth"])
        self.lip = np.nan_to_num(face.labels["lip"])
        beta = face.labels["beta"]
        self.upper = np.where(np.isnan(beta), 0.0, smoothstep(-0.2, 0.25, np.sin(np.nan_to_num(beta))))
        self.lower = np.where(np.isnan(beta), 0.0, smoothstep(0.2, -0.25, np.sin(np.nan_to_num(beta))))
        # How far the jaw carries each point of the lower lip: all of the middle, none of the corners, so
        # the open mouth is an oval rather than a box.
        self.jaw_lip = np.where(np.isnan(beta), 0.0, np.clip(-np.sin(np.nan_to_num(beta)), 0.0, 1.0) ** 0.6)
        self.soft = self.skin | self.cavity  # flesh that stretches with the mouth
        eye_y = min(model.anchors["eye_center_L"][1], model.anchors["eye_center_R"][1])
        self.mouth_y = model.anchors["mouth_center"][1]
        # The mouth's rings reach far up the face; mouth actions stop well below the eyes.
        self.under_eyes = smoothstep(eye_y - 0.05, eye_y - 0.25, self.p[:, 1])

    def side_mask(self, side: int) -> np.ndarray:
        """1 on `side`, 0 on the other, a soft seam across the midline (x = 0 is 0.5)."""
        return smoothstep(-0.06, 0.06, side * self.p[:, 0])

    def zeros(self) -> np.ndarray:
        return np.zeros_like(self.p)

    def all(self) -> dict[str, np.ndarray]:
        deltas = {}
        for au in BILATERAL:
            for suffix, side in SIDES.items():
                deltas[f"{au}_{suffix}"] = getattr(self, au.lower())(side)
        for au in CENTRAL:
            deltas[au] = getattr(self, au.lower())()
        return deltas

    # --- helpers --------------------------------------------------------------------------------------
    def _brow(self, side: int) -> tuple[np.ndarray, np.ndarray]:
        face = self.model.face
        index = np.nonzero((self.region == Region.BROW) & (face.labels["side"] == side))[0]
        return index, face.labels["along"][index]

    def _lid(self, delta: np.ndarray, name: str, side: int, shift_deg: float) -> None:
        shell = self.model.lids[(name, side)]
        delta[shell.indices] += shell.positions(shift_deg) - shell.positions(0.0)

    def _move(self, delta: np.ndarray, weight: np.ndarray, offset) -> None:
        delta += weight[:, None] * np.asarray(offset, dtype=np.float64)

    def _anchor(self, name: str, side: int) -> np.ndarray:
        return self.model.anchors[f"{name}_{'L' if side > 0 else 'R'}"]

    def _forehead(self, side: int, center: np.ndarray, radius: float) -> np.ndarray:
        above_eyes = smoothstep(self._anchor("eye_center", side)[1], center[1], self.p[:, 1])
        return self.skin * falloff(self.p, center, radius) * above_eyes * self.side_mask(side)

    def _cheek(self, side: int, radius: float) -> np.ndarray:
        """Cheek flesh on `side`, fading out before it reaches the eye."""
        eye_y = self._anchor("eye_center", side)[1]
        below_eye = smoothstep(eye_y, eye_y - 0.15, self.p[:, 1])
        above_mouth = smoothstep(self.mouth_y, self.mouth_y + 0.12, self.p[:, 1])
        weight = falloff(self.p, self._anchor("cheek", side), radius) * below_eye * above_mouth
        return self.skin * weight * self.side_mask(side)

    # --- brows and forehead ---------------------------------------------------------------------------
    def au1(self, side: int) -> np.ndarray:
        travel = self.model.spec.brow_travel
        d = self.zeros()
        index, s = self._brow(side)
        weight = (1.0 - s) ** 1.3
        d[index, 1] += 0.16 * travel * weight
        d[index, 0] += -side * 0.02 * travel * weight
        inner = self._anchor("brow_inner", side)
        self._move(d, self._forehead(side, inner, 0.55), (0.0, 0.07 * travel, 0.0))
        return d

    def au2(self, side: int) -> np.ndarray:
        travel = self.model.spec.brow_travel
        d = self.zeros()
        index, s = self._brow(side)
        weight = 0.25 + 0.75 * s**1.1
        d[index, 1] += 0.14 * travel * weight
        outer = self._anchor("brow_outer", side)
        self._move(d, self._forehead(side, outer, 0.6), (0.0, 0.06 * travel, 0.0))
        return d

    def au4(self, side: int) -> np.ndarray:
        travel = self.model.spec.brow_travel
        d = self.zeros()
        index, s = self._brow(side)
        # Inner ends down far more than outer ones: the slant, not the height, is what reads as a frown.
        d[index, 1] += -0.19 * travel * (1.0 - 0.8 * s)
        d[index, 0] += -side * 0.08 * travel * (1.0 - s)
        d[index, 2] += 0.02 * travel
        inner = self._anchor("brow_inner", side)
        glabella = inner * np.array([0.4, 1.0, 1.0])
        furrow = self._forehead(side, glabella, 0.3)
        self._move(d, furrow, (-side * 0.02, -0.03, 0.0))
        self._lid(d, "upper", side, -4.0)
        return d

    # --- lids and cheeks ------------------------------------------------------------------------------
    def au5(self, side: int) -> np.ndarray:
        d = self.zeros()
        self._lid(d, "upper", side, self.model.spec.lid_raise_deg)
        self._lid(d, "lower", side, -3.0)
        return d

    def au43(self, side: int) -> np.ndarray:
        spec = self.model.spec
        d = self.zeros()
        close = spec.lid_open_deg - spec.lid_lower_deg - 6.0
        self._lid(d, "upper", side, -close)
        self._lid(d, "lower", side, 5.0)
        return d

    def au7(self, side: int) -> np.ndarray:
        d = self.zeros()
        self._lid(d, "upper", side, -7.0)
        self._lid(d, "lower", side, 11.0)
        return d

    def au6(self, side: int) -> np.ndarray:
        d = self.zeros()
        self._lid(d, "lower", side, 10.0)
        cheek = self._cheek(side, 0.5)
        self._move(d, cheek, (side * 0.01, 0.07, 0.035))
        return d

    # --- nose and mouth -------------------------------------------------------------------------------
    def au9(self, side: int) -> np.ndarray:
        d = self.zeros()
        nose = self.skin * falloff(self.p, self._anchor("nose_side", side), 0.32) * self.side_mask(side)
        self._move(d, nose, (side * 0.015, 0.045, -0.01))
        upper_lip = self.soft * self.upper * self.mouth**2 * self.under_eyes * self.side_mask(side)
        upper_lip *= np.exp(-0.5 * ((side * self.p[:, 0] - 0.3 * self.w) / (0.45 * self.w)) ** 2)
        self._move(d, upper_lip, (0.0, 0.03, 0.0))
        index, s = self._brow(side)
        d[index, 1] += -0.035 * (1.0 - s)
        return d

    def au10(self, side: int) -> np.ndarray:
        d = self.zeros()
        lateral = np.exp(-0.5 * ((side * self.p[:, 0] - 0.38 * self.w) / (0.42 * self.w)) ** 2)
        upper_lip = self.soft * self.upper * self.mouth**1.5 * lateral * self.under_eyes * self.side_mask(side)
        self._move(d, upper_lip, (0.0, 0.085, 0.02))
        return d

    def au12(self, side: int) -> np.ndarray:
        d = self.zeros()
        corner = self._anchor("mouth_corner", side)
        weight = self.soft * self.under_eyes * falloff(self.p, corner, 0.8 * self.w) * self.side_mask(side)
        self._move(d, weight, (side * 0.06, 0.12, -0.05))
        cheek = self._cheek(side, 0.55)
        self._move(d, cheek, (0.0, 0.025, 0.01))
        return d

    def au15(self, side: int) -> np.ndarray:
        d = self.zeros()
        corner = self._anchor("mouth_corner", side)
        weight = self.soft * self.under_eyes * falloff(self.p, corner, 0.8 * self.w) * self.side_mask(side)
        self._move(d, weight, (side * 0.015, -0.11, -0.01))
        return d

    def au20(self, side: int) -> np.ndarray:
        d = self.zeros()
        corner = self._anchor("mouth_corner", side)
        weight = self.soft * self.under_eyes * falloff(self.p, corner, 1.0 * self.w) * self.side_mask(side)
        self._move(d, weight, (side * 0.11, -0.02, -0.045))
        return d

    def au18(self) -> np.ndarray:
        d = self.zeros()
        weight = self.soft * self.mouth**1.5 * self.under_eyes
        d[:, 0] += -0.45 * self.p[:, 0] * weight
        d[:, 2] += 0.1 * weight
        return d

    def au24(self) -> np.ndarray:
        d = self.zeros()
        weight = self.soft * self.mouth**2 * self.under_eyes
        lips = self.lip * self.soft
        self._move(d, lips, -0.035 * self.model.frame["m"])
        d[:, 1] += 0.012 * weight * (self.lower - self.upper)
        d[:, 0] += -0.08 * self.p[:, 0] * weight
        return d

    def au16(self) -> np.ndarray:
        d = self.zeros()
        center = np.exp(-0.5 * (self.p[:, 0] / (0.55 * self.w)) ** 2)
        weight = self.soft * self.lower * self.mouth**1.5 * center
        self._move(d, weight, (0.0, -0.08, 0.02))
        return d

    def au17(self) -> np.ndarray:
        d = self.zeros()
        chin = self.skin * falloff(self.p, self.model.anchors["chin"], 0.7)
        self._move(d, chin, (0.0, 0.05, 0.03))
        lower_lip = self.soft * self.lower * self.mouth**2
        self._move(d, lower_lip, (0.0, 0.025, 0.03))
        return d

    def jaw(self) -> tuple[np.ndarray, np.ndarray]:
        """How far the jaw carries each vertex (0 to 1), and the jaw's hinge: what every jaw move shares."""
        model = self.model
        center = model.anchors["mouth_center"]
        hinge = center + np.array([0.0, 0.32, -0.95])
        below = smoothstep(center[1] + 0.08, center[1] - 0.3, self.p[:, 1])
        front = smoothstep(hinge[2] - 0.3, hinge[2] + 0.4, self.p[:, 2])
        far_from_mouth = below * front
        weight = np.where(self.soft, self.mouth * self.jaw_lip + (1.0 - self.mouth) * far_from_mouth, 0.0)
        weight = np.where(self.cavity & (self.mouth > 0.999) & np.isnan(model.face.labels["beta"]), 0.5, weight)
        jaw_parts = (self.region == Region.TEETH_LOWER) | (self.region == Region.TONGUE)
        return np.where(jaw_parts, 1.0, weight), hinge

    def au26(self) -> np.ndarray:
        """Jaw drop: the lower face, lower lip, lower teeth and tongue rotate about a hinge near the ears."""
        weight, hinge = self.jaw()
        angle = np.radians(self.model.spec.jaw_angle_deg)
        rel = self.p - hinge
        cos, sin = np.cos(angle), np.sin(angle)
        rotated = np.stack([rel[:, 0], rel[:, 1] * cos - rel[:, 2] * sin, rel[:, 1] * sin + rel[:, 2] * cos], -1)
        return weight[:, None] * (rotated - rel)


def action_deltas(model: FaceModel, extra: dict[str, Callable[[FaceModel], np.ndarray]] | None = None):
    """Every action's per-vertex displacement of `model.face`, plus a character's own extra actions."""
    deltas = ActionField(model).all()
    for name, build in (extra or {}).items():
        deltas[name] = build(model)
    return deltas
