"""Mira as a VRM avatar, in VRM 1.0 (`VRMC_vrm`) and VRM 0.x (`VRM`): sample files for the app's VRM support.

One description of the avatar (`EXPRESSIONS`, `BONES`, `META`) and two serialisations of it, so the two
files cannot drift apart. The avatar is Mira's head and bust with her controls as morph targets; the
humanoid is plain nodes (no skin: the avatar is for faces, and turning the head bone turns the whole bust).
No `scene.extras.exprgen`: the app must meet it as it meets a user's VRM.
"""

from dataclasses import dataclass

from exprgen.characters.glb import GlbWriter, MeshData
from exprgen.characters.meshes import character_materials
from exprgen.characters.placement import Placement
from exprgen.characters.specs import CharacterSpec

HEAD_CENTRE_M = 0.8
"""Height of the head's centre above the floor, which puts the feet of BONES at the floor."""


@dataclass(frozen=True)
class Expression:
    """One VRM expression: its VRM 1.0 name, its VRM 0.x presetName ("unknown": a custom group, named by
    `name`), and the controls it sets. Overrides say what an active expression does to blinks and visemes
    (VRM 1.0 only; 0.x has no such field)."""

    name: str
    preset_v0: str
    binds: dict[str, float]
    override_blink: str = "none"
    override_mouth: str = "none"


VRM1_PRESETS = ("happy", "angry", "sad", "relaxed", "surprised", "aa", "ih", "ou", "ee", "oh", "blink",
                "blinkLeft", "blinkRight", "lookUp", "lookDown", "lookLeft", "lookRight", "neutral")

EMOTIONS = {"happy": ("joy", "joy"), "angry": ("anger", "angry"), "sad": ("sadness", "sorrow"),
            "surprised": ("surprise", "unknown"), "disgust": ("disgust", "unknown"), "fear": ("fear", "unknown")}
"""Expression name to (the class whose strongest key pose it is, its VRM 0.x presetName). VRM 0.x has no
surprised preset, and neither version has disgust or fear: those are custom expressions."""

OVERRIDES = {
    # Her joy narrows the eyes with the cheeks: a blink on top would shut them past closed.
    "happy": ("block", "blend"),
    "angry": ("blend", "blend"),
    "sad": ("blend", "none"),
    "relaxed": ("blend", "none"),
    # Her surprise drops the jaw nearly all the way: an `aa` on top would dislocate it.
    "surprised": ("blend", "block"),
    "disgust": ("none", "blend"),
    "fear": ("blend", "blend"),
}
"""(overrideBlink, overrideMouth) per emotion. "blend" fades blinks or visemes as the emotion grows, for the
poses that already lower the lids (sadness, anger's glare) or move the jaw, so the two do not add up past
what a face can do; "none" where they combine well. No expression overrides the gaze: no pose moves it."""

MOVES = [
    Expression("neutral", "neutral", {}),
    Expression("blink", "blink", {"eyeClose_L": 1.0, "eyeClose_R": 1.0}),
    Expression("blinkLeft", "blink_l", {"eyeClose_L": 1.0}),
    Expression("blinkRight", "blink_r", {"eyeClose_R": 1.0}),
    # Visemes, from her mouth controls: she has no tongue or lip-shape controls, so each vowel is a jaw
    # opening with the nearest lip shape (spread for i and e, rounded for u and o).
    Expression("aa", "a", {"jawOpen": 1.0}),
    Expression("ih", "i", {"jawOpen": 0.15, "lipStretch_L": 0.7, "lipStretch_R": 0.7}),
    Expression("ou", "u", {"jawOpen": 0.1, "lipPucker": 0.9}),
    Expression("ee", "e", {"jawOpen": 0.4, "lipStretch_L": 0.4, "lipStretch_R": 0.4}),
    Expression("oh", "o", {"jawOpen": 0.55, "lipPucker": 0.5}),
]


def expressions(key_poses: list[dict]) -> list[Expression]:
    """The avatar's expressions: each emotion at its class's strongest key pose (relaxed at joy's mildest),
    then blinks and visemes."""
    by_class: dict[str, list[dict]] = {}
    for pose in key_poses:
        by_class.setdefault(pose["class"], []).append(pose)

    def pose(expression: str, pick) -> dict[str, float]:
        return pick(by_class[expression], key=lambda p: p["intensity"])["rig"]

    emotions = [Expression(name, preset, pose(expression, max), *OVERRIDES[name])
                for name, (expression, preset) in EMOTIONS.items()]
    relaxed = Expression("relaxed", "fun", pose("joy", min), *OVERRIDES["relaxed"])
    return emotions + [relaxed] + MOVES


@dataclass(frozen=True)
class Bone:
    name: str
    parent: str | None
    position: tuple[float, float, float]  # in head units, the head's centre at 0, facing +Z, own left +X


def _limbs() -> list[Bone]:
    """Arms in a T-pose along the shoulders (as both VRM versions want the rest pose) and straight legs."""
    bones = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        bones += [
            Bone(f"{side}UpperArm", "chest", (sign * 1.15, -1.55, -0.15)),
            Bone(f"{side}LowerArm", f"{side}UpperArm", (sign * 2.5, -1.55, -0.15)),
            Bone(f"{side}Hand", f"{side}LowerArm", (sign * 3.7, -1.55, -0.15)),
            Bone(f"{side}UpperLeg", "hips", (sign * 0.55, -3.1, -0.15)),
            Bone(f"{side}LowerLeg", f"{side}UpperLeg", (sign * 0.55, -4.7, -0.1)),
            Bone(f"{side}Foot", f"{side}LowerLeg", (sign * 0.55, -6.3, -0.1)),
        ]
    return bones


BONES = [
    Bone("hips", None, (0.0, -2.9, -0.15)),
    Bone("spine", "hips", (0.0, -2.3, -0.15)),
    Bone("chest", "spine", (0.0, -1.75, -0.15)),
    Bone("neck", "chest", (0.0, -1.2, -0.14)),
    Bone("head", "neck", (0.0, -0.75, -0.14)),  # the top of her neck; holds the meshes
] + _limbs()
"""Every bone VRM 1.0 requires, plus chest and neck, under Mira's bust: a small stylized body of about
four heads, invisible below the shoulders."""

META = {"name": "Mira", "version": "1", "authors": ["ExprGen"], "licence": "MIT",
        "licence_url": "https://opensource.org/license/mit", "vrm_licence_url": "https://vrm.dev/licenses/1.0/"}


@dataclass
class _Layout:
    """Where the written avatar's parts ended up: node indices by bone, the face's node and mesh."""

    bones: dict[str, int]
    face_node: int
    face_mesh: int
    targets: list[str]
    roots: list[int]


def _write_nodes(writer: GlbWriter, meshes: list[MeshData], placement: Placement) -> _Layout:
    """The meshes under the head bone, the bones from the leaves up (a node names its children)."""
    world = {bone.name: placement.point(bone.position) for bone in BONES}
    mesh_nodes = [writer.add_mesh(placement.mesh(mesh, origin=world["head"])) for mesh in meshes]
    face = next(i for i, mesh in enumerate(meshes) if mesh.name == "face")
    nodes: dict[str, int] = {}

    def add(bone: Bone) -> int:
        children = [add(child) for child in BONES if child.parent == bone.name]
        if bone.name == "head":
            children += mesh_nodes
        origin = world[bone.parent] if bone.parent else 0.0
        nodes[bone.name] = writer.add_node(bone.name, world[bone.name] - origin, children)
        return nodes[bone.name]

    roots = [add(bone) for bone in BONES if bone.parent is None]
    return _Layout(nodes, mesh_nodes[face], face, meshes[face].target_names, roots)


def _vrm1(layout: _Layout, key_poses: list[dict]) -> dict:
    def entry(expression: Expression) -> dict:
        binds = [{"node": layout.face_node, "index": layout.targets.index(c), "weight": w}
                 for c, w in expression.binds.items()]
        return {"morphTargetBinds": binds, "isBinary": False, "overrideBlink": expression.override_blink,
                "overrideLookAt": "none", "overrideMouth": expression.override_mouth}

    every = expressions(key_poses)
    meta = {
        "name": META["name"], "version": META["version"], "authors": META["authors"],
        "copyrightInformation": f"Made by ExprGen; {META['licence']} licence",
        "licenseUrl": META["vrm_licence_url"], "otherLicenseUrl": META["licence_url"],
        "avatarPermission": "everyone", "commercialUsage": "corporation", "creditNotation": "unnecessary",
        "allowRedistribution": True, "modification": "allowModificationRedistribution",
        "allowExcessivelyViolentUsage": False, "allowExcessivelySexualUsage": False,
        "allowPoliticalOrReligiousUsage": True, "allowAntisocialOrHateUsage": False,
    }
    return {"VRMC_vrm": {
        "specVersion": "1.0",
        "meta": meta,
        "humanoid": {"humanBones": {name: {"node": node} for name, node in layout.bones.items()}},
        "expressions": {
            "preset": {e.name: entry(e) for e in every if e.name in VRM1_PRESETS},
            "custom": {e.name: entry(e) for e in every if e.name not in VRM1_PRESETS},
        },
    }}


def _vrm0(layout: _Layout, key_poses: list[dict], materials: list[str]) -> dict:
    def group(expression: Expression) -> dict:
        # 0.x weights run to 100, and binds name the mesh rather than its node.
        binds = [{"mesh": layout.face_mesh, "index": layout.targets.index(c), "weight": 100.0 * w}
                 for c, w in expression.binds.items()]
        return {"name": expression.name, "presetName": expression.preset_v0, "binds": binds,
                "materialValues": [], "isBinary": False}

    meta = {
        "title": META["name"], "version": META["version"], "author": ", ".join(META["authors"]),
        "allowedUserName": "Everyone", "violentUssageName": "Disallow", "sexualUssageName": "Disallow",
        "commercialUssageName": "Allow", "licenseName": "Other", "otherLicenseUrl": META["licence_url"],
    }
    return {"VRM": {
        "exporterVersion": "exprgen", "specVersion": "0.0", "meta": meta,
        "humanoid": {"humanBones": [{"bone": name, "node": node, "useDefaultValues": True}
                                    for name, node in layout.bones.items()]},
        "blendShapeMaster": {"blendShapeGroups": [group(e) for e in expressions(key_poses)]},
        # Each material as UniVRM writes a non-MToon one: "render me with the glTF material".
        "materialProperties": [{"name": name, "shader": "VRM_USE_GLTFSHADER", "renderQueue": 2000,
                                "floatProperties": {}, "vectorProperties": {}, "textureProperties": {},
                                "keywordMap": {}, "tagMap": {}} for name in materials],
    }}


def build_vrm(spec: CharacterSpec, meshes: list[MeshData], key_poses: list[dict], version: str) -> bytes:
    """A character's GLB meshes (a `face` with its controls as targets) and key poses (as the manifest has
    them) as a VRM avatar: `version` "1.0" faces +Z, "0.x" faces -Z as 0.x files do."""
    if version not in ("1.0", "0.x"):
        raise ValueError(f"vrm: unknown VRM version {version!r}")
    placement = Placement(offset=(0.0, HEAD_CENTRE_M, 0.0), facing=1 if version == "1.0" else -1)
    writer = GlbWriter()
    materials = character_materials(spec)
    for material in materials:
        writer.add_material(material)
    layout = _write_nodes(writer, meshes, placement)
    extension = (_vrm1(layout, key_poses) if version == "1.0"
                 else _vrm0(layout, key_poses, [m.name for m in materials]))
    return writer.write(spec.name, roots=layout.roots, extensions=extension)
