"""How visible a pose is on a character: the largest distance any vertex of its face mesh moves from the rest
pose, in pixels of a 256 px render through the viewer's camera.

    visibility = PoseVisibility.load(manifest_entry)
    visibility.pixels(rigs)          # (N,) for (N, parameters) rigs in parameter order
    visibility.visible(rigs)         # (N,) bool: at least VISIBLE_PIXELS

Why this measure: it is what a person looking at a render has to go on (a brow, a lip corner, a lid that
moved), it costs no render, and it is the same for every rig convention (any morph target moves vertices).
The largest move, not the mean: a pose is seen by its most moving feature (a lip corner), and the rest of the
face stays still whatever the pose.

Why VISIBLE_PIXELS is 6: looked at side by side with the rest pose in 256 px renders
(`exprgen render --key-poses --size 256`), the expression sheet's faint poses of 2026-12-18, which moved
4.5 to 7 px, were barely told from rest, and its neutral poses (a slight blink, lips barely pressed: 1.1 to
3.3 px) are not expressions; the faint poses of the sheet that replaced them move 6.6 to 16 px and each
reads as its class. A character database labels an expressive rig below the threshold neutral, since that
is what a person sees in it (exprgen.data.characters).
"""

from pathlib import Path

import numpy as np

from exprgen.characters.glb import read_face_mesh
from exprgen.geometry.character import project
from exprgen_core.paths import MODELS_DIR

VISIBILITY_RENDER_SIZE = 256
"""The render side, in pixels, the measure is taken at (the viewer shows a character at about this size)."""
VISIBLE_PIXELS = 6.0
"""The least largest vertex move, in pixels of a VISIBILITY_RENDER_SIZE render, of a pose a person sees."""


class PoseVisibility:
    """One character's face mesh under rigs, measured as a person sees it move."""

    def __init__(self, entry: dict, glb: bytes) -> None:
        """`entry`: the character's models/manifest.json entry; `glb`: its file's bytes."""
        mesh = read_face_mesh(glb)
        self.name = entry["name"]
        self.parameters = [p["name"] for p in entry["parameters"]]
        self.view = entry["view"]
        missing = [name for name in self.parameters if name not in mesh.target_names]
        if missing:
            raise ValueError(f"PoseVisibility: {self.name}'s face mesh has no morph target {', '.join(missing)}")
        order = [mesh.target_names.index(name) for name in self.parameters]
        self.rest = mesh.positions  # (V, 3)
        self.deltas = mesh.targets[order]  # (parameters, V, 3)
        self.rest_pixels = project(self.view, self.rest, VISIBILITY_RENDER_SIZE)  # (V, 2)

    @classmethod
    def load(cls, entry: dict, models_dir: Path = MODELS_DIR) -> "PoseVisibility":
        return cls(entry, (models_dir / entry["file"]).read_bytes())

    def pixels(self, rigs: np.ndarray) -> np.ndarray:
        """(N, parameters) rigs -> (N,) the largest vertex move from rest, in pixels of a 256 px render."""
        rigs = np.atleast_2d(np.asarray(rigs, dtype=np.float64))
        out = np.empty(len(rigs))
        for start in range(0, len(rigs), 64):  # (64, V, 3) at a time: a few MB
            positions = self.rest + np.tensordot(rigs[start:start + 64], self.deltas, axes=1)
            moved = project(self.view, positions, VISIBILITY_RENDER_SIZE) - self.rest_pixels  # (n, V, 2)
            out[start:start + 64] = np.sqrt((moved ** 2).sum(-1)).max(-1)
        return out

    def visible(self, rigs: np.ndarray) -> np.ndarray:
        """(N, parameters) rigs -> (N,) whether a person sees each move from rest."""
        return self.pixels(rigs) >= VISIBLE_PIXELS
