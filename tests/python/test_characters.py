"""The character generator: committed files, rigs, regions, symmetry, key poses and landmarks."""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from exprgen.characters.build import MAX_GLB_BYTES, build_character, write_characters
from exprgen.characters.face import Region
from exprgen.characters.glb import FLOAT, NOISE_FLOOR, read_accessor, read_face_mesh, read_glb
from exprgen.characters.landmarks import LANDMARKS
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen.characters.specs import CHARACTERS, MIRA
from exprgen_core.paths import MODELS_DIR

NAMES = [spec.name for spec in CHARACTERS]
MOVED = 1e-5


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory):
    """A fresh build into a temporary models/ folder."""
    out = tmp_path_factory.mktemp("models")
    write_characters(out)
    return out


@pytest.fixture(scope="module")
def manifest():
    return json.loads((MODELS_DIR / "manifest.json").read_text())


@pytest.fixture(scope="module", params=NAMES)
def character(request):
    """(spec, built model internals, decoded committed face mesh) for each character."""
    from exprgen.characters.actions import action_deltas
    from exprgen.characters.face import FaceBuilder, HeadShape
    from exprgen.characters.rig import morph_targets

    spec = next(s for s in CHARACTERS if s.name == request.param)
    accessories = spec.accessories(HeadShape(spec.face))
    model = FaceBuilder(spec.face).build(moving_parts=accessories.moving, static_parts=accessories.static)
    targets = morph_targets(list(spec.controls), action_deltas(model, accessories.actions))
    face = read_face_mesh((MODELS_DIR / "characters" / f"{spec.name}.glb").read_bytes())
    return spec, model, targets, face


def test_committed_characters_are_what_the_generator_writes(rebuilt, manifest):
    for name in NAMES:
        committed = (MODELS_DIR / "characters" / f"{name}.glb").read_bytes()
        assert (rebuilt / "characters" / f"{name}.glb").read_bytes() == committed, (
            f"models/characters/{name}.glb is stale: run `exprgen characters build`"
        )
    reference = (rebuilt / "characters" / "README.md").read_text()
    assert reference == (MODELS_DIR / "characters" / "README.md").read_text()
    fresh = json.loads((rebuilt / "manifest.json").read_text())
    assert fresh["characters"] == manifest["characters"]
    assert fresh["classes"] == manifest["classes"] == list(EXPRESSIONS)


def test_no_written_value_is_rounding_noise():
    """Values that cancel to zero are written as +0, not as CPU-dependent noise, so builds on different CPUs
    (AVX2 or AVX512) write the same bytes."""
    for name in NAMES:
        document, blob = read_glb((MODELS_DIR / "characters" / f"{name}.glb").read_bytes())
        for index, accessor in enumerate(document["accessors"]):
            if accessor["componentType"] != FLOAT or "bufferView" not in accessor and "sparse" not in accessor:
                continue
            values = read_accessor(document, blob, index)
            noise = (np.abs(values) < NOISE_FLOOR) & ((values != 0) | np.signbit(values))
            assert not noise.any(), f"{name}.glb accessor {index}: {values[noise][:3]}"


def test_manifest_describes_every_character_file(manifest):
    import hashlib

    entries = {c["name"]: c for c in manifest["characters"]}
    assert sorted(entries) == sorted(NAMES)
    assert [c["role"] for c in manifest["characters"]].count("primary") == 1
    for name, entry in entries.items():
        data = (MODELS_DIR / entry["file"]).read_bytes()
        assert entry["sha256"] == hashlib.sha256(data).hexdigest()
        assert entry["bytes"] == len(data) <= MAX_GLB_BYTES
        document, _ = read_glb(data)
        extras = document["scenes"][0]["extras"]["exprgen"]
        assert {k: v for k, v in entry.items() if k not in ("file", "sha256", "bytes")} == extras


def test_morph_targets_are_named_by_the_rig_parameters(character):
    spec, _, _, face = character
    names = [p.name for p in spec.controls]
    assert face.target_names == names == [p["name"] for p in face.description["parameters"]]
    assert len(set(names)) == len(names)
    for target, name in zip(face.targets, names):
        assert np.abs(target).max() > 0.01, f"{name} moves nothing"
    for parameter in face.description["parameters"]:
        assert parameter["au"] and parameter["description"] and parameter["region"]


def test_primary_rig_is_facs_like_with_left_and_right_apart():
    names = {c.name for c in MIRA.controls}
    assert len(names) >= 20
    for base in ("browInnerUp", "browOuterUp", "browDown", "eyeWide", "eyeClose", "cheekRaise", "noseWrinkle",
                 "upperLipRaise", "lipCornerPull", "lipCornerDepress", "lipStretch"):
        assert {f"{base}_L", f"{base}_R"} <= names
    assert {"lipPucker", "lipPress", "jawOpen"} <= names


def test_secondary_rigs_do_not_map_one_to_one_onto_the_primary():
    primary = {c.actions for c in MIRA.controls}
    primary_names = {c.name for c in MIRA.controls}
    for spec in CHARACTERS[1:]:
        assert len(spec.controls) != len(MIRA.controls)
        for control in spec.controls:
            assert control.name not in primary_names
            assert control.actions not in primary, f"{spec.name}.{control.name} copies a primary control"


def test_each_control_moves_only_its_own_region(character):
    spec, model, targets, _ = character
    p, region = model.face.positions, model.face.labels["region"]
    eye_y = min(model.anchors["eye_center_L"][1], model.anchors["eye_center_R"][1])
    mouth_y = model.anchors["mouth_center"][1]
    lids = np.isin(region, [Region.LID_UPPER, Region.LID_LOWER])
    for control, delta in zip(spec.controls, targets):
        moved = np.linalg.norm(delta, axis=1) > MOVED
        assert moved.any()
        if control.name.endswith("_L"):
            assert not (moved & (p[:, 0] < -0.07)).any(), f"{control.name} moves the right side"
        if control.name.endswith("_R"):
            assert not (moved & (p[:, 0] > 0.07)).any(), f"{control.name} moves the left side"
        if control.region == "brow":
            assert not (moved & (p[:, 1] < eye_y) & ~lids).any(), f"{control.name} moves below the eyes"
        if control.region == "eye":
            assert not (moved & ~lids & (region != Region.SKIN)).any()
            assert not (moved & (p[:, 1] < mouth_y)).any(), f"{control.name} moves the mouth"
        if control.region in ("mouth", "jaw"):
            assert not (moved & (p[:, 1] > eye_y)).any(), f"{control.name} moves above the eyes"
            assert not (moved & (region == Region.BROW)).any()


def test_left_and_right_controls_mirror_each_other(character):
    spec, model, targets, _ = character
    p = model.face.positions
    mirrored = p * np.array([-1.0, 1.0, 1.0])
    distance, partner = cKDTree(p).query(mirrored)
    assert distance.max() < 1e-6, "the face mesh is not symmetric"
    index = {c.name: i for i, c in enumerate(spec.controls)}
    pairs = [(n, n[:-2] + "_R") for n in index if n.endswith("_L")]
    assert pairs or spec.name != "mira"
    flip = np.array([-1.0, 1.0, 1.0])
    for left, right in pairs:
        expected = targets[index[left]] * flip  # the left delta at v, mirrored, is the right delta at mirror(v)
        np.testing.assert_allclose(targets[index[right]][partner], expected, atol=1e-6, err_msg=f"{left}/{right}")


def test_key_poses_cover_every_class_at_three_intensities(character):
    _, _, _, face = character
    names = set(face.target_names)
    poses = face.description["keyPoses"]
    for expression in EXPRESSIONS:
        of_class = [p for p in poses if p["class"] == expression]
        assert len(of_class) >= 3
        assert len({p["intensity"] for p in of_class}) == len(of_class)
    for pose in poses:
        assert set(pose["rig"]) <= names
        assert all(0.0 <= v <= 1.0 for v in pose["rig"].values())
        if pose["class"] != "neutral":
            assert pose["rig"], f"{pose['name']} is empty"


def _features(face, rig):
    """A few geometric features, in units of the distance between the inner eye corners."""
    p = face.posed(rig)
    lm = {name: p[i] for name, i in face.description["landmarks"].items()}
    scale = np.linalg.norm(lm["eyeOuter_L"] - lm["eyeOuter_R"])
    corners = (lm["mouthCorner_L"][1] + lm["mouthCorner_R"][1]) / 2
    return {
        "inner_brow": (lm["browInner_L"][1] + lm["browInner_R"][1]) / 2 / scale,
        "outer_brow": (lm["browOuter_L"][1] + lm["browOuter_R"][1]) / 2 / scale,
        "eye_open": (lm["upperLid_L"][1] - lm["lowerLid_L"][1]) / scale,
        "mouth_open": (lm["upperLipInner"][1] - lm["lowerLipInner"][1]) / scale,
        "mouth_width": (lm["mouthCorner_L"][0] - lm["mouthCorner_R"][0]) / scale,
        "corner_lift": (corners - (lm["upperLipInner"][1] + lm["lowerLipInner"][1]) / 2) / scale,
    }


def test_key_poses_move_the_face_the_way_each_expression_reads(character):
    """The FACS cues of each class, measured on the strongest key pose against the rest pose."""
    _, _, _, face = character
    poses = {p["name"]: p["rig"] for p in face.description["keyPoses"]}
    rest = _features(face, {})
    f = {name: _features(face, rig) for name, rig in poses.items()}
    delta = {name: {k: v - rest[k] for k, v in feats.items()} for name, feats in f.items()}
    assert delta["joy-3"]["corner_lift"] > 0.05
    # Sadness knits the brows a little (AU4 at half): the slanted brow lowerer takes some of the inner rise
    # back (Finn's is the least, 0.044; all of his sadness poses were named right blind, reports/readability).
    assert delta["sadness-3"]["inner_brow"] > 0.04 and delta["sadness-3"]["corner_lift"] < -0.03
    assert delta["surprise-3"]["inner_brow"] > 0.05 and delta["surprise-3"]["outer_brow"] > 0.05
    assert delta["surprise-3"]["mouth_open"] > 0.1 and delta["surprise-3"]["eye_open"] > 0.02
    assert delta["anger-3"]["inner_brow"] < -0.03
    assert delta["fear-3"]["mouth_width"] > delta["surprise-3"]["mouth_width"] + 0.05
    assert delta["fear-3"]["inner_brow"] > 0.03
    # Disgust leaves anger's cues to anger: its brows drop far less (only as the nose wrinkler draws them) and
    # its eyes do not narrow into a glare.
    assert delta["disgust-3"]["inner_brow"] > delta["anger-3"]["inner_brow"] / 3
    assert abs(delta["disgust-3"]["eye_open"]) < 0.01 and delta["anger-3"]["eye_open"] < -0.015
    assert abs(delta["neutral-1"]["mouth_open"]) < 1e-9
    # Intensity is honest: the faint variant moves less than the full one.
    for expression in ("joy", "sadness", "surprise", "anger", "fear", "disgust"):
        size = {i: sum(abs(v) for v in delta[f"{expression}-{i}"].values()) for i in (1, 3)}
        assert size[1] < size[3], expression


def test_lids_close_over_the_eyes_and_the_jaw_opens_onto_an_interior(character):
    spec, model, targets, face = character
    lm = face.description["landmarks"]
    index = {c.name: i for i, c in enumerate(spec.controls)}
    close = next(c.name for c in spec.controls if "AU43" in c.au)
    closed = face.posed({close: 1.0})
    gap = closed[lm["upperLid_L"], 1] - closed[lm["lowerLid_L"], 1]
    rest_gap = face.positions[lm["upperLid_L"], 1] - face.positions[lm["lowerLid_L"], 1]
    assert gap < 0.25 * rest_gap
    eye_center = model.anchors["eye_center_L"]
    assert closed[lm["upperLid_L"], 2] > eye_center[2], "the closed lid is behind the eye"
    jaw = next(c.name for c in spec.controls if c.au.startswith("AU26"))
    opened = face.posed({jaw: 1.0})
    assert opened[lm["upperLipInner"], 1] - opened[lm["lowerLipInner"], 1] > 0.15
    region = model.face.labels["region"]
    assert (region == Region.CAVITY).sum() > 100
    assert np.any(np.linalg.norm(targets[index[jaw]][region == Region.CAVITY], axis=1) > 0.05)
    colours = model.eyes.colours
    assert len(np.unique(np.round(colours, 4), axis=0)) == 3, "eyes need sclera, iris and pupil"


def test_landmarks_are_named_and_where_they_should_be(character):
    _, _, _, face = character
    lm = face.description["landmarks"]
    assert list(lm) == list(LANDMARKS)
    assert len(set(lm.values())) == len(lm)
    p = {name: face.positions[i] for name, i in lm.items()}
    for s, sign in (("L", 1), ("R", -1)):
        assert sign * p[f"browInner_{s}"][0] < sign * p[f"browOuter_{s}"][0]
        assert sign * p[f"eyeInner_{s}"][0] < sign * p[f"eyeOuter_{s}"][0]
        assert p[f"upperLid_{s}"][1] > p[f"lowerLid_{s}"][1]
        assert p[f"browMid_{s}"][1] > p[f"upperLid_{s}"][1]
        assert sign * p[f"mouthCorner_{s}"][0] > 0.1
    assert p["upperLipOuter"][1] > p["upperLipInner"][1] >= p["lowerLipInner"][1] > p["lowerLipOuter"][1]
    assert p["noseTip"][1] > p["upperLipOuter"][1] > p["chin"][1]


def test_build_is_deterministic():
    assert build_character(MIRA).glb == build_character(MIRA).glb


def test_surfaces_face_outward_so_back_faces_can_be_culled(character):
    """The materials are single-sided, so every surface must wind outward or it would vanish."""
    from exprgen.characters.geometry import vertex_normals

    _, model, _, _ = character
    face = model.face
    normals = vertex_normals(face.positions, face.triangles)
    region = face.labels["region"]
    scalp = (region == Region.SKIN) & (face.labels["mouth"] < 0.05)
    assert np.mean(np.sum(normals[scalp] * face.positions[scalp], axis=1) > 0) > 0.99
    for side, name in ((1, "L"), (-1, "R")):
        center = model.anchors[f"eye_center_{name}"]
        for lid in (Region.LID_UPPER, Region.LID_LOWER):
            # The rim (lid_row 0) is the lid's edge, facing along the shell rather than out of it.
            mine = (region == lid) & (face.labels["side"] == side) & (face.labels["lid_row"] > 0)
            assert np.all(np.sum(normals[mine] * (face.positions[mine] - center), axis=1) > 0)
        eye = model.eyes
        eye_normals = vertex_normals(eye.positions, eye.triangles)
        near = np.linalg.norm(eye.positions - center, axis=1) < model.spec.eye_radius * 1.1
        assert np.all(np.sum(eye_normals[near] * (eye.positions[near] - center), axis=1) > 0)
