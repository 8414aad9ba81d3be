"""The sample avatars: the ARKit head's 52 shapes and the two VRM files' humanoid and expressions."""

import json

import numpy as np
import pytest

from exprgen.characters.arkit_head import FACE_SHAPES, GAZE_SHAPES, build_arkit_head
from exprgen.characters.build import build_character, write_avatars
from exprgen.characters.glb import MOVE_EPSILON, read_accessor, read_glb
from exprgen.characters.meshes import face_model
from exprgen.characters.placement import METRES_PER_UNIT
from exprgen.characters.specs import MIRA
from exprgen_core.paths import ARKIT_SHAPES_PATH, AVATARS_DIR

MOVED = 1e-6  # metres
ARKIT_NAMES = list(json.loads(ARKIT_SHAPES_PATH.read_text())["shapes"])
REQUIRED_BONES = {"hips", "spine", "head", "leftUpperArm", "leftLowerArm", "leftHand", "rightUpperArm",
                  "rightLowerArm", "rightHand", "leftUpperLeg", "leftLowerLeg", "leftFoot", "rightUpperLeg",
                  "rightLowerLeg", "rightFoot"}
EXPRESSIONS_V1 = {"happy", "angry", "sad", "relaxed", "surprised", "neutral", "blink", "blinkLeft", "blinkRight",
                  "aa", "ih", "ou", "ee", "oh"}
PRESETS_V0 = {"joy", "angry", "sorrow", "fun", "a", "i", "u", "e", "o", "blink", "blink_l", "blink_r", "neutral"}


@pytest.fixture(scope="module")
def mira():
    return build_character(MIRA)


@pytest.fixture(scope="module")
def rebuilt(mira, tmp_path_factory):
    out = tmp_path_factory.mktemp("models")
    write_avatars(out, mira)
    return out / "avatars"


def _meshes(data: bytes) -> tuple[dict, dict[str, dict]]:
    """The document and, per mesh name, its rest positions and targets by name (decoded)."""
    document, blob = read_glb(data)
    meshes = {}
    for mesh in document["meshes"]:
        primitive = mesh["primitives"][0]
        names = mesh.get("extras", {}).get("targetNames", [])
        meshes[mesh["name"]] = {
            "positions": read_accessor(document, blob, primitive["attributes"]["POSITION"]).astype(np.float64),
            "targets": {n: read_accessor(document, blob, t["POSITION"]).astype(np.float64)
                        for n, t in zip(names, primitive.get("targets", []))},
        }
    return document, meshes


@pytest.fixture(scope="module")
def arkit():
    return _meshes((AVATARS_DIR / "arkit-head.glb").read_bytes())


def test_committed_avatars_are_what_the_generator_writes(rebuilt):
    for name in ("arkit-head.glb", "mira.vrm", "mira-vrm0.vrm"):
        committed = (AVATARS_DIR / name).read_bytes()
        stale = f"models/avatars/{name} is stale: run `exprgen characters build`"
        assert (rebuilt / name).read_bytes() == committed, stale
        assert len(committed) < 2 * 1024 * 1024
    assert build_arkit_head() == (AVATARS_DIR / "arkit-head.glb").read_bytes()


def test_arkit_head_has_exactly_arkits_52_shapes_and_no_description(arkit):
    document, meshes = arkit
    assert len(ARKIT_NAMES) == 52
    assert list(meshes["head"]["targets"]) == ARKIT_NAMES
    assert sorted(meshes["eyes"]["targets"]) == sorted(n for n in ARKIT_NAMES if n.startswith("eyeLook"))
    assert "extras" not in document["scenes"][0]
    assert "extensions" not in document


def test_every_arkit_shape_moves_something(arkit):
    _, meshes = arkit
    for name in ARKIT_NAMES:
        moved = max(np.abs(mesh["targets"][name]).max() for mesh in meshes.values() if name in mesh["targets"])
        assert moved > 100 * MOVED, name


def test_sided_arkit_shapes_move_their_own_side(arkit):
    """The face's own left is +X (the ARKit head faces +Z, as the characters do): a Left shape moves that
    side, or toward it."""
    _, meshes = arkit
    for name in ARKIT_NAMES:
        side = 1 if name.endswith("Left") else -1 if name.endswith("Right") else 0
        if not side:
            continue
        for mesh in meshes.values():
            if name not in mesh["targets"]:
                continue
            if name.startswith(("jaw", "mouthLeft", "mouthRight")):
                # Lateral moves carry the jaw or both lips across, toward their side.
                assert side * mesh["targets"][name][:, 0].sum() > 0, name
                continue
            amount = np.linalg.norm(mesh["targets"][name], axis=1)
            own = amount[side * mesh["positions"][:, 0] > 0].sum()
            other = amount[side * mesh["positions"][:, 0] < 0].sum()
            if own + other == 0:
                continue  # the face's part of a gaze shape that leaves the lids be
            assert own > 5 * other, f"{name}: {own} on its side, {other} on the other"


def test_arkit_shapes_are_their_actions_at_full_strength(arkit):
    _, meshes = arkit
    model, deltas = face_model(MIRA)
    checked = 0
    for name, recipe in FACE_SHAPES.items():
        if not set(recipe) <= set(deltas):
            continue  # a supplementary move: no character has it to compare with
        expected = METRES_PER_UNIT * sum(w * deltas[a] for a, w in recipe.items())
        np.testing.assert_allclose(meshes["head"]["targets"][name], expected, atol=MOVE_EPSILON, err_msg=name)
        checked += 1
    assert checked == 26  # every shape that is one of the rigs' own actions
    assert FACE_SHAPES["mouthSmileLeft"] == {"AU12_L": 1.0} and FACE_SHAPES["jawOpen"] == {"AU26": 1.0}
    assert FACE_SHAPES["browInnerUp"] == {"AU1_L": 1.0, "AU1_R": 1.0}


def test_gaze_turns_the_eye_toward_its_direction(arkit):
    _, meshes = arkit
    eyes = meshes["eyes"]
    front = eyes["positions"][:, 2] > np.percentile(eyes["positions"][:, 2], 90)  # the irises
    for name, (side, direction) in GAZE_SHAPES.items():
        delta = eyes["targets"][name][front & (side * eyes["positions"][:, 0] > 0)].mean(0)
        expected = {"Up": (1, 1), "Down": (1, -1), "In": (0, -side), "Out": (0, side)}[direction]
        axis = 0 if expected[0] == 0 else 1
        assert expected[1] * delta[axis] > 0.005, (name, delta)


def _vrm(name: str) -> tuple[dict, dict, dict[str, np.ndarray]]:
    """The document, the VRM extension and each node's world position."""
    document, _ = read_glb((AVATARS_DIR / name).read_bytes())
    world = {}

    def walk(index, origin):
        world[index] = origin + np.array(document["nodes"][index].get("translation", [0.0, 0.0, 0.0]))
        for child in document["nodes"][index].get("children", []):
            walk(child, world[index])

    for root in document["scenes"][0]["nodes"]:
        walk(root, np.zeros(3))
    extension = document["extensions"]["VRMC_vrm" if "VRMC_vrm" in document["extensions"] else "VRM"]
    return document, extension, world


def _parents(document: dict) -> dict[int, int]:
    return {child: i for i, node in enumerate(document["nodes"]) for child in node.get("children", [])}


def _check_skeleton(document, bones: dict[str, int], world, facing: int):
    parents = _parents(document)
    assert REQUIRED_BONES <= set(bones)

    def ancestors(node):
        while node in parents:
            node = parents[node]
            yield node

    assert bones["spine"] in ancestors(bones["head"]) and bones["hips"] in ancestors(bones["leftFoot"])
    assert bones["hips"] in document["scenes"][0]["nodes"]
    face_node = next(i for i, n in enumerate(document["nodes"]) if n.get("mesh") is not None
                     and document["meshes"][n["mesh"]]["name"] == "face")
    assert parents[face_node] == bones["head"]
    # Metres, Y up, the feet on the floor, the left arm on the avatar's own left, facing +Z (1.0) or -Z (0.x).
    assert world[bones["head"]][1] > world[bones["hips"]][1] > world[bones["leftFoot"]][1] >= 0.0
    assert 0.5 < world[bones["head"]][1] < 2.0
    assert facing * world[bones["leftHand"]][0] > 0.3
    document_face = document["meshes"][document["nodes"][face_node]["mesh"]]
    bounds = document["accessors"][document_face["primitives"][0]["attributes"]["POSITION"]]
    front = bounds["max" if facing > 0 else "min"][2] + world[face_node][2]
    assert facing * front > facing * world[bones["head"]][2] + 0.1


def _target_count(document, mesh: int) -> int:
    return len(document["meshes"][mesh]["primitives"][0]["targets"])


def test_vrm1_has_the_humanoid_and_expressions():
    document, vrm, world = _vrm("mira.vrm")
    assert document["extensionsUsed"] == ["VRMC_vrm"] and vrm["specVersion"] == "1.0"
    assert "extras" not in document["scenes"][0]
    meta = vrm["meta"]
    assert meta["name"] == "Mira" and meta["authors"] == ["ExprGen"]
    assert meta["licenseUrl"] == "https://vrm.dev/licenses/1.0/"
    bones = {name: bone["node"] for name, bone in vrm["humanoid"]["humanBones"].items()}
    _check_skeleton(document, bones, world, facing=1)
    expressions = vrm["expressions"]
    assert EXPRESSIONS_V1 <= set(expressions["preset"]) and set(expressions["custom"]) == {"disgust", "fear"}
    assert expressions["preset"]["neutral"]["morphTargetBinds"] == []
    assert expressions["preset"]["happy"]["overrideBlink"] == "block"
    everything = {**expressions["preset"], **expressions["custom"]}
    for name, expression in everything.items():
        if name != "neutral":
            assert expression["morphTargetBinds"], name
        for bind in expression["morphTargetBinds"]:
            mesh = document["nodes"][bind["node"]]["mesh"]
            assert 0 <= bind["index"] < _target_count(document, mesh) and 0 < bind["weight"] <= 1, name
    face = document["meshes"][document["nodes"][everything["blinkLeft"]["morphTargetBinds"][0]["node"]]["mesh"]]
    names = face["extras"]["targetNames"]
    assert [names[b["index"]] for b in everything["blinkLeft"]["morphTargetBinds"]] == ["eyeClose_L"]
    assert [names[b["index"]] for b in everything["aa"]["morphTargetBinds"]] == ["jawOpen"]


def test_vrm1_emotions_are_the_strongest_key_poses(mira):
    _, vrm, _ = _vrm("mira.vrm")
    document, _ = read_glb((AVATARS_DIR / "mira.vrm").read_bytes())
    names = next(m for m in document["meshes"] if m["name"] == "face")["extras"]["targetNames"]
    poses = {p["name"]: p["rig"] for p in mira.description["keyPoses"]}
    expressions = {**vrm["expressions"]["preset"], **vrm["expressions"]["custom"]}
    for name, pose in {"happy": "joy-3", "angry": "anger-3", "sad": "sadness-3", "surprised": "surprise-3",
                       "relaxed": "joy-1", "disgust": "disgust-3", "fear": "fear-3"}.items():
        binds = {names[b["index"]]: b["weight"] for b in expressions[name]["morphTargetBinds"]}
        assert binds == poses[pose], name


def test_vrm0_has_the_humanoid_and_blend_shape_groups():
    document, vrm, world = _vrm("mira-vrm0.vrm")
    assert document["extensionsUsed"] == ["VRM"] and vrm["specVersion"] == "0.0"
    assert "extras" not in document["scenes"][0]
    bones = {bone["bone"]: bone["node"] for bone in vrm["humanoid"]["humanBones"]}
    assert len(bones) == len(vrm["humanoid"]["humanBones"])
    _check_skeleton(document, bones, world, facing=-1)
    groups = vrm["blendShapeMaster"]["blendShapeGroups"]
    presets = [g["presetName"] for g in groups]
    assert PRESETS_V0 <= set(presets) and len(set(presets) - {"unknown"}) == len(presets) - presets.count("unknown")
    assert sorted(g["name"] for g in groups if g["presetName"] == "unknown") == ["disgust", "fear", "surprised"]
    for group in groups:
        for bind in group["binds"]:
            assert 0 <= bind["index"] < _target_count(document, bind["mesh"]) and 0 < bind["weight"] <= 100
    blink_l = next(g for g in groups if g["presetName"] == "blink_l")
    face = document["meshes"][blink_l["binds"][0]["mesh"]]
    assert [face["extras"]["targetNames"][b["index"]] for b in blink_l["binds"]] == ["eyeClose_L"]


def test_vrm_left_is_the_avatars_own_left():
    """blinkLeft closes the eye on the side of the left hand, in both files (0.x is turned to face -Z)."""
    for name, bind_key in (("mira.vrm", "node"), ("mira-vrm0.vrm", "mesh")):
        document, vrm, world = _vrm(name)
        _, meshes = _meshes((AVATARS_DIR / name).read_bytes())
        face = meshes["face"]
        moved = np.linalg.norm(face["targets"]["eyeClose_L"], axis=1) > MOVED
        face_node = next(i for i, n in enumerate(document["nodes"]) if n.get("name") == "face")
        x = face["positions"][moved, 0].mean() + world[face_node][0]
        bones = (vrm["humanoid"]["humanBones"] if bind_key == "node"
                 else {b["bone"]: b for b in vrm["humanoid"]["humanBones"]})
        hand = world[bones["leftHand"]["node"]][0]
        assert np.sign(x) == np.sign(hand) != 0, name
