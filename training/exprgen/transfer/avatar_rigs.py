"""The drivers of users' avatars in Python, twins of the page's web/src/rigs/ArkitRig.js and VrmRig.js
(docs/character-format.md, "ARKit-named rigs" and "VRM avatars"), so `exprgen evaluate avatars` renders the
avatars at the rigs the page gives them. Both read the one mapping the page reads (core/exprgen_core/arkit.json,
vrm.json); tests/fixtures/avatar-drivers.json holds the page's outputs for fixed rigs, which both sides are
tested against.

    arkit = ArkitRig.bind(parameter_names)
    vrm = VrmRig.bind(expression_names, primary_entry)
    arkit.rig_from_primary(primary_rig), vrm.rig_from_primary(primary_rig)   # {parameter: value in [0, 1]}
"""

import json
from dataclasses import dataclass
from pathlib import Path

from exprgen.transfer.posemap import PoseMap
from exprgen_core.errors import UserError
from exprgen_core.paths import ARKIT_SHAPES_PATH, VRM_EXPRESSIONS_PATH


@dataclass(frozen=True)
class ArkitRig:
    """An avatar's ARKit shapes, each the primary's controls of its action unit, summed and clipped.

    Only Apple's spelling of the names is recognised (the sample head's); the page also takes the other
    spellings files use (ArkitRig.shapeOf), which nothing here meets."""

    shapes: dict[str, dict[str, float]]
    """The avatar's parameter (an ARKit shape) to the primary's controls that drive it, with their weights."""

    @classmethod
    def bind(cls, parameter_names: list[str], mapping_path: Path = ARKIT_SHAPES_PATH) -> "ArkitRig":
        """The avatar's parameters that are ARKit shapes; UserError when none is one the primary drives."""
        mapping = json.loads(mapping_path.read_text())["shapes"]
        shapes = {name: mapping[name]["from"] for name in parameter_names if name in mapping}
        if not any(shapes.values()):
            raise UserError(f"avatar_rigs: none of the avatar's parameters is an ARKit shape that "
                            f"{mapping_path.name} drives (in Apple's spelling, e.g. jawOpen); is it an ARKit head?")
        return cls(shapes)

    def rig_from_primary(self, rig: dict[str, float]) -> dict[str, float]:
        """Every bound shape's weight in [0, 1] for a rig of the primary (missing controls: 0)."""
        return {name: min(1.0, max(0.0, sum(weight * rig.get(control, 0.0) for control, weight in drives.items())))
                for name, drives in self.shapes.items()}


@dataclass(frozen=True)
class VrmRig:
    """A VRM avatar's expressions driven as the page drives them: the primary's rig read as a pose map's mix
    of its strongest key pose of each class plus its own moves (blink, open jaw, pucker), each class's
    weight to the avatar's expression of it."""

    pose_map: PoseMap
    own_moves: tuple[str, ...]
    """The avatar's expressions that follow the primary's own moves."""

    @classmethod
    def bind(cls, expression_names: list[str], primary: dict, mapping_path: Path = VRM_EXPRESSIONS_PATH
             ) -> "VrmRig":
        """The avatar's expressions for the mapping's classes and moves, for the primary's manifest entry;
        UserError when `primary` is not the mapping's or the avatar has none of the expressions it drives."""
        mapping = json.loads(mapping_path.read_text())
        if primary["name"] != mapping["primary"]:
            raise UserError(f"avatar_rigs: {mapping_path.name} reads {mapping['primary']}'s rig, not "
                            f"{primary['name']}'s")
        names = set(expression_names)

        def shown(alternatives: list[dict]) -> dict | None:
            """The first alternative whose expressions the avatar all has."""
            return next((alternative for alternative in alternatives if names.issuperset(alternative)), None)

        poses = {name: pose for name, alternatives in mapping["classes"].items() if (pose := shown(alternatives))}
        own = {name: controls for alternatives in mapping["own moves"] for name, controls in
               (shown(alternatives) or {}).items()}
        if not poses and not own:
            raise UserError(f"avatar_rigs: the avatar has none of the expressions {mapping_path.name} drives "
                            "(happy, angry, sad, surprised, blink, aa, ...); is it a VRM?")
        moves = {name: {"controls": controls, "rig": {name: 1.0}} for name, controls in own.items()}
        return cls(PoseMap.fit(primary, list(expression_names), poses, moves), tuple(own))

    def rig_from_primary(self, rig: dict[str, float]) -> dict[str, float]:
        """Every expression of the avatar to a weight in [0, 1] for a rig of the primary."""
        return self.pose_map.rig_from_primary(rig)
