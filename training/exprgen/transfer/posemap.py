"""A pose map in Python: the map from the primary's rig to a rig of the user's own that the viewer makes from a
few poses (web/src/rigs/PoseMap.js; docs/character-format.md, "A rig of your own"), for `exprgen transfer
--pose-map` and batch use. Both read the same saved maps and give the same rigs (tests/e2e checks them
against each other).

    pose_map = PoseMap.from_json(json.loads(path.read_text()), primary_entry)
    rig = pose_map.rig_from_primary(primary_rig)   # {parameter: value in [0, 1]}

A rig of the primary is read as a mix of its expressions, the non-negative weights of its strongest key pose
of each class that come nearest to the rig (least squares: scipy's NNLS, where the page runs coordinate
descent to the same minimum); the character's rig is the same mix of the user's poses, clipped to [0, 1].
`moves` (the VRM driver's, exprgen.transfer.avatar_rigs) add atoms of the primary's own moves beside its key
poses, as the page's PoseMap.fit takes them.
"""

from dataclasses import dataclass

import numpy as np

from exprgen_core.errors import UserError

FORMAT = "exprgen-pose-map/1"


@dataclass(frozen=True)
class PoseMap:
    primary: str
    parameters: tuple[str, ...]
    """The user's character's parameter names."""
    poses: dict[str, dict[str, float]]
    """Class to the user's pose of it."""
    controls: tuple[str, ...]
    """The primary's parameter names, in its rig order."""
    atoms: np.ndarray  # (classes + moves, controls) the primary's strongest key pose of each class, its moves
    outputs: np.ndarray  # (classes + moves, parameters) the user's pose of each class (rest where none), moves' rigs

    @classmethod
    def fit(cls, primary: dict, parameters: list[str], poses: dict, moves: dict | None = None) -> "PoseMap":
        """The map of `poses` (class to rig) for a character with `parameters`, reading the rig of the
        primary's manifest entry `primary`; UserError naming what is wrong with a pose.

        `moves`: moves of the primary's beside its expressions (a blink, an open jaw), name to `{"controls":
        the primary's controls at full, "rig": the character's rig for it}`, read in the same mix, so that a
        blink is the character's blink rather than a little sadness (never saved in a map)."""
        classes = list(dict.fromkeys(pose["class"] for pose in primary["keyPoses"]))
        moves = moves or {}
        if not isinstance(poses, dict) or (not poses and not moves):
            raise UserError("pose the character for at least one expression first")
        known = set(parameters)
        for name, rig in poses.items():
            if name not in classes:
                raise UserError(f'"{name}" is not an expression of {primary["name"]}\'s; expressions: '
                                f'{", ".join(classes)}')
            if not isinstance(rig, dict):
                raise UserError(f"the pose for {name} must be an object of parameter name to value")
            for parameter, value in rig.items():
                if parameter not in known:
                    raise UserError(f'the pose for {name} names "{parameter}", which this character does not have; '
                                    f'its parameters: {", ".join(parameters)}')
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
                    raise UserError(f'the pose for {name} gives "{parameter}" {value!r}, not a number in [0, 1]')
        controls = tuple(parameter["name"] for parameter in primary["parameters"])
        strongest = {name: max((pose for pose in primary["keyPoses"] if pose["class"] == name),
                               key=lambda pose: pose["intensity"]) for name in classes}
        atoms = np.array([[strongest[name]["rig"].get(control, 0.0) for control in controls] for name in classes]
                         + [[move["controls"].get(control, 0.0) for control in controls] for move in moves.values()])
        outputs = np.array([[poses.get(name, {}).get(parameter, 0.0) for parameter in parameters]
                            for name in classes]
                           + [[move["rig"].get(parameter, 0.0) for parameter in parameters] for move in moves.values()])
        return cls(primary["name"], tuple(parameters), poses, controls, atoms, outputs)

    @classmethod
    def from_json(cls, saved: object, primary: dict, parameters: list[str] | None = None) -> "PoseMap":
        """A map the viewer saved; with `parameters`, only if it was made for a rig of exactly those."""
        if not isinstance(saved, dict) or saved.get("format") != FORMAT:
            raise UserError(f'this is not a saved pose map (its "format" is not "{FORMAT}")')
        if saved.get("primary") != primary["name"]:
            raise UserError(f'this map reads {saved.get("primary")!r}\'s rig, not {primary["name"]}\'s')
        own = saved.get("parameters")
        if not isinstance(own, list) or not all(isinstance(name, str) for name in own):
            raise UserError('this map has no "parameters" list of the rig\'s parameter names')
        if parameters is not None and set(own) != set(parameters):
            extra, missing = [n for n in own if n not in parameters], [n for n in parameters if n not in own]
            parts = [f"it has {', '.join(extra)}" if extra else "", f"it lacks {', '.join(missing)}" if missing else ""]
            raise UserError(f"this map is for another rig ({'; '.join(part for part in parts if part)})")
        return cls.fit(primary, list(parameters if parameters is not None else own), saved.get("poses"))

    def rig_from_primary(self, rig: dict[str, float]) -> dict[str, float]:
        """The character's rig (every parameter, in [0, 1]) for a rig of the primary (missing controls: 0)."""
        from scipy.optimize import nnls

        x = np.array([rig.get(control, 0.0) for control in self.controls], dtype=np.float64)
        used = np.linalg.norm(self.atoms, axis=1) > 0  # an all-zero key pose (a rest-like class) mixes nothing
        mix = np.zeros(len(self.atoms))
        mix[used] = nnls(self.atoms[used].T, x)[0]
        values = np.clip(mix @ self.outputs, 0.0, 1.0)
        return dict(zip(self.parameters, (float(value) for value in values)))
