"""The ARKit head: Mira's face carrying exactly ARKit's 52 blendshapes, as a user's own head would.

It stands for a file such as a Ready Player Me head, which the app must drive with no set-up, so it carries
no `scene.extras.exprgen`, its morph targets are named in Apple's spelling (the keys of arkit.json, in that
order) and it sits in metres. Each shape is its own action at full strength (FACS units from actions.py,
the moves no rig uses from supplementary.py), so one shape at weight 1 shows the whole unit on its side.
"""

import json

import numpy as np

from exprgen.characters.glb import GlbWriter
from exprgen.characters.meshes import body_meshes, character_materials, face_model, part_mesh
from exprgen.characters.placement import Placement
from exprgen.characters.specs import MIRA, CharacterSpec
from exprgen.characters.supplementary import GAZE_DEG, gaze_deltas, supplementary_deltas
from exprgen_core.paths import ARKIT_SHAPES_PATH

SIDES = {"Left": ("_L", 1), "Right": ("_R", -1)}


def _sided(stem: str, action: str) -> dict[str, dict[str, float]]:
    """`stemLeft` is `action_L`, `stemRight` is `action_R`."""
    return {f"{stem}{side}": {f"{action}{suffix}": 1.0} for side, (suffix, _) in SIDES.items()}


FACE_SHAPES: dict[str, dict[str, float]] = {
    **_sided("browDown", "AU4"),
    "browInnerUp": {"AU1_L": 1.0, "AU1_R": 1.0},
    **_sided("browOuterUp", "AU2"),
    **_sided("eyeBlink", "AU43"),
    **_sided("eyeLookDown", "lidsLookDown"),
    **_sided("eyeLookUp", "lidsLookUp"),
    **_sided("eyeSquint", "AU7"),
    **_sided("eyeWide", "AU5"),
    "cheekPuff": {"AU34": 1.0},
    **_sided("cheekSquint", "AU6"),
    **_sided("noseSneer", "AU9"),
    "jawForward": {"AU29": 1.0},
    **_sided("jaw", "AU30"),
    "jawOpen": {"AU26": 1.0},
    "mouthClose": {"mouthClose": 1.0},
    **_sided("mouthDimple", "AU14"),
    **_sided("mouthFrown", "AU15"),
    "mouthFunnel": {"AU22": 1.0},
    **_sided("mouth", "mouthShift"),
    **_sided("mouthLowerDown", "AU16"),
    **_sided("mouthPress", "AU24"),
    "mouthPucker": {"AU18": 1.0},
    "mouthRollLower": {"AU28_lower": 1.0},
    "mouthRollUpper": {"AU28_upper": 1.0},
    "mouthShrugLower": {"AU17": 1.0},
    "mouthShrugUpper": {"upperLipShrug": 1.0},
    **_sided("mouthSmile", "AU12"),
    **_sided("mouthStretch", "AU20"),
    **_sided("mouthUpperUp", "AU10"),
    "tongueOut": {"AU19": 1.0},
}
"""Each shape's face geometry: action name to weight. eyeLookIn / eyeLookOut leave the face still."""

GAZE_SHAPES: dict[str, tuple[int, str]] = {
    f"eyeLook{direction}{side}": (sign, direction) for direction in GAZE_DEG for side, (_, sign) in SIDES.items()
}
"""The shapes that turn an eyeball (the `eyes` mesh's own targets): name to (side, direction)."""


def arkit_shape_names() -> list[str]:
    """ARKit's 52 names in Apple's spelling and arkit.json's order."""
    return list(json.loads(ARKIT_SHAPES_PATH.read_text())["shapes"])


def build_arkit_head(spec: CharacterSpec = MIRA) -> bytes:
    """The GLB: a `head` mesh with all 52 shapes, an `eyes` mesh with the 8 gaze shapes, the `body`."""
    model, deltas = face_model(spec)
    deltas = {**deltas, **supplementary_deltas(model)}
    names = arkit_shape_names()
    unknown = [n for n in names if n not in FACE_SHAPES and n not in GAZE_SHAPES]
    if unknown:
        raise ValueError(f"arkit_head: no geometry for ARKit shapes {unknown}")
    zero = np.zeros_like(model.face.positions)
    face_targets = np.stack([sum((w * deltas[a] for a, w in FACE_SHAPES.get(n, {}).items()), zero) for n in names])
    gaze = [n for n in names if n in GAZE_SHAPES]
    eye_targets = np.stack([gaze_deltas(model, *GAZE_SHAPES[n]) for n in gaze])

    meshes = [part_mesh("head", model.face, 0, names, face_targets),
              part_mesh("eyes", model.eyes, 1, gaze, eye_targets)] + body_meshes(model)
    writer = GlbWriter()
    for material in character_materials(spec):
        writer.add_material(material)
    placement = Placement()
    for mesh in meshes:
        writer.add_mesh(placement.mesh(mesh))
    return writer.write("arkit-head")
