"""The transfer stages (SCNN, judge, f-CNN, 3D-CNN, C-MLPs): a quick `exprgen train all` that must learn at
every stage, its export, and the `exprgen transfer` and `exprgen perceive` command lines on it."""

import json
import shutil
import subprocess

import numpy as np
import pytest
import torch
from face_photos import needs_data

from exprgen.geometry.character import CharacterGeometry
from exprgen.networks.rigcnn import mirror_permutation
from exprgen_core.paths import MODELS_DIR
from exprgen.checkpoints import load_checkpoint
from exprgen.stages.cmlp import Readings, balanced_draw, pair_images
from exprgen.stages.fcnn import FcnnTrainConfig, Side, triplet_masks
from exprgen.stages.inputs import sure_classes
from exprgen.stages.pipeline import PipelineConfig

# The quick training runs, which these tests share (conftest.py): `npm test` runs them (`pytest -m training`)
# beside every other suite.
pytestmark = pytest.mark.training


@pytest.fixture(scope="module")
def quick_pipeline(tmp_path_factory, exprgen_command, quick_hcnn_run):
    """One `exprgen train all --quick` into a copy of models/, shared by the tests that need it. Its HCNN stage
    is the HCNN tests' quick run (the same recipe), found finished in its runs folder."""
    root = tmp_path_factory.mktemp("pipeline")
    models = root / "models"
    shutil.copytree(MODELS_DIR, models)
    runs = root / "runs"
    (runs / "hcnn").mkdir(parents=True)
    shutil.copy(quick_hcnn_run, runs / "hcnn" / "last.pt")
    # Two threads, as the HCNN's quick run (conftest.py).
    result = subprocess.run([*exprgen_command, "train", "all", "--quick", "--threads", "2", "--runs", str(runs),
                             "--models-dir", str(models)], capture_output=True, text=True, timeout=1500)
    assert result.returncode == 0, result.stderr[-3000:]
    return {"models": models, "runs": runs, "stdout": result.stdout}


def history(pipeline, stage: str) -> list[dict]:
    return load_checkpoint(pipeline["runs"] / stage / "last.pt", stage)["history"]


@needs_data
def test_scnn_learns_the_characters_expressions(quick_pipeline):
    last = history(quick_pipeline, "scnn")[-1]
    # Held-out images of the characters it trained on: well above the 1/7 of chance.
    for name in ("mira", "bruno", "finn"):
        assert last[f"{name}_accuracy"] > 0.5, last
    assert "bolt_accuracy" in last  # the held-out character is measured, not trained on
    checkpoint = load_checkpoint(quick_pipeline["runs"] / "scnn" / "last.pt", "scnn")
    assert checkpoint["characters"] == ["mira", "bruno", "finn"]
    assert checkpoint["variants"] == ["variant00", "variant01", "variant02"]
    judge = history(quick_pipeline, "judge")[-1]
    assert all(judge[f"{name}_accuracy"] > 0.4 for name in ("mira", "bruno", "finn", "bolt")), judge


@needs_data
def test_fcnn_matches_humans_to_their_class_and_near_geometry(quick_pipeline):
    runs = history(quick_pipeline, "fcnn")
    first, last = runs[0], runs[-1]
    # Validation humans: the best match has the HCNN's class far more often than chance and sits in the nearer
    # part of that class's geometry (0.5 is a random image of the class).
    assert last["match_class_agreement"] > 0.6, last
    assert last["match_geometry_percentile"] < 0.45, last
    assert last["loss"] < first["loss"]


@needs_data
def test_rigcnn_and_cmlps_beat_answering_the_mean_rig(quick_pipeline):
    last = history(quick_pipeline, "rigcnn")[-1]
    assert last["validation_mae"] < 0.9 * last["mean_rig_mae"], last
    # Following the measured geometry makes the rigs follow the validation faces' shape more than the class
    # experts alone do.
    assert last["validation_geometry_correlation"] > last["validation_expert_geometry_correlation"] + 0.1, last
    assert last["validation_geometry_correlation"] > 0.4, last
    database = PipelineConfig.quick().database.images_per_character
    per_class = database // 7
    for name in ("bruno", "finn", "bolt"):
        cmlp = history(quick_pipeline, f"cmlp-{name}")[-1]
        assert cmlp["validation_mae"] < 0.8 * cmlp["mean_rig_mae"], (name, cmlp)
        # Each C-MLP learns from the primary's database and from the 3D-CNN's rigs for humans, as many of
        # each class the HCNN gives as the database has of a class.
        humans = cmlp["pairs"] - database
        assert humans % per_class == 0 and humans >= 4 * per_class, (name, cmlp)


@needs_data
def test_a_second_run_loads_every_finished_stage(quick_pipeline, exprgen_command):
    result = subprocess.run([*exprgen_command, "train", "all", "--quick", "--runs", str(quick_pipeline["runs"]),
                             "--models-dir", str(quick_pipeline["models"])], capture_output=True, text=True,
                            timeout=900)
    assert result.returncode == 0, result.stderr[-3000:]
    for stage in ("hcnn", "scnn", "judge", "fcnn", "rigcnn", "cmlp-bruno", "cmlp-finn", "cmlp-bolt"):
        assert f"{stage}: up to date" in result.stderr + result.stdout, stage


@needs_data
def test_export_lists_every_network_with_its_outputs(quick_pipeline):
    manifest = json.loads((quick_pipeline["models"] / "manifest.json").read_text())
    networks = {entry["name"]: entry for entry in manifest["networks"]}
    assert {"hcnn", "transfer", "scnn", "judge", "geometric-baseline"} <= set(networks)
    transfer = networks["transfer"]
    rigs = {o["character"]: o["parameters"] for o in transfer["outputs"] if "character" in o}
    assert set(rigs) == {c["name"] for c in manifest["characters"]}
    for character in manifest["characters"]:
        assert rigs[character["name"]] == [p["name"] for p in character["parameters"]]
    for name in ("transfer", "scnn", "judge"):
        assert (quick_pipeline["models"] / networks[name]["file"]).stat().st_size == networks[name]["bytes"]
    # The browser crops a render for the SCNN from these alone: the crop `exprgen perceive` makes.
    keypoints = networks["scnn"]["restKeypoints"]
    assert set(keypoints) == set(networks["scnn"]["restCrops"])
    for character in manifest["characters"]:
        at_128 = CharacterGeometry.load(character, quick_pipeline["models"]).keypoints(128)
        np.testing.assert_allclose(np.array(keypoints[character["name"]]) * 128, at_128, atol=1e-9)


def test_balanced_draw_takes_each_class_alike_repeating_rare_ones():
    classes = np.array([0] * 50 + [1] * 3 + [4] * 20)
    drawn = balanced_draw(classes, 10, seed=0)
    assert np.bincount(classes[drawn]).tolist() == [10, 10, 0, 0, 10]
    assert len(set(drawn[classes[drawn] == 0])) == 10  # drawn without repeats where the class has enough
    assert set(drawn[classes[drawn] == 1]) == {50, 51, 52}


def test_sure_classes_drop_images_read_as_another_class_unless_their_class_has_no_sure_one():
    labels = np.array([0, 0, 1, 1, 2])
    probabilities = np.array([
        [0.99, 0.01, 0.0],  # sure of its class
        [0.30, 0.70, 0.0],  # a class-0 image read as class 1: not a target for class 0
        [0.00, 0.99, 0.01],
        [0.00, 0.985, 0.015],
        [0.60, 0.00, 0.40],  # class 2's only image, unsure: kept, or class 2 would have no target at all
    ])
    assert sure_classes(labels, probabilities, 0.98).tolist() == [0, -1, 1, 1, 2]
    assert sure_classes(labels, probabilities, 0.99).tolist() == [0, -1, 1, -1, 2]


def test_mirror_permutation_swaps_left_and_right():
    names = ("browDown_L", "browDown_R", "jawOpen", "smile_R", "smile_L")
    assert mirror_permutation(names) == [1, 0, 2, 4, 3]


def test_triplet_masks_pick_the_nearest_of_the_class_and_refuse_far_or_wrong_images():
    humans = Side(torch.zeros(1, 4), torch.tensor([2]), torch.tensor([[0.0, 0.0]]))
    pool = Side(torch.zeros(5, 4), torch.tensor([2, 2, 2, 2, 5]),
                torch.tensor([[0.1, 0.0], [3.0, 0.0], [0.2, 0.0], [5.0, 0.0], [0.0, 0.0]]))
    positive, negative = triplet_masks(humans, pool, FcnnTrainConfig(positives=2, geometry_negative_quantile=0.5))
    assert positive.tolist() == [[True, False, True, False, False]]
    # Far images of the right class and the image of another class (however near) are negatives.
    assert negative.tolist() == [[False, True, False, True, True]]


def test_pairs_prefer_secondary_images_the_scnn_reads_surely():
    def readings(probabilities, geometry):
        probabilities = np.array(probabilities)
        return Readings(np.zeros((len(probabilities), 1)), probabilities, np.array(geometry, dtype=float))

    primary = readings([[0.9, 0.1, 0.0], [0.0, 0.2, 0.8]], [[0.0], [0.0]])
    # Image 0 is the nearest of class 0 but read unsurely, image 1 farther and sure; class 2's only image
    # is unsure, so it is taken all the same; image 3 is of class 1.
    secondary = readings([[0.6, 0.4, 0.0], [0.99, 0.01, 0.0], [0.1, 0.2, 0.7], [0.0, 1.0, 0.0]],
                         [[0.1], [2.0], [0.5], [0.0]])
    assert pair_images(primary, secondary, seen=True, confidence=0.95).tolist() == [1, 2]
    assert pair_images(primary, secondary, seen=True, confidence=0.0).tolist() == [0, 2]


# ---- the command lines, on the quick pipeline's models

def run_cli(exprgen_command, *args, models):
    return subprocess.run([*exprgen_command, *args, "--models-dir", str(models)], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    from face_photos import faces, photo

    folder = tmp_path_factory.mktemp("photos")
    one, two = faces(2)
    photo([(one, 330, 110, 240, 0.0)]).save(folder / "one.jpg")
    photo([(one, 40, 60, 260, 0.0), (two, 420, 200, 140, 0.0)]).save(folder / "two.png")
    photo([]).save(folder / "empty.png")
    one.convert("L").resize((48, 48)).save(folder / "crop.png")
    (folder / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 not a jpeg")
    return folder


@needs_data
@pytest.mark.parametrize("method", ["exprgen", "geometric"])
def test_transfer_prints_every_characters_rig(quick_pipeline, photos, exprgen_command, method):
    result = run_cli(exprgen_command, "transfer", str(photos / "one.jpg"), str(photos / "two.png"), "--json",
                     "--method", method, models=quick_pipeline["models"])
    assert result.returncode == 0, result.stderr
    lines = [json.loads(line) for line in result.stdout.splitlines()]
    manifest = json.loads((quick_pipeline["models"] / "manifest.json").read_text())
    assert [line["file"] for line in lines] == [str(photos / "one.jpg"), str(photos / "two.png")]
    assert lines[0]["face"]["count"] == 1 and lines[1]["face"]["count"] == 2
    # The larger face of two.png is the one pasted at (40, 60), 260 px wide.
    assert abs(lines[1]["face"]["box"][0] - 40) < 30
    for line in lines:
        assert abs(sum(line["expression"].values()) - 1) < 1e-3
        assert set(line["expression"]) == set(manifest["classes"])
        for character in manifest["characters"]:
            rig = line["rigs"][character["name"]]
            assert list(rig) == [p["name"] for p in character["parameters"]]
            assert all(0 <= value <= 1 for value in rig.values())


@needs_data
def test_expressiveness_scales_every_characters_rig_and_is_refused_out_of_range(quick_pipeline, photos,
                                                                                exprgen_command):
    def rigs(expressiveness: str) -> dict:
        result = run_cli(exprgen_command, "transfer", str(photos / "one.jpg"), "--json", "--expressiveness",
                         expressiveness, models=quick_pipeline["models"])
        assert result.returncode == 0, result.stderr
        return json.loads(result.stdout)["rigs"]

    trained, bolder, none = rigs("1"), rigs("1.8"), rigs("0")
    manifest = json.loads((quick_pipeline["models"] / "manifest.json").read_text())
    primary = next(c["name"] for c in manifest["characters"] if c["role"] == "primary")
    # The primary's rig is scaled and clipped; 0 is its rest pose.
    for name, value in trained[primary].items():
        assert abs(bolder[primary][name] - min(1.0, 1.8 * value)) < 1e-3, name
    assert all(value == 0 for value in none[primary].values())
    assert sum(bolder[primary].values()) > sum(trained[primary].values())
    # The secondaries follow the primary through their C-MLPs.
    assert any(bolder[name] != trained[name] for name in trained if name != primary)
    refused = run_cli(exprgen_command, "transfer", str(photos / "one.jpg"), "--expressiveness", "3",
                      models=quick_pipeline["models"])
    assert refused.returncode != 0 and "expressiveness must be from 0 to 2 (1 is the trained strength), not 3" \
        in refused.stderr


@needs_data
def test_transfer_reports_no_face_and_bad_files_and_fails_for_them(quick_pipeline, photos, exprgen_command):
    result = run_cli(exprgen_command, "transfer", str(photos / "empty.png"), str(photos / "broken.jpg"),
                     str(photos / "missing.png"), "--json", models=quick_pipeline["models"])
    assert result.returncode != 0
    empty, broken, missing = [json.loads(line) for line in result.stdout.splitlines()]
    assert empty == {"file": str(photos / "empty.png"), "face": None, "expression": None, "rigs": {}}
    assert "error" in broken and "error" in missing


@needs_data
def test_face_crops_skip_detection(quick_pipeline, photos, exprgen_command):
    result = run_cli(exprgen_command, "transfer", str(photos / "crop.png"), "--face-crop", "--json",
                     models=quick_pipeline["models"])
    assert result.returncode == 0, result.stderr
    line = json.loads(result.stdout)
    assert line["face"]["box"] == [0, 0, 48, 48]
    assert set(line["rigs"]) == {"mira", "bruno", "finn", "bolt"}
    refused = run_cli(exprgen_command, "transfer", str(photos / "one.jpg"), "--face-crop", "--json",
                      models=quick_pipeline["models"])
    assert refused.returncode != 0 and "square" in json.loads(refused.stdout)["error"]


@needs_data
def test_perceive_reads_key_poses_of_a_trained_character(quick_pipeline, exprgen_command, tmp_path):
    from exprgen.render.renderer import CharacterRenderer

    manifest = json.loads((quick_pipeline["models"] / "manifest.json").read_text())
    bruno = next(c for c in manifest["characters"] if c["name"] == "bruno")
    strongest = {}
    for pose in bruno["keyPoses"]:
        if pose["intensity"] > strongest.get(pose["class"], {"intensity": -1})["intensity"]:
            strongest[pose["class"]] = pose
    with CharacterRenderer(models_dir=quick_pipeline["models"]) as renderer:
        pngs = renderer.render("bruno", [pose["rig"] for pose in strongest.values()], size=128)
    files = []
    for (name, _), data in zip(strongest.items(), pngs):
        files.append(tmp_path / f"{name}.png")
        files[-1].write_bytes(data)
    result = run_cli(exprgen_command, "perceive", *map(str, files), "--character", "bruno", "--json",
                     models=quick_pipeline["models"])
    assert result.returncode == 0, result.stderr
    readings = [json.loads(line)["expression"] for line in result.stdout.splitlines()]
    right = sum(max(r, key=r.get) == name for r, name in zip(readings, strongest))
    assert right >= 5, list(zip(strongest, readings))
    not_square = tmp_path / "wide.png"
    from PIL import Image
    Image.new("RGB", (200, 100)).save(not_square)
    refused = run_cli(exprgen_command, "perceive", str(not_square), models=quick_pipeline["models"])
    assert refused.returncode != 0 and "square" in refused.stdout
    unknown = run_cli(exprgen_command, "perceive", str(files[0]), "--character", "nobody",
                      models=quick_pipeline["models"])
    assert unknown.returncode == 2 and "unknown character 'nobody'" in unknown.stderr


def test_transfer_without_exported_networks_names_the_fix(exprgen_command, tmp_path):
    models = tmp_path / "models"
    models.mkdir()
    characters_only = {**json.loads((MODELS_DIR / "manifest.json").read_text()), "networks": []}  # as the build leaves it
    (models / "manifest.json").write_text(json.dumps(characters_only))
    result = run_cli(exprgen_command, "transfer", str(tmp_path / "x.png"), models=models)
    assert result.returncode == 2 and "exprgen train all" in result.stderr
