"""Builds a stylized face from a FaceSpec: head with a real mouth, eyes, lids and brows.

Topology, and why: the head is one grid of rings around the mouth, like the orbicularis oris loops of a
real face. Its innermost ring is the lip line; rings continue inward as the mouth cavity, so opening the jaw
reveals a real interior (cavity, teeth, tongue), not a painted hole. Lids are spherical shells just outside
each eyeball, so closing them slides skin over the eye. Every part carries labels (region, side, ring
coordinates) that the actions in `actions.py` use to deform it.

Coordinates: +Y up, +Z toward the viewer, +X the character's left. The head is about 2 units tall.
"""

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from exprgen.characters.geometry import (
    Part,
    ellipsoid,
    fan_triangles,
    grid_triangles,
    merge,
    normalize,
    outward,
    smoothstep,
    spherical_cap,
    srgb,
    sweep,
    uniform_colour,
)


class Region(IntEnum):
    SKIN = 0
    CAVITY = 1
    TEETH_UPPER = 2
    TEETH_LOWER = 3
    TONGUE = 4
    BROW = 5
    LID_UPPER = 6
    LID_LOWER = 7
    EXTRA = 8


@dataclass(frozen=True)
class Bump:
    """A Gaussian bump on the head's radius, placed by yaw and pitch (radians) from the head centre."""

    yaw: float
    pitch: float
    sigma_yaw: float
    sigma_pitch: float
    height: float
    mirrored: bool = False  # also place one at -yaw


@dataclass(frozen=True)
class Palette:
    skin: str
    lip: str
    cavity: str = "#5a1a1f"
    teeth: str = "#f4f1e8"
    tongue: str = "#c4525a"
    brow: str = "#3b2618"
    lash: str = "#2a1a14"
    sclera: str = "#f7f7f4"
    iris: str = "#4f7fb8"
    pupil: str = "#101014"
    belly: str | None = None  # a lighter underside, blended in below the mouth (fish)


@dataclass(frozen=True)
class FaceSpec:
    """Everything that sets one face apart from another. Angles in radians unless named _deg."""

    palette: Palette
    head_radii: tuple[float, float, float] = (1.0, 1.15, 1.0)
    squareness: float = 2.0  # superquadric exponent: 2 is an ellipsoid, higher is boxier
    jaw_narrowing: float = 0.22  # how much the head narrows below the mouth
    bumps: tuple[Bump, ...] = ()
    # mouth
    mouth_pitch: float = -0.5
    mouth_half_angle: float = 0.36  # angular half-width of the lip line; sets the mouth's width
    lip_height: float = 0.10  # angular height of the lips at their middle
    lip_bulge: float = 0.05
    jaw_angle_deg: float = 22.0
    has_teeth: bool = True
    has_tongue: bool = True
    # eyes
    eye_yaw: float = 0.36
    eye_pitch: float = 0.12
    eye_radius: float = 0.22
    eye_protrusion: float = 0.45  # fraction of the eyeball radius that stands out of the skin
    iris_angle: float = 0.5
    pupil_angle: float = 0.22
    lid_open_deg: float = 22.0  # upper lid edge elevation at rest
    lid_lower_deg: float = -26.0  # lower lid edge elevation at rest
    lid_raise_deg: float = 14.0  # how far AU5 lifts the upper lid
    # brows
    brow_inner: tuple[float, float] = (0.12, 0.40)  # yaw, pitch of the inner end
    brow_outer: tuple[float, float] = (0.62, 0.36)
    brow_arch: float = 0.05
    brow_thickness: float = 0.055
    brow_square: bool = False  # rectangular bars (a robot) instead of rounded strands
    brow_travel: float = 1.0  # scales how far brows move
    # render framing
    view_target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    view_distance: float = 6.3
    view_fov: float = 30.0
    # resolution
    head_rings: int = 32
    head_columns: int = 48  # a multiple of 4: landmarks sit on the columns at 0, 90, 180 and 270 degrees


@dataclass
class LidShell:
    """One eyelid: a spherical shell row grid whose edge elevation the actions move."""

    indices: np.ndarray  # vertex indices in the face part
    center: np.ndarray
    basis: np.ndarray  # rows: right, up, forward
    radius: np.ndarray  # per vertex
    psi: np.ndarray  # per vertex azimuth across the eye
    row: np.ndarray  # per vertex: 0 at the edge, 1 at the fixed far end
    far_deg: np.ndarray  # per vertex elevation of the fixed end
    edge_deg: np.ndarray  # per vertex elevation of the edge at rest

    def positions(self, edge_shift_deg: float) -> np.ndarray:
        """Vertex positions with the lid edge moved by `edge_shift_deg` (positive is up)."""
        edge = self.edge_deg + edge_shift_deg
        elevation = np.radians(edge + (self.far_deg - edge) * self.row)
        local = np.stack(
            [np.cos(elevation) * np.sin(self.psi), np.sin(elevation), np.cos(elevation) * np.cos(self.psi)], -1
        )
        return self.center + self.radius[:, None] * (local @ self.basis)


@dataclass
class FaceModel:
    """A built face: the morphable `face` part, static `eyes` part, and what the actions need."""

    spec: FaceSpec
    face: Part
    eyes: Part
    anchors: dict[str, np.ndarray]
    lids: dict[tuple[str, int], LidShell]  # ("upper" | "lower", side +1 left / -1 right)
    frame: dict[str, np.ndarray]  # mouth frame: "m" outward, "a" right, "b" up along the face
    mouth_half_width: float
    static_parts: list[Part] = field(default_factory=list)


def direction(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Unit vector at yaw (about +Y, 0 facing +Z) and pitch (up from the horizontal)."""
    yaw, pitch = np.asarray(yaw), np.asarray(pitch)
    return np.stack([np.cos(pitch) * np.sin(yaw), np.sin(pitch), np.cos(pitch) * np.cos(yaw)], -1)


class HeadShape:
    """The head's surface as a radius for every direction from its centre."""

    def __init__(self, spec: FaceSpec):
        self.spec = spec

    def radius(self, dirs: np.ndarray) -> np.ndarray:
        spec = self.spec
        ax, ay, az = spec.head_radii
        below = smoothstep(0.05, -0.85, dirs[..., 1])
        ax_eff = ax * (1.0 - spec.jaw_narrowing * below)
        n = spec.squareness
        base = (
            np.abs(dirs[..., 0] / ax_eff) ** n + np.abs(dirs[..., 1] / ay) ** n + np.abs(dirs[..., 2] / az) ** n
        ) ** (-1.0 / n)
        yaw = np.arctan2(dirs[..., 0], dirs[..., 2])
        pitch = np.arcsin(np.clip(dirs[..., 1], -1.0, 1.0))
        for bump in spec.bumps:
            for sign in (1.0, -1.0) if bump.mirrored else (1.0,):
                dy = (yaw - sign * bump.yaw) / bump.sigma_yaw
                dp = (pitch - bump.pitch) / bump.sigma_pitch
                base = base + bump.height * np.exp(-0.5 * (dy * dy + dp * dp))
        return base

    def point(self, dirs: np.ndarray) -> np.ndarray:
        return self.radius(dirs)[..., None] * dirs

    def normal(self, dirs: np.ndarray, eps: float = 1e-3) -> np.ndarray:
        """Surface normal by finite differences over yaw and pitch."""
        yaw = np.arctan2(dirs[..., 0], dirs[..., 2])
        pitch = np.arcsin(np.clip(dirs[..., 1], -1.0, 1.0))
        p_yaw = self.point(direction(yaw + eps, pitch)) - self.point(direction(yaw - eps, pitch))
        p_pitch = self.point(direction(yaw, pitch + eps)) - self.point(direction(yaw, pitch - eps))
        return normalize(np.cross(p_yaw, p_pitch))


class FaceBuilder:
    """Turns a FaceSpec into a FaceModel."""

    CAVITY_DEPTH = np.array([0.04, 0.14, 0.3, 0.5, 0.68])  # along -m, in mouth half-widths
    CAVITY_WIDTH = np.array([0.97, 0.93, 0.85, 0.68, 0.4])
    CAVITY_HEIGHT = np.array([0.05, 0.26, 0.42, 0.42, 0.3])

    def __init__(self, spec: FaceSpec):
        self.spec = spec
        self.shape = HeadShape(spec)
        pitch = spec.mouth_pitch
        self.m = np.array([0.0, np.sin(pitch), np.cos(pitch)])
        self.a = np.array([1.0, 0.0, 0.0])
        self.b = np.cross(self.m, self.a)
        self.colours = {name: srgb(value) for name, value in vars(spec.palette).items() if value}

    def build(self, moving_parts: list[Part] = (), static_parts: list[Part] = ()) -> FaceModel:
        """Build the face; `moving_parts` (fins, antennas) join the morphable face mesh."""
        spec = self.spec
        head = self._head_and_cavity()
        n_cav, cols = len(self.CAVITY_DEPTH), spec.head_columns
        lip_line = head.positions[n_cav * cols : (n_cav + 1) * cols]
        mouth_center = lip_line.mean(0)
        half_width = float(np.max(np.abs(lip_line[:, 0])))
        parts = [head]
        if spec.has_teeth:
            parts += self._teeth(mouth_center, half_width)
        if spec.has_tongue:
            parts.append(self._tongue(mouth_center, half_width))

        eye_parts, lid_parts, eye_centers = [], [], {}
        for side in (1, -1):
            eye, lids, center = self._eye(side)
            eye_parts += eye
            lid_parts += lids
            eye_centers[side] = center
        brows = [self._brow(side) for side in (1, -1)]
        face = merge(parts + lid_parts + brows + list(moving_parts))

        lids = self._locate_lids(face, eye_centers)
        anchors = self._anchors(face, mouth_center, eye_centers)
        return FaceModel(
            spec=spec,
            face=face,
            eyes=merge(eye_parts),
            anchors=anchors,
            lids=lids,
            frame={"m": self.m, "a": self.a, "b": self.b},
            mouth_half_width=half_width,
            static_parts=list(static_parts),
        )

    # --- head -----------------------------------------------------------------------------------------
    def _head_and_cavity(self) -> Part:
        """One grid: cavity rings (deepest first), the lip line, then head rings out to the back pole."""
        spec = self.spec
        cols, rings = spec.head_columns, spec.head_rings
        beta = np.linspace(0.0, 2.0 * np.pi, cols, endpoint=False)
        alpha0 = spec.mouth_half_angle
        alpha1 = alpha0 + 0.75
        t_ring = np.linspace(0.0, 1.0, rings) ** 1.6
        alpha = alpha0 + (np.pi - 0.04 - alpha0) * t_ring
        A, B = np.meshgrid(alpha, beta, indexing="ij")  # [rings, cols]

        # Squash the rings near the mouth vertically so that the innermost one is a closed lip line; the
        # squash fades out quickly so the lips keep their height.
        influence = 1.0 - smoothstep(alpha0, alpha1, A)
        gap = 0.012
        squash = (1.0 - gap / np.sin(alpha0)) * (1.0 - smoothstep(alpha0, alpha0 + 0.4, A))
        u = np.sin(A) * np.cos(B)
        v = np.sin(A) * np.sin(B) * (1.0 - squash)
        dirs = normalize(
            np.cos(A)[..., None] * self.m + u[..., None] * self.a + v[..., None] * self.b
        )
        radius = self.shape.radius(dirs)

        # Lips: a rounded bulge next to the lip line, thickest in the middle, thin at the corners.
        sin_b = np.sin(B)
        lip_extent = spec.lip_height * (0.35 + 0.65 * np.abs(sin_b) ** 0.7) * np.where(sin_b > 1e-9, 0.85, 1.0)
        lip_x = (A - alpha0) / lip_extent
        lip_profile = np.where(lip_x < 1.0, np.sin(np.pi * np.clip(lip_x, 0.0, 1.0)) ** 0.6, 0.0)
        radius = radius + spec.lip_bulge * lip_profile * (0.55 + 0.45 * np.abs(sin_b))
        head_pos = radius[..., None] * dirs

        lip_mix = 1.0 - smoothstep(0.85, 1.15, lip_x)
        skin, lip = self.colours["skin"], self.colours["lip"]
        head_col = np.broadcast_to(skin, head_pos.shape).copy()
        if spec.palette.belly:
            belly = smoothstep(0.0, -0.45, dirs[..., 1])[..., None]
            head_col = head_col + belly * (self.colours["belly"] - skin)
        head_col = head_col + lip_mix[..., None] * (lip - head_col)

        # Cavity rings, behind the lip line (row 0 of the head grid).
        lip_line = head_pos[0]
        center = lip_line.mean(0)
        half_width = float(np.max(np.abs(lip_line[:, 0])))
        cav_pos, cav_col = [], []
        for depth, width, height in zip(self.CAVITY_DEPTH, self.CAVITY_WIDTH, self.CAVITY_HEIGHT):
            ring = (
                center
                - self.m * depth * half_width
                + (lip_line - center) @ np.outer(self.a, self.a) * width
                + np.outer(np.sin(beta) * height * half_width, self.b)
            )
            cav_pos.append(ring)
            inner_lip = 0.5 * (self.colours["lip"] + self.colours["cavity"])  # the wet inner lip, darker
            cav_col.append(uniform_colour(cols, inner_lip if depth < 0.1 else self.colours["cavity"]))
        cav_pos, cav_col = cav_pos[::-1], cav_col[::-1]  # deepest first

        positions = np.concatenate([np.concatenate(cav_pos), head_pos.reshape(-1, 3)])
        colours = np.concatenate([np.concatenate(cav_col), head_col.reshape(-1, 3)])
        n_cav = len(self.CAVITY_DEPTH)
        total_rows = n_cav + rings
        deep_center = center - self.m * (self.CAVITY_DEPTH[-1] + 0.12) * half_width
        back_pole = self.shape.point(-self.m)
        positions = np.concatenate([positions, [deep_center, back_pole]])
        colours = np.concatenate([colours, [self.colours["cavity"], skin]])
        deep, pole = len(positions) - 2, len(positions) - 1
        triangles = np.concatenate(
            [
                grid_triangles(total_rows, cols, wrap=True),
                fan_triangles(deep, np.arange(cols), reverse=True),
                fan_triangles(pole, np.arange(cols) + (total_rows - 1) * cols),
            ]
        )
        part = outward(Part(positions, triangles, colours))
        region = np.concatenate([np.full(n_cav * cols, Region.CAVITY), np.full(rings * cols, Region.SKIN)])
        part.label("region", np.concatenate([region, [Region.CAVITY, Region.SKIN]]))
        part.label("beta", np.concatenate([np.tile(beta, total_rows), [np.nan, np.nan]]))
        mouth = np.concatenate([np.ones(n_cav * cols), influence.ravel(), [1.0, 0.0]])
        part.label("mouth", mouth)  # 1 at the lips and inside, 0 far from the mouth
        lips = np.concatenate([np.zeros(n_cav * cols), lip_mix.ravel(), [0.0, 0.0]])
        part.label("lip", lips)
        part.label("side", np.sign(np.round(positions[:, 0], 6)))
        return part

    def _teeth(self, center: np.ndarray, half_width: float) -> list[Part]:
        parts = []
        for sign, region in ((1.0, Region.TEETH_UPPER), (-1.0, Region.TEETH_LOWER)):
            s = np.linspace(-1.0, 1.0, 17)
            path = (
                center
                + np.outer(s * 0.74 * half_width, self.a)
                - np.outer((0.12 + 0.3 * s**2) * half_width, self.m)
                + self.b * sign * 0.15 * half_width
            )
            up = np.tile(self.b, (len(s), 1))
            teeth = sweep(path, up, np.full(len(s), 0.05 * half_width), np.full(len(s), 0.12 * half_width),
                          6, self.colours["teeth"])
            parts.append(teeth.label("region", region).label("side", np.sign(np.round(teeth.positions[:, 0], 6))))
        return parts

    def _tongue(self, center: np.ndarray, half_width: float) -> Part:
        c = center - self.m * 0.42 * half_width - self.b * 0.2 * half_width
        tongue = ellipsoid(c, (0.55 * half_width, 0.14 * half_width, 0.35 * half_width), 8, 14,
                           self.colours["tongue"])
        return tongue.label("region", Region.TONGUE).label("side", np.sign(np.round(tongue.positions[:, 0], 6)))

    # --- eyes -----------------------------------------------------------------------------------------
    def _eye_frame(self, side: int) -> tuple[np.ndarray, np.ndarray]:
        spec = self.spec
        d = direction(side * spec.eye_yaw, spec.eye_pitch)
        surface = self.shape.point(d)
        center = surface - d * (1.0 - spec.eye_protrusion) * spec.eye_radius
        forward = normalize(0.3 * d + 0.7 * np.array([0.0, 0.0, 1.0]))
        up = normalize(np.array([0.0, 1.0, 0.0]) - forward[1] * forward)
        right = np.cross(up, forward)
        return center, np.stack([right, up, forward])

    def _eye(self, side: int) -> tuple[list[Part], list[Part], np.ndarray]:
        spec = self.spec
        center, basis = self._eye_frame(side)
        camera = np.array(spec.view_target) + np.array([0.0, 0.0, spec.view_distance])
        gaze = normalize(camera - center)
        r = spec.eye_radius
        eye = [
            ellipsoid(center, (r, r, r), 10, 16, self.colours["sclera"]),
            spherical_cap(center, r * 1.006, gaze, spec.iris_angle, 3, 16, self.colours["iris"]),
            spherical_cap(center, r * 1.012, gaze, spec.pupil_angle, 2, 16, self.colours["pupil"]),
        ]
        lids = [
            self._lid(center, basis, side, upper=True),
            self._lid(center, basis, side, upper=False),
        ]
        return eye, lids, center

    LID_COLUMNS = 15  # odd: the middle column is the lid's centre landmark
    LID_ROWS = 7

    def _lid_shell(self, center: np.ndarray, basis: np.ndarray, upper: bool) -> LidShell:
        """A lid shell: rows from the edge (row 0) to a fixed far end, columns across the eye.

        The edge is doubled, an inner row at the eyeball's surface, so the lid reads as having thickness
        and a dark lash line.
        """
        spec = self.spec
        r = spec.eye_radius
        psi = np.radians(np.linspace(-82.0, 82.0, self.LID_COLUMNS))
        curve = (psi / psi.max()) ** 2
        edge = spec.lid_open_deg - 14.0 * curve if upper else spec.lid_lower_deg + 10.0 * curve
        far = np.full(self.LID_COLUMNS, 84.0 if upper else -80.0)
        row = np.concatenate([[0.0], np.linspace(0.0, 1.0, self.LID_ROWS)])
        # The lower lid hugs the eye closer than the upper one, so it does not read as a bag.
        shell_radius = (1.13 if upper else 1.08) * r
        radius = np.concatenate([[1.03 * r], np.full(self.LID_ROWS, shell_radius)])
        R, P = np.meshgrid(row, psi, indexing="ij")  # [rows + 1, columns]
        return LidShell(
            indices=np.arange(R.size),
            center=center,
            basis=basis,
            radius=np.broadcast_to(radius[:, None], R.shape).ravel().copy(),
            psi=P.ravel().copy(),
            row=R.ravel().copy(),
            far_deg=np.broadcast_to(far[None, :], R.shape).ravel().copy(),
            edge_deg=np.broadcast_to(edge[None, :], R.shape).ravel().copy(),
        )

    def _lid(self, center: np.ndarray, basis: np.ndarray, side: int, upper: bool) -> Part:
        shell = self._lid_shell(center, basis, upper)
        lash_rows = 2  # the inner edge row and the outer edge row
        lash = np.arange(len(shell.row)) < lash_rows * self.LID_COLUMNS
        colours = np.where(lash[:, None], self.colours["lash"], self.colours["skin"])
        triangles = grid_triangles(self.LID_ROWS + 1, self.LID_COLUMNS, wrap=False)
        part = outward(Part(shell.positions(0.0), triangles, colours), center)
        part.label("region", Region.LID_UPPER if upper else Region.LID_LOWER).label("side", side)
        return part.label("lid_row", shell.row)

    def _locate_lids(self, face: Part, eye_centers: dict[int, np.ndarray]) -> dict[tuple[str, int], LidShell]:
        """Each lid's shell description, with indices into the merged face part."""
        lids = {}
        for side, center in eye_centers.items():
            _, basis = self._eye_frame(side)
            for name, region, upper in (("upper", Region.LID_UPPER, True), ("lower", Region.LID_LOWER, False)):
                shell = self._lid_shell(center, basis, upper)
                shell.indices = np.nonzero((face.labels["region"] == region) & (face.labels["side"] == side))[0]
                lids[(name, side)] = shell
        return lids

    # --- brows ----------------------------------------------------------------------------------------
    def _brow(self, side: int) -> Part:
        spec = self.spec
        s = np.linspace(0.0, 1.0, 18)
        (yi, pi_), (yo, po) = spec.brow_inner, spec.brow_outer
        yaw = side * (yi + (yo - yi) * s)
        pitch = pi_ + (po - pi_) * s + spec.brow_arch * np.sin(np.pi * s**0.8)
        d = direction(yaw, pitch)
        normal = self.shape.normal(d)
        path = self.shape.point(d) + normal * 0.012
        thickness = spec.brow_thickness * (1.0 - 0.45 * s**1.5) * (1.0 if spec.brow_square else 0.6 + 0.4 * np.sin(np.pi * (0.15 + 0.85 * s)))
        sides = 4 if spec.brow_square else 8
        brow = sweep(path, normal, thickness, np.full(len(s), 0.022), sides, self.colours["brow"])
        return brow.label("region", Region.BROW).label("side", side)

    # --- anchors --------------------------------------------------------------------------------------
    def _anchors(self, face: Part, mouth_center: np.ndarray, eye_centers: dict[int, np.ndarray]) -> dict:
        spec = self.spec
        region = face.labels["region"]
        mouth_line = np.nonzero((region == Region.SKIN) & (face.labels["mouth"] >= 0.999))[0]
        anchors = {"mouth_center": mouth_center}
        for side, name in ((1, "L"), (-1, "R")):
            corner = mouth_line[np.argmax(side * face.positions[mouth_line, 0])]
            anchors[f"mouth_corner_{name}"] = face.positions[corner]
            anchors[f"eye_center_{name}"] = eye_centers[side]
            brow = np.nonzero((region == Region.BROW) & (face.labels["side"] == side))[0]
            along = face.labels["along"][brow]
            anchors[f"brow_inner_{name}"] = face.positions[brow[along <= along.min() + 1e-9]].mean(0)
            anchors[f"brow_outer_{name}"] = face.positions[brow[along >= along.max() - 1e-9]].mean(0)
            cheek = direction(side * (spec.eye_yaw + 0.08), spec.eye_pitch - 0.38)
            anchors[f"cheek_{name}"] = self.shape.point(cheek)
            nose_side = direction(side * 0.1, (spec.eye_pitch + spec.mouth_pitch) * 0.5)
            anchors[f"nose_side_{name}"] = self.shape.point(nose_side)
        chin = normalize(self.m - 0.55 * self.b)
        anchors["chin"] = self.shape.point(chin)
        anchors["nose_tip"] = self.shape.point(direction(0.0, (spec.eye_pitch + spec.mouth_pitch) * 0.45))
        return anchors
