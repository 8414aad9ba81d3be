"""Small mesh toolkit for the character generator: parts, grids, normals, colours.

Everything is plain numpy so that the generator is deterministic: the same code writes the same bytes.
"""

from dataclasses import dataclass, field

import numpy as np


def smoothstep(edge0: float, edge1: float, x: np.ndarray) -> np.ndarray:
    """Hermite step from 0 at edge0 to 1 at edge1 (edges may be given in either order)."""
    t = np.clip((np.asarray(x, dtype=np.float64) - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def srgb(hex_colour: str) -> np.ndarray:
    """'#rrggbb' to a linear RGB triple, which is what glTF's COLOR_0 holds."""
    value = np.array([int(hex_colour[i : i + 2], 16) / 255.0 for i in (1, 3, 5)])
    return np.where(value <= 0.04045, value / 12.92, ((value + 0.055) / 1.055) ** 2.4)


def normalize(vectors: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(vectors, axis=-1, keepdims=True)
    return vectors / np.maximum(length, 1e-12)


def grid_triangles(rows: int, cols: int, wrap: bool) -> np.ndarray:
    """Triangles of a rows x cols vertex grid stored row-major; `wrap` closes each row into a loop.

    Winding is counter-clockwise when rows advance along +v and columns along +u with u x v outward.
    """
    col_count = cols if wrap else cols - 1
    r, c = np.meshgrid(np.arange(rows - 1), np.arange(col_count), indexing="ij")
    r, c = r.ravel(), c.ravel()
    c1 = (c + 1) % cols
    a, b = r * cols + c, r * cols + c1
    d, e = (r + 1) * cols + c, (r + 1) * cols + c1
    return np.concatenate([np.stack([a, b, e], 1), np.stack([a, e, d], 1)])


def fan_triangles(center: int, ring: np.ndarray, reverse: bool = False) -> np.ndarray:
    """Close a vertex loop `ring` with a fan around vertex `center`."""
    nxt = np.roll(ring, -1)
    tris = np.stack([np.full_like(ring, center), ring, nxt], 1)
    return tris[:, [0, 2, 1]] if reverse else tris


def vertex_normals(positions: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals."""
    p0, p1, p2 = (positions[triangles[:, i]] for i in range(3))
    face_normals = np.cross(p1 - p0, p2 - p0)
    normals = np.zeros_like(positions)
    for i in range(3):
        np.add.at(normals, triangles[:, i], face_normals)
    return normalize(normals)


@dataclass
class Part:
    """A piece of mesh with per-vertex colours and labels.

    `labels` maps a label name to a per-vertex array (region codes, parametric coordinates); parts merged
    together keep their labels, with `fill` values where a part lacks one.
    """

    positions: np.ndarray
    triangles: np.ndarray
    colours: np.ndarray
    labels: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def count(self) -> int:
        return len(self.positions)

    def label(self, name: str, value) -> "Part":
        self.labels[name] = np.broadcast_to(np.asarray(value, dtype=np.float64), (self.count,)).copy()
        return self

    def flipped(self) -> "Part":
        """The same part with the opposite winding (normals facing the other way)."""
        return Part(self.positions, self.triangles[:, [0, 2, 1]], self.colours, self.labels)

    def keep_triangles(self, keep: np.ndarray) -> "Part":
        """The part with only the triangles where `keep` is true, and only the vertices they use."""
        triangles = self.triangles[keep]
        used = np.unique(triangles)
        remap = np.full(self.count, -1)
        remap[used] = np.arange(len(used))
        labels = {k: v[used] for k, v in self.labels.items()}
        return Part(self.positions[used], remap[triangles], self.colours[used], labels)

    def mirrored(self) -> "Part":
        """The part reflected through the x = 0 plane, winding fixed so that it still faces outward."""
        positions = self.positions * np.array([-1.0, 1.0, 1.0])
        labels = {k: v.copy() for k, v in self.labels.items()}
        if "side" in labels:
            labels["side"] = -labels["side"]
        return Part(positions, self.triangles[:, [0, 2, 1]].copy(), self.colours.copy(), labels)


LABEL_FILL = {"region": -1.0, "side": 0.0}


def signed_volume(positions: np.ndarray, triangles: np.ndarray) -> float:
    """Volume enclosed by a closed mesh: positive when its triangles wind counter-clockwise outward."""
    p0, p1, p2 = (positions[triangles[:, i]] for i in range(3))
    return float(np.sum(p0 * np.cross(p1, p2)) / 6.0)


def outward(part: Part, center=None) -> Part:
    """The part wound so that its faces look outward: away from its inside if closed (center None), else
    away from `center` (open shells such as lids and iris caps). Front faces are what the renderer keeps
    when it culls back faces, which halves the work of software WebGL."""
    if center is None:
        inside_out = signed_volume(part.positions, part.triangles) < 0.0
    else:
        p0, p1, p2 = (part.positions[part.triangles[:, i]] for i in range(3))
        facing = np.sum(np.cross(p1 - p0, p2 - p0) * ((p0 + p1 + p2) / 3.0 - np.asarray(center)), axis=1)
        inside_out = facing.sum() < 0.0
    return part.flipped() if inside_out else part


def two_sided(part: Part) -> Part:
    """A thin sheet (a fin) as two coincident layers facing opposite ways, so it shows from both sides."""
    return merge([part, part.flipped()])


def merge(parts: list[Part]) -> Part:
    """Concatenate parts into one; labels missing from a part are filled (NaN unless LABEL_FILL says)."""
    names = sorted({name for part in parts for name in part.labels})
    offsets = np.cumsum([0] + [p.count for p in parts])
    labels = {
        name: np.concatenate(
            [p.labels.get(name, np.full(p.count, LABEL_FILL.get(name, np.nan))) for p in parts]
        )
        for name in names
    }
    return Part(
        positions=np.concatenate([p.positions for p in parts]),
        triangles=np.concatenate([p.triangles + off for p, off in zip(parts, offsets)]),
        colours=np.concatenate([p.colours for p in parts]),
        labels=labels,
    )


def uniform_colour(count: int, colour: np.ndarray) -> np.ndarray:
    return np.tile(colour, (count, 1))


def ellipsoid(center, radii, rows: int, cols: int, colour: np.ndarray) -> Part:
    """A closed UV ellipsoid with its poles on the y axis."""
    theta = np.linspace(0.0, np.pi, rows)[1:-1]  # polar angle, poles added separately
    phi = np.linspace(0.0, 2.0 * np.pi, cols, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    unit = np.stack([np.sin(t) * np.sin(p), np.cos(t), np.sin(t) * np.cos(p)], -1).reshape(-1, 3)
    unit = np.concatenate([unit, [[0, 1, 0], [0, -1, 0]]])
    positions = np.asarray(center) + unit * np.asarray(radii)
    body = grid_triangles(rows - 2, cols, wrap=True)[:, [0, 2, 1]]
    top, bottom = len(unit) - 2, len(unit) - 1
    first, last = np.arange(cols), np.arange(cols) + (rows - 3) * cols
    triangles = np.concatenate([body, fan_triangles(top, first), fan_triangles(bottom, last, reverse=True)])
    return outward(Part(positions, triangles, uniform_colour(len(positions), colour)))


def spherical_cap(center, radius: float, axis, half_angle: float, rings: int, cols: int, colour) -> Part:
    """A cap of the sphere (center, radius) around `axis`, out to `half_angle` radians."""
    axis = normalize(np.asarray(axis, dtype=np.float64))
    helper = np.array([0.0, 1.0, 0.0]) if abs(axis[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = normalize(np.cross(helper, axis))
    v = np.cross(axis, u)
    alpha = np.linspace(0.0, half_angle, rings + 1)[1:]
    beta = np.linspace(0.0, 2.0 * np.pi, cols, endpoint=False)
    a, b = np.meshgrid(alpha, beta, indexing="ij")
    dirs = (
        np.cos(a)[..., None] * axis
        + (np.sin(a) * np.cos(b))[..., None] * u
        + (np.sin(a) * np.sin(b))[..., None] * v
    ).reshape(-1, 3)
    positions = np.concatenate([np.asarray(center) + radius * dirs, [np.asarray(center) + radius * axis]])
    apex = len(positions) - 1
    triangles = np.concatenate(
        [grid_triangles(rings, cols, wrap=True), fan_triangles(apex, np.arange(cols), reverse=True)]
    )
    return outward(Part(positions, triangles, uniform_colour(len(positions), colour)), center)


def sweep(path: np.ndarray, frames_up: np.ndarray, half_widths: np.ndarray, half_heights: np.ndarray,
          sides: int, colour) -> Part:
    """A closed tube of elliptical cross-section swept along `path` (K,3), capped at both ends.

    `frames_up` (K,3) gives each cross-section's 'height' direction; widths and heights may taper to 0.
    """
    tangent = np.gradient(path, axis=0)
    tangent = normalize(tangent)
    up = normalize(frames_up - np.sum(frames_up * tangent, -1, keepdims=True) * tangent)
    across = np.cross(tangent, up)
    angle = np.linspace(0.0, 2.0 * np.pi, sides, endpoint=False)
    ring = (
        path[:, None, :]
        + (half_widths[:, None] * np.cos(angle)[None, :])[..., None] * across[:, None, :]
        + (half_heights[:, None] * np.sin(angle)[None, :])[..., None] * up[:, None, :]
    ).reshape(-1, 3)
    k = len(path)
    positions = np.concatenate([ring, [path[0], path[-1]]])
    start, end = len(positions) - 2, len(positions) - 1
    triangles = np.concatenate(
        [
            grid_triangles(k, sides, wrap=True)[:, [0, 2, 1]],
            fan_triangles(start, np.arange(sides), reverse=True),
            fan_triangles(end, np.arange(sides) + (k - 1) * sides),
        ]
    )
    along = np.concatenate([np.repeat(np.linspace(0.0, 1.0, k), sides), [0.0, 1.0]])
    part = outward(Part(positions, triangles, uniform_colour(len(positions), colour)))
    return part.label("along", along)
