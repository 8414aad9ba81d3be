"""`exprgen evaluate avatars` (exprgen.transfer.avatars): avatar files rendered as the page shows them, cropped by
the face mesh's keypoints on their rest render, read by the SCNN; blind sheets with the key apart."""

import json

import numpy as np
import pytest
from face_photos import needs_data

from exprgen.face.pipeline import FacePipeline, FacePipelineOptions
from exprgen.render.renderer import CharacterRenderer
from exprgen.transfer.avatars import (AVATARS, KEYPOINT_RENDER_SIZE, SHEET_FACES, keypoint_check, rest_keypoints,
                                      sheet_faces)
from exprgen_core import paths
from exprgen_core.cli import main
from exprgen_core.errors import UserError
from exprgen_core.manifest import read_manifest

MANIFEST = read_manifest(paths.MANIFEST_PATH)
MIRA = next(entry for entry in MANIFEST["characters"] if entry["name"] == "mira")
ARKIT_HEAD = paths.AVATARS_DIR / "arkit-head.glb"
VRM = paths.AVATARS_DIR / "mira.vrm"
# Measured at 128 px (2026-12-24): the face mesh's eyes on Mira's rest render sit 0.17 and 0.16 interocular
# distances from her manifest eyes, her nose tip 0.16 and mouth 0.06 away (BlazeFace's own eyes: 0.30, 0.36).
EYE_TOLERANCE, NOSE_MOUTH_TOLERANCE = 0.25, 0.22


@pytest.fixture(scope="module")
def renderer():
    if not (paths.WEB_DIST_DIR / "render.html").is_file():
        pytest.fail("web/dist is missing: run `npm run build` (or `npm test`)")
    with CharacterRenderer() as opened:
        yield opened


def test_an_avatar_file_renders_at_its_own_parameters_in_its_own_view(renderer):
    assert renderer.load_file(ARKIT_HEAD, 64)[:3] == ["browDownLeft", "browDownRight", "browInnerUp"]
    rest, jaw = renderer.render_file_frames(ARKIT_HEAD, [{}, {"jawOpen": 1.0}], 64).astype(int)
    assert rest.std() > 10 and (np.abs(rest - jaw).sum(2) > 12).sum() > 10
    expressions = renderer.load_file(VRM, 64)
    assert {"happy", "angry", "surprised", "disgust", "fear", "blinkLeft", "aa"} <= set(expressions)
    rest, happy = renderer.render_file_frames(VRM, [{}, {"happy": 1.0}], 64).astype(int)
    assert (np.abs(rest - happy).sum(2) > 12).sum() > 10
    # The manifest's characters still render after a file, in the same page.
    assert renderer.render_frames("mira", [{}], 64).std() > 10


def test_a_file_outside_models_or_a_rig_it_lacks_is_refused(renderer, tmp_path):
    with pytest.raises(UserError, match="serves files under .* only"):
        renderer.load_file(tmp_path / "avatar.vrm", 64)
    with pytest.raises(UserError, match="smile"):
        renderer.render_file_frames(VRM, [{"smile": 1.0}], 64)


def test_the_face_mesh_finds_miras_manifest_keypoints_on_her_rest_render(renderer):
    rest = renderer.render_frames("mira", [{}], KEYPOINT_RENDER_SIZE)[0]
    with FacePipeline(FacePipelineOptions(tiles=False, landmarks=True)) as pipeline:
        check = keypoint_check(rest_keypoints(pipeline, rest, "Mira"), MIRA, 128)
        # Finn's wide-set eyes: no face at 128 px, so the keypoints are found on a larger render.
        finn = renderer.render_frames("finn", [{}], KEYPOINT_RENDER_SIZE)[0]
        assert rest_keypoints(pipeline, finn, "Finn").shape == (6, 2)
        with pytest.raises(UserError, match="finds no face in the backdrop's rest render"):
            rest_keypoints(pipeline, np.full_like(rest, 128), "the backdrop")
    right_eye, left_eye, nose, mouth = check["distance_interocular"][:4]
    assert max(right_eye, left_eye) < EYE_TOLERANCE, check
    assert max(nose, mouth) < NOSE_MOUTH_TOLERANCE, check
    # The same kind of points, in the same order: her right eye nearer the image's left edge, the mouth lowest.
    found = np.array(check["found"])
    assert found[0, 0] < found[2, 0] < found[1, 0] and found[3, 1] > found[2, 1] > found[0, 1]


def test_a_sheet_shows_every_class_the_faces_have_as_evenly_as_they_allow():
    hcnn = np.array([0] * 30 + [1] * 2 + [2] * 10)
    chosen = sheet_faces(hcnn, 3, 12, np.random.default_rng(0))
    assert len(set(chosen)) == 12 and np.bincount(hcnn[chosen], minlength=3).tolist()[1:] == [2, 4]
    with pytest.raises(UserError, match="42 test faces are fewer than the 50 a sheet shows"):
        sheet_faces(hcnn, 3, 50, np.random.default_rng(0))


@needs_data
def test_the_command_reads_every_avatar_writes_blind_sheets_and_scores_names(tmp_path):
    assert main(["evaluate", "avatars", "--per-set", "10", "--out", str(tmp_path)]) == 0
    results = json.loads((tmp_path / "results.json").read_text())
    assert results["faces"] == 30 and set(results["avatars"]) == {avatar.key for avatar in AVATARS}
    for key, avatar in results["avatars"].items():
        reading = avatar["readings"]["rest render"]
        assert 0 <= reading["agreement"] <= 1 and np.sum(reading["confusion"]) == 30, key
    assert set(results["avatars"]["mira"]["readings"]) == {"rest render", "manifest"}
    key = json.loads((tmp_path / "key" / "key.json").read_text())
    assert set(key) == {f"faces-{avatar.key}" for avatar in AVATARS}
    # Nothing beside a sheet gives its order away.
    assert (tmp_path / "names-faces-vrm.txt").read_text() == "".join(f"{n} \n" for n in range(1, SHEET_FACES + 1))
    assert "Not named yet." in (tmp_path / "README.md").read_text()

    items = key["faces-vrm"]
    (tmp_path / "names-faces-vrm.txt").write_text("".join(f"{item['number']} {item['hcnn']}\n" for item in items))
    assert main(["evaluate", "avatars", "--score", "--named-by", "the test", "--out", str(tmp_path)]) == 0
    scored = json.loads((tmp_path / "results.json").read_text())
    assert [naming["sheets"]["faces-vrm"]["agree_hcnn"] for naming in scored["scores"]] == [SHEET_FACES]
    assert scored["avatars"] == results["avatars"]  # the evaluation stays beside the scores
    assert "Named by: the test." in (tmp_path / "README.md").read_text()
