"""Facial moves no character's rig uses, which ARKit's 52 shapes need: the ARKit head (arkit_head.py) is their
only user.

They are kept apart from `ActionField.all()` on purpose: every action there enters every character's key-pose
fit, so a new one would change the committed characters. Like the actions, each move is a displacement of
every `face` vertex, the face's own left is +X, and `_L` / `_R` moves stay on their side. Gaze is the one
move of the `eyes` mesh (`gaze_deltas`): the eyeballs turn about their centres, and the lids follow a little.
"""

import numpy as np

from exprgen.characters.accessories import rotation
from exprgen.characters.actions import SIDES, ActionField, falloff
from exprgen.characters.face import FaceModel, Region
from exprgen.characters.geometry import smoothstep, vertex_normals

GAZE_DEG = {"Up": 25.0, "Down": 25.0, "In": 30.0, "Out": 30.0}
"""How far each gaze shape turns the eye at weight 1: about the reach of a human eye before the head turns."""

LID_FOLLOW = {"Up": (6.0, 3.0), "Down": (-10.0, -4.0)}
"""How far the (upper, lower) lid edges follow a vertical gaze, in degrees: a real upper lid rides on the
cornea, so looking down lowers it, and a gaze with still lids looks like a stare."""


class SupplementaryActions(ActionField):
    """The moves beyond `ActionField.all()`, on the same face labels and helpers."""

    def all(self) -> dict[str, np.ndarray]:
        deltas = {}
        for suffix, side in SIDES.items():
            deltas[f"AU14_{suffix}"] = self.au14(side)
            deltas[f"AU30_{suffix}"] = self.au30(side)
            deltas[f"mouthShift_{suffix}"] = self.mouth_shift(side)
            deltas[f"AU16_{suffix}"] = self.half("AU16", side)
            deltas[f"AU24_{suffix}"] = self.half("AU24", side)
        deltas.update(AU19=self.au19(), AU22=self.au22(), AU28_upper=self.au28(upper=True),
                      AU28_lower=self.au28(upper=False), AU29=self.au29(), AU34=self.au34(),
                      upperLipShrug=self.upper_lip_shrug(), mouthClose=self.mouth_close())
        for direction, (upper, lower) in LID_FOLLOW.items():
            for suffix, side in SIDES.items():
                d = self.zeros()
                self._lid(d, "upper", side, upper)
                self._lid(d, "lower", side, lower)
                deltas[f"lidsLook{direction}_{suffix}"] = d
        return deltas

    def _lip_zone(self) -> np.ndarray:
        """The flesh the mouth's own actions move (as AU18's), not reaching the eyes."""
        return self.soft * self.mouth**1.5 * self.under_eyes

    def half(self, name: str, side: int) -> np.ndarray:
        """One side's share of a central action: the two halves add up to the whole (the seam's masks sum
        to 1), as ARKit splits the lower lip and the lip press into Left and Right."""
        return self.side_mask(side)[:, None] * getattr(self, name.lower())()

    def au14(self, side: int) -> np.ndarray:
        """Dimpler: the lip corner pulled straight back into the cheek, a little outwards."""
        d = self.zeros()
        corner = self._anchor("mouth_corner", side)
        weight = self.soft * self.under_eyes * falloff(self.p, corner, 0.7 * self.w) * self.side_mask(side)
        self._move(d, weight, (side * 0.025, 0.005, -0.07))
        return d

    def au19(self) -> np.ndarray:
        """Tongue show: the tongue slides out over the lower lip, its tip furthest; the jaw drops a third of the
        way, since a tongue pushed through closed lips is no pose a face makes."""
        d = 0.35 * self.au26()
        tongue = self.region == Region.TONGUE
        m = self.model.frame["m"]
        reach = (self.p[tongue] - self.p[tongue].mean(0)) @ m
        front = (reach - reach.min()) / (reach.max() - reach.min())
        d[tongue] += (0.15 + 0.25 * front)[:, None] * m + np.array([0.0, -0.03, 0.0])
        return d

    def au22(self) -> np.ndarray:
        """Lip funneler: the lips flare forward into a rounded opening; unlike the pucker (AU18) they part."""
        d = self.zeros()
        weight = self._lip_zone()
        d[:, 0] += -0.25 * self.p[:, 0] * weight
        d[:, 2] += 0.08 * weight
        lips = self.soft * self.mouth**3
        d[:, 1] += 0.035 * lips * (self.upper - self.lower)
        return d

    def au28(self, upper: bool) -> np.ndarray:
        """Lip suck: one lip rolls in over the teeth, back into the mouth and toward the other lip."""
        frame = self.model.frame
        lips = self.lip * self.soft * (self.upper if upper else self.lower)
        d = self.zeros()
        self._move(d, lips, -0.06 * frame["m"] + (-0.025 if upper else 0.025) * frame["b"])
        return d

    def au29(self) -> np.ndarray:
        """Jaw thrust: what the jaw drop carries slides forward instead of turning."""
        weight, _ = self.jaw()
        d = self.zeros()
        self._move(d, weight, (0.0, 0.0, 0.09))
        return d

    def au30(self, side: int) -> np.ndarray:
        """Jaw sideways, toward `side`: what the jaw drop carries slides across."""
        weight, _ = self.jaw()
        d = self.zeros()
        self._move(d, weight, (side * 0.09, 0.0, 0.0))
        return d

    def mouth_shift(self, side: int) -> np.ndarray:
        """Both lips pulled together toward `side` (ARKit's mouthLeft / mouthRight; FACS has no unit for it)."""
        d = self.zeros()
        self._move(d, self._lip_zone(), (side * 0.3 * self.w, 0.0, 0.0))
        return d

    def au34(self) -> np.ndarray:
        """Puff: both cheeks blown out, between the mouth corners and the cheekbones, along their normals."""
        normals = vertex_normals(self.p, self.model.face.triangles)
        d = self.zeros()
        for side in SIDES.values():
            centre = 0.5 * (self._anchor("cheek", side) + self._anchor("mouth_corner", side))
            centre = centre + np.array([side * 0.12, -0.04, -0.1])  # under the skin, toward the molars
            weight = self.skin * falloff(self.p, centre, 0.5) * self.side_mask(side)
            d += 0.09 * weight[:, None] * normals
        lips = self.lip * self.soft
        self._move(d, lips, 0.02 * self.model.frame["m"])
        return d

    def upper_lip_shrug(self) -> np.ndarray:
        """The upper lip pushed up and out, as the chin raiser (AU17) pushes the lower one: ARKit's
        mouthShrugUpper, where mouthShrugLower is AU17 itself."""
        d = self.zeros()
        self._move(d, self.soft * self.upper * self.mouth**2, (0.0, 0.025, 0.03))
        return d

    def mouth_close(self) -> np.ndarray:
        """Lips closed over an open jaw: the lower lip undoes the jaw drop, so jawOpen + mouthClose at 1 is a
        dropped jaw with sealed lips, as ARKit's mouthClose is meant to be used."""
        lower_lip = self.soft * self.lower * smoothstep(0.6, 1.0, self.mouth)
        return -lower_lip[:, None] * self.au26()


def supplementary_deltas(model: FaceModel) -> dict[str, np.ndarray]:
    """Every supplementary move's per-vertex displacement of `model.face`."""
    return SupplementaryActions(model).all()


def gaze_deltas(model: FaceModel, side: int, direction: str) -> np.ndarray:
    """Displacement of every `eyes` vertex when the eye on `side` looks `direction` ("Up", "Down", "In",
    "Out"; In is toward the nose) by GAZE_DEG; the other eye stays."""
    eyes = model.eyes.positions
    centre = model.anchors[f"eye_center_{'L' if side > 0 else 'R'}"]
    # A turn about +Y moves the front (+Z) toward +X; a turn about -X moves it up.
    axis, sign = {"Up": ((-1.0, 0.0, 0.0), 1), "Down": ((-1.0, 0.0, 0.0), -1),
                  "Out": ((0.0, 1.0, 0.0), side), "In": ((0.0, 1.0, 0.0), -side)}[direction]
    turned = (eyes - centre) @ rotation(np.array(axis), sign * np.radians(GAZE_DEG[direction])).T + centre
    own = np.sign(eyes[:, 0]) == side  # the eyes sit well apart, either side of x = 0
    return np.where(own[:, None], turned - eyes, 0.0)
