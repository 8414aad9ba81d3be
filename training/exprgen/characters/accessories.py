"""Parts beyond the face: hair, ears, neck and shoulders, a fish's fins, a robot's antennas.

Static parts go into the `body` mesh. Fins and antennas move, so they join the `face` mesh and come with
actions of their own (rigid rotations about their base).
"""

import numpy as np

from exprgen.characters.face import HeadShape, Region, direction
from exprgen.characters.geometry import (
    Part,
    ellipsoid,
    normalize,
    smoothstep,
    srgb,
    sweep,
    two_sided,
    uniform_colour,
)


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation matrix about a unit axis."""
    x, y, z = normalize(np.asarray(axis, dtype=np.float64))
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def rotate_about(points: np.ndarray, pivot: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    return (points - pivot) @ rotation(axis, angle).T + pivot


def hair(shape: HeadShape, colour: str, hairline: float, bottom_front: float, bottom_back: float,
         thickness: float, fringe: float = 0.0) -> Part:
    """A hair shell over the head. Where there is no hair the shell dives under the skin, so the hairline
    is a smooth edge rather than a cut."""
    sphere = ellipsoid((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 30, 48, srgb(colour))
    dirs = sphere.positions
    yaw = np.arctan2(dirs[:, 0], dirs[:, 2])
    pitch = np.arcsin(np.clip(dirs[:, 1], -1.0, 1.0))
    line = hairline + 0.18 * (np.abs(yaw) / np.pi) ** 0.6 - fringe * np.exp(-0.5 * ((np.abs(yaw) - 0.28) / 0.2) ** 2)
    face_open = smoothstep(1.25, 1.05, np.abs(yaw)) * smoothstep(line + 0.03, line - 0.03, pitch)
    bottom = bottom_front + (bottom_back - bottom_front) * (np.abs(yaw) / np.pi)
    mask = (1.0 - face_open) * smoothstep(bottom - 0.04, bottom + 0.04, pitch)
    flare = 1.0 + 0.6 * smoothstep(bottom + 0.5, bottom, pitch)
    radius = shape.radius(dirs) * (1.0 + thickness * flare * mask) - 0.1 * (1.0 - mask)
    sphere.positions = dirs * radius[:, None]
    strands = 0.88 + 0.12 * np.sin(yaw * 26.0) ** 2
    sphere.colours = sphere.colours * strands[:, None]
    # Triangles wholly under the skin can never be seen; dropping them spares the renderer the overdraw.
    hidden = np.all(mask[sphere.triangles] < 0.01, axis=1)
    return sphere.keep_triangles(~hidden).label("region", Region.EXTRA)


def ears(shape: HeadShape, colour: str, pitch: float = -0.02) -> list[Part]:
    parts = []
    for side in (1, -1):
        d = direction(side * 1.45, pitch)
        center = shape.point(d) * np.array([0.97, 1.0, 1.0])
        parts.append(ellipsoid(center, (0.07, 0.2, 0.13), 10, 16, srgb(colour)))
    return parts


def bust(neck_colour: str, shirt_colour: str, neck_radius: float, top: float = -0.6) -> list[Part]:
    k = 8
    path = np.stack([np.zeros(k), np.linspace(top, -1.6, k), np.full(k, -0.14)], 1)
    up = np.tile([0.0, 0.0, 1.0], (k, 1))
    neck = sweep(path, up, np.full(k, neck_radius), np.full(k, neck_radius * 0.92), 16, srgb(neck_colour))
    torso = ellipsoid((0.0, -1.95, -0.15), (1.25, 0.55, 0.6), 10, 24, srgb(shirt_colour))
    return [neck, torso]


class Fins:
    """A fish's dorsal and pectoral fins (moving), and its tail (static)."""

    def __init__(self, shape: HeadShape, colour: str):
        self.shape = shape
        self.colour = srgb(colour)

    def _sheet(self, base: np.ndarray, tip_offsets: np.ndarray, rows: int = 8) -> Part:
        """A fin membrane from a base curve (K,3) out to base + tip_offsets, with ribs shaded in."""
        v = np.linspace(0.0, 1.0, rows)
        positions = (base[None, :, :] + v[:, None, None] * tip_offsets[None, :, :]).reshape(-1, 3)
        cols = len(base)
        r, c = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
        a = (r * cols + c).ravel()
        triangles = np.concatenate([np.stack([a, a + 1, a + cols + 1], 1), np.stack([a, a + cols + 1, a + cols], 1)])
        ribs = 0.8 + 0.2 * np.cos(np.linspace(0.0, 9.0 * np.pi, cols)) ** 2
        shade = (ribs[None, :] * (1.0 - 0.25 * v[:, None])).ravel()
        part = Part(positions, triangles, uniform_colour(len(positions), self.colour) * shade[:, None])
        return two_sided(part.label("region", Region.EXTRA).label("fin_v", np.repeat(v, cols)))

    def dorsal(self) -> Part:
        u = np.linspace(0.0, 1.0, 16)
        d = direction(np.zeros_like(u), 1.35 - 0.75 * u)  # along the top, front to back
        d = normalize(d * np.array([1.0, 1.0, 1.0]))
        base = self.shape.point(d) - normalize(d) * 0.03
        height = 0.05 + 0.5 * np.sin(np.pi * u) ** 0.8
        tips = np.stack([np.zeros_like(u), height, -0.25 * height], 1)
        return self._sheet(base, tips).label("fin", 1.0)

    def pectoral(self, side: int) -> Part:
        # The base runs down the flank, so the fin fans out sideways and faces the camera.
        u = np.linspace(0.0, 1.0, 10)
        d = direction(np.full_like(u, side * 1.2), 0.05 - 0.5 * u)
        base = self.shape.point(d) - normalize(d) * 0.03
        reach = 0.45 * np.sin(np.pi * (0.1 + 0.9 * u)) ** 0.7 + 0.12
        tips = np.stack([side * reach, -0.35 * reach - 0.1 * u, -0.3 * reach], 1)
        return self._sheet(base, tips).label("fin", 2.0).label("side", side)

    def tail(self) -> Part:
        u = np.linspace(-1.0, 1.0, 14)
        base = np.stack([np.zeros_like(u), 0.12 * u, np.full_like(u, -self.shape.spec.head_radii[2] + 0.05)], 1)
        spread = 0.7 * np.abs(u) ** 0.7 + 0.2
        tips = np.stack([np.zeros_like(u), 0.9 * u * spread, -0.8 * spread], 1)
        return self._sheet(base, tips)

    @staticmethod
    def action(flare: bool):
        """The fins' own action: `flare` raises the dorsal fin and spreads the pectorals; else droop."""

        def build(model) -> np.ndarray:
            face = model.face
            p = face.positions
            fin = np.nan_to_num(face.labels.get("fin", np.zeros(len(p))))
            v = np.nan_to_num(face.labels.get("fin_v", np.zeros(len(p))))
            delta = np.zeros_like(p)
            dorsal = fin == 1.0
            rise = 0.45 if flare else -0.5
            delta[dorsal] = np.stack([np.zeros(dorsal.sum()), rise * v[dorsal] * 0.5,
                                      (0.18 if flare else -0.3) * v[dorsal]], 1)
            for side in (1, -1):
                pectoral = (fin == 2.0) & (face.labels["side"] == side)
                if not pectoral.any():
                    continue
                pivot = p[pectoral][v[pectoral] == 0].mean(0)
                angle = (0.55 if flare else -0.5) * side
                delta[pectoral] = rotate_about(p[pectoral], pivot, np.array([0.0, 0.0, 1.0]), angle) - p[pectoral]
            return delta

        return build


class Antennas:
    """A robot's two antennas with ball tips; they perk up or droop."""

    def __init__(self, shape: HeadShape, stalk_colour: str, tip_colour: str):
        self.shape = shape
        self.stalk = srgb(stalk_colour)
        self.tip = srgb(tip_colour)
        self.bases: dict[int, np.ndarray] = {}

    def build(self, side: int) -> list[Part]:
        base = self.shape.point(direction(side * 0.55, 1.05)) * 0.98
        self.bases[side] = base
        tip = base + np.array([side * 0.22, 0.62, 0.04])
        k = 8
        path = base + np.linspace(0.0, 1.0, k)[:, None] * (tip - base)
        up = np.tile([0.0, 0.0, 1.0], (k, 1))
        stalk = sweep(path, up, np.full(k, 0.035), np.full(k, 0.035), 10, self.stalk)
        ball = ellipsoid(tip, (0.085, 0.085, 0.085), 10, 16, self.tip)
        parts = []
        for part in (stalk, ball):
            parts.append(part.label("region", Region.EXTRA).label("side", side).label("antenna", 1.0))
        return parts

    def action(self, perk: bool):
        """The antennas' own action: `perk` swings them upright and forward, else they droop outward."""

        def build(model) -> np.ndarray:
            face = model.face
            p = face.positions
            delta = np.zeros_like(p)
            antenna = np.nan_to_num(face.labels.get("antenna", np.zeros(len(p)))) == 1.0
            for side in (1, -1):
                mine = antenna & (face.labels["side"] == side)
                if not mine.any():
                    continue
                pivot = self.bases[side]
                angle = (0.3 if perk else -0.85) * side
                tilt = rotate_about(p[mine], pivot, np.array([0.0, 0.0, 1.0]), angle)
                if perk:
                    tilt = rotate_about(tilt, pivot, np.array([1.0, 0.0, 0.0]), -0.25)
                delta[mine] = tilt - p[mine]
            return delta

        return build
