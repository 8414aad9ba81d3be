"""Where an avatar's meshes sit in the world: metres, +Y up, facing +Z (glTF, VRM 1.0) or -Z (VRM 0.x).

The characters are built in head units (a head about 2 tall, facing +Z, the face's own left at +X). Files
that stand for a user's avatar follow the avatar formats' conventions instead, so the app meets our samples
the way it meets theirs.
"""

from dataclasses import dataclass, replace

import numpy as np

from exprgen.characters.glb import MeshData

METRES_PER_UNIT = 0.12
"""Mira's head is 2.24 units tall, so 0.27 m: a stylized head a little over life size."""


@dataclass(frozen=True)
class Placement:
    """Scale by `scale`, turn half about +Y if `facing` is -1 (what VRM 0.x files do: they face -Z, their
    own left at -X), then move the character's origin to `offset`."""

    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    facing: int = 1
    scale: float = METRES_PER_UNIT

    @property
    def _turn(self) -> np.ndarray:
        return np.array([self.facing, 1.0, self.facing])

    def point(self, point) -> np.ndarray:
        """A point (or [n, 3] points) in head units, in the world."""
        return self.scale * self._turn * np.asarray(point, dtype=np.float64) + np.asarray(self.offset)

    def mesh(self, mesh: MeshData, origin=(0.0, 0.0, 0.0)) -> MeshData:
        """`mesh` in the world, relative to `origin` (the world position of the node that will hold it)."""
        turn = self._turn
        placed = replace(mesh, positions=self.point(mesh.positions) - np.asarray(origin), normals=mesh.normals * turn)
        if mesh.target_names:
            placed.target_positions = self.scale * turn * mesh.target_positions
            placed.target_normals = mesh.target_normals * turn
        return placed
