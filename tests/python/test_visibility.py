"""How visible a pose is (`exprgen.geometry.visibility`): every key pose of an expression is one a person sees,
no neutral one is, and the measure is the largest vertex move in a 256 px render."""

import numpy as np
import pytest

from exprgen.characters.glb import read_face_mesh
from exprgen.geometry.character import project
from exprgen.geometry.visibility import VISIBILITY_RENDER_SIZE, VISIBLE_PIXELS, PoseVisibility
from exprgen_core.manifest import read_manifest
from exprgen_core.paths import MODELS_DIR

ENTRIES = {entry["name"]: entry for entry in read_manifest()["characters"]}


def rig_of(entry: dict, pose: dict) -> np.ndarray:
    return np.array([pose["rig"].get(p["name"], 0.0) for p in entry["parameters"]])


@pytest.mark.parametrize("name", ENTRIES)
def test_every_expressive_key_pose_is_visible_and_no_neutral_one_is(name):
    entry = ENTRIES[name]
    visibility = PoseVisibility.load(entry)
    for pose in entry["keyPoses"]:
        pixels = visibility.pixels(rig_of(entry, pose))[0]
        if pose["class"] == "neutral":
            assert pixels < VISIBLE_PIXELS, (pose["name"], pixels)
        else:
            assert pixels >= VISIBLE_PIXELS, (pose["name"], pixels)


def test_the_measure_is_the_largest_vertex_move_in_pixels_of_a_256px_render():
    entry = ENTRIES["mira"]
    visibility = PoseVisibility.load(entry)
    parameters = [p["name"] for p in entry["parameters"]]
    rig = np.zeros(len(parameters))
    rig[parameters.index("jawOpen")] = 0.5
    mesh = read_face_mesh((MODELS_DIR / entry["file"]).read_bytes())
    moved = mesh.positions + 0.5 * mesh.targets[mesh.target_names.index("jawOpen")]
    by_hand = np.linalg.norm(project(entry["view"], moved, VISIBILITY_RENDER_SIZE)
                             - project(entry["view"], mesh.positions, VISIBILITY_RENDER_SIZE), axis=1).max()
    pixels = visibility.pixels(np.stack([np.zeros(len(parameters)), rig, 2 * rig]))
    assert pixels[0] == 0.0
    assert pixels[1] == pytest.approx(by_hand)
    # Twice the weight moves about twice as far (the camera is far enough for near-linear projection).
    assert pixels[2] == pytest.approx(2 * pixels[1], rel=0.05)
    assert list(visibility.visible(np.stack([np.zeros(len(parameters)), 2 * rig]))) == [False, pixels[2] >= 6]


def test_a_manifest_naming_a_morph_the_mesh_lacks_is_refused():
    entry = ENTRIES["bruno"]
    broken = {**entry, "parameters": [*entry["parameters"], {"name": "wiggleEars"}]}
    with pytest.raises(ValueError, match="PoseVisibility: bruno's face mesh has no morph target wiggleEars"):
        PoseVisibility.load(broken)
