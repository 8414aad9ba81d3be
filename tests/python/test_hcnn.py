"""The HCNN: data, preprocessing, augmentation, quick training that learns, checkpoints, ONNX export."""

import json
import shutil
import subprocess

import numpy as np
import pytest
import torch
from face_photos import needs_data

from exprgen_core.manifest import expression_classes
from exprgen.data.expressions import CKPLUS_HOLD_OUT_EVERY, ckplus_subject, load_faces
from exprgen_core.errors import UserError
from exprgen.face.align import equalize_histogram
from exprgen.stages.augment import AugmentConfig, augment, augment_with_flips
from exprgen.networks.export import export_checked, export_onnx, publish
from exprgen.stages.fit import EpochPlan, fit_epochs, training_dtype
from exprgen.networks.float16 import with_float16_weights
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.networks.preprocess import equalize, to_tensor
from exprgen.checkpoints import load_checkpoint
from exprgen.stages.hcnn import TrainConfig, model_from_checkpoint, predict, train_hcnn
from exprgen.networks.views import ViewAveraged, zoom_matrix
from exprgen_core.paths import MANIFEST_PATH

# The quick training runs, which these tests share (conftest.py): `npm test` runs them (`pytest -m training`)
# beside every other suite.
pytestmark = pytest.mark.training

# A network small enough for whole training loops in milliseconds; it reads its 16x16 crops as they are.
TINY = HcnnConfig(widths=(4, 8), kernels=(3, 3), depths=(1, 1), image_size=16, hidden=8, read_size=None)


@needs_data
def test_quick_training_learns_above_chance_on_held_out_faces(quick_hcnn_run):
    model, _ = model_from_checkpoint(quick_hcnn_run)
    # PrivateTest images: neither trained on nor used for validation by the quick run.
    held_out = load_faces("fer2013-test-equalized").where_file_contains("PrivateTest_")
    picked = held_out.subset(np.random.default_rng(1).permutation(len(held_out))[:1500])
    logits = predict(model, to_tensor(equalize(picked.images)))
    accuracy = float((logits.argmax(1).numpy() == picked.labels).mean())
    majority = np.bincount(picked.labels).max() / len(picked)  # always answering "joy" gets this (~25%)
    assert accuracy > max(2 / 7, majority + 0.05), f"held-out accuracy {accuracy:.3f}, majority {majority:.3f}"


@needs_data
def test_checkpoint_carries_its_configuration(quick_hcnn_run):
    checkpoint = load_checkpoint(quick_hcnn_run, "hcnn")
    assert HcnnConfig.from_dict(checkpoint["model_config"]) == HcnnConfig()
    assert TrainConfig.from_dict(checkpoint["train_config"]) == TrainConfig.quick()
    assert [e["epoch"] for e in checkpoint["history"]] == list(range(1, TrainConfig.quick().epochs + 1))
    assert checkpoint["command"] == "exprgen train hcnn --quick --threads 1"  # the recipe, without --out


@needs_data
def test_resume_continues_from_the_checkpoint(quick_hcnn_run, tmp_path, exprgen_command):
    before = load_checkpoint(quick_hcnn_run, "hcnn")
    epochs = len(before["history"]) + 1
    result = subprocess.run([*exprgen_command, "train", "hcnn", "--resume", str(quick_hcnn_run),
                             "--epochs", str(epochs),
                             "--out", str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    after = load_checkpoint(tmp_path / "last.pt", "hcnn")
    assert after["history"][:-1] == before["history"]  # the old epochs are kept, one is added
    assert after["history"][-1]["epoch"] == epochs
    assert after["history"][-1]["seconds"] > before["history"][-1]["seconds"]
    assert after["train_config"] == {**before["train_config"], "epochs": epochs}
    assert after["optimizer"]["state"], "the optimizer's momentum went through the checkpoint"
    changed = [k for k, v in after["model"].items() if v.is_floating_point() and not torch.equal(v, before["model"][k])]
    assert changed, "the resumed epoch trained the weights"


@needs_data
def test_resume_of_a_finished_run_asks_for_more_epochs(quick_hcnn_run, exprgen_command):
    result = subprocess.run([*exprgen_command, "train", "hcnn", "--resume", str(quick_hcnn_run)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert f"has already trained {TrainConfig.quick().epochs} epochs; pass --epochs" in result.stderr


def test_resume_refuses_a_file_that_is_no_checkpoint(tmp_path, exprgen_command):
    bogus = tmp_path / "last.pt"
    bogus.write_text("not a checkpoint")
    result = subprocess.run([*exprgen_command, "train", "hcnn", "--resume", str(bogus), "--epochs", "3"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert "is not a readable checkpoint" in result.stderr


def trained_looking_hcnn(config: HcnnConfig = HcnnConfig()) -> Hcnn:
    """Random weights, and batch norm statistics that are not the identity: those of a few batches (their
    cumulative average, so every layer's output is normalized as in a trained network; with the default
    momentum, three batches leave deep stacks' statistics near the identity and the logits nearly the same
    for every image)."""
    torch.manual_seed(0)
    model = Hcnn(config)
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.momentum = None
    with torch.no_grad():
        for _ in range(3):
            model(torch.rand(50, 1, 48, 48))
    return model.eval()


@pytest.mark.parametrize("zooms, mirror", [(None, True), ((1.0,), True), ((1.15,), True), ((1.0, 1.2), True),
                                           ((1.15,), False)])
def test_onnx_export_agrees_with_torch(tmp_path, zooms, mirror):
    import onnxruntime

    model = trained_looking_hcnn()
    onnx_bytes = export_onnx(model, tmp_path / "hcnn.onnx", zooms=zooms, mirror=mirror)
    assert (tmp_path / "hcnn.onnx").read_bytes() == onnx_bytes
    assert len(onnx_bytes) <= 3_000_000  # the browser's budget

    session = onnxruntime.InferenceSession(onnx_bytes, providers=["CPUExecutionProvider"])
    images = torch.rand(7, 1, 48, 48, generator=torch.Generator().manual_seed(5))
    (actual,) = session.run(["logits"], {"input": images.numpy()})
    rounded = with_float16_weights(model)  # what the file stores
    reference = rounded if zooms is None else ViewAveraged(rounded, zooms, mirror=mirror)
    with torch.no_grad():
        expected = reference(images).numpy()
        unrounded = (model if zooms is None else ViewAveraged(model, zooms, mirror=mirror))(images).numpy()
    assert np.abs(actual - expected).max() < 1e-4
    assert 0 < np.abs(actual - unrounded).max() < 2e-2  # float16 weights move the logits a little
    (of_mirrors,) = session.run(["logits"], {"input": images.flip(-1).numpy()})
    # Averaging over the mirror images makes a face and its mirror agree.
    assert np.allclose(of_mirrors, actual, atol=1e-5) == (zooms is not None and mirror)


def test_float16_storage_halves_the_file_and_keeps_float32_arithmetic(tmp_path):
    import onnx
    from onnx import numpy_helper

    model = trained_looking_hcnn()
    stored = onnx.load_from_string(export_onnx(model, tmp_path / "half.onnx"))
    full = export_checked(ViewAveraged(model), tmp_path / "full.onnx", (1, 48, 48), ["logits"],
                          float16_weights=False)
    assert len(stored.SerializeToString()) < 0.55 * len(full)
    halves = [i for i in stored.graph.initializer if i.data_type == onnx.TensorProto.FLOAT16]
    weights = sum(p.numel() for p in model.parameters())
    assert sum(numpy_helper.to_array(i).size for i in halves) > 0.99 * weights
    casts = [n for n in stored.graph.node if n.op_type == "Cast"]
    assert len(casts) == len(halves)
    # Inputs and outputs stay float32: clients see the same tensors.
    assert {v.type.tensor_type.elem_type for v in [*stored.graph.input, *stored.graph.output]} == {
        onnx.TensorProto.FLOAT}


def test_float16_weights_fold_batch_norm_and_keep_the_function():
    model = trained_looking_hcnn()
    rounded = with_float16_weights(model)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in rounded.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())  # the original is left alone
    for module in rounded.modules():
        if isinstance(module, (torch.nn.Conv2d, torch.nn.Linear)):
            assert torch.equal(module.weight, module.weight.half().float())
    images = torch.rand(5, 1, 48, 48, generator=torch.Generator().manual_seed(1))
    with torch.no_grad():
        assert torch.allclose(rounded(images), model(images), atol=2e-2)
        assert torch.equal(rounded(images).argmax(1), model(images).argmax(1))


@pytest.mark.parametrize("zoom", [1.0, 1.1, 1.15, 1.3])
def test_zoom_matrix_resamples_as_grid_sample_does(zoom):
    images = torch.rand(3, 2, 48, 48, generator=torch.Generator().manual_seed(2))
    theta = torch.tensor([[1 / zoom, 0, 0], [0, 1 / zoom, 0]]).expand(3, 2, 3)
    grid = torch.nn.functional.affine_grid(theta, list(images.shape), align_corners=False)
    expected = torch.nn.functional.grid_sample(images, grid, mode="bilinear", padding_mode="border",
                                               align_corners=False)
    matrix = zoom_matrix(48, zoom)
    assert torch.allclose(matrix @ images @ matrix.T, expected, atol=1e-5)
    with pytest.raises(ValueError, match="at least 1"):
        zoom_matrix(48, 0.9)


@pytest.mark.parametrize("out_size", [32, 40, 56])
def test_zoom_matrix_to_another_side_resizes_as_interpolate_does(out_size):
    images = torch.rand(3, 2, 48, 48, generator=torch.Generator().manual_seed(2))
    expected = torch.nn.functional.interpolate(images, size=(out_size, out_size), mode="bilinear",
                                               align_corners=False)
    matrix = zoom_matrix(48, 1.0, out_size)
    assert matrix.shape == (out_size, 48)
    assert torch.allclose(matrix @ images @ matrix.T, expected, atol=1e-5)


def test_a_network_that_reads_smaller_resizes_its_crops_inside_every_graph(tmp_path):
    import onnxruntime

    model = trained_looking_hcnn(HcnnConfig(read_size=36))
    plain = Hcnn(HcnnConfig(read_size=None)).eval()
    plain.load_state_dict(model.state_dict())  # the resize is no weight: the same checkpoint reads either way
    images = torch.rand(3, 1, 48, 48, generator=torch.Generator().manual_seed(4))
    resized = torch.nn.functional.interpolate(images, size=(36, 36), mode="bilinear", align_corners=False)
    with torch.no_grad():
        read_resized = (model(images) - plain(resized)).abs().max()
        assert read_resized < 1e-5
        assert (model(images) - plain(images)).abs().max() > 100 * read_resized  # it does not read 48x48
        assert torch.equal(model(resized), plain(resized))  # training's crops come at their side already
    assert model.multiply_adds() == plain.multiply_adds(36)  # what a face costs

    session = onnxruntime.InferenceSession(export_onnx(model, tmp_path / "hcnn.onnx"),
                                           providers=["CPUExecutionProvider"])
    assert session.get_inputs()[0].shape[2:] == [48, 48]  # clients keep handing over the pipeline's crops
    (actual,) = session.run(["logits"], {"input": images.numpy()})
    with torch.no_grad():
        expected = ViewAveraged(with_float16_weights(model))(images).numpy()
    assert np.abs(actual - expected).max() < 1e-4


def test_view_averaging_means_each_zoom_and_its_mirror_or_the_zooms_alone():
    model = trained_looking_hcnn()
    images = torch.rand(4, 1, 48, 48, generator=torch.Generator().manual_seed(3))
    zoom = zoom_matrix(48, 1.2)
    with torch.no_grad():
        views = [images, images.flip(-1), zoom @ images @ zoom.T, (zoom @ images @ zoom.T).flip(-1)]
        expected = torch.stack([model(v) for v in views]).mean(0)
        assert torch.allclose(ViewAveraged(model, (1.0, 1.2))(images), expected, atol=1e-5)
        assert torch.allclose(ViewAveraged(model)(images), (model(images) + model(images.flip(-1))) / 2, atol=1e-6)
        alone = ViewAveraged(model, (1.0, 1.2), mirror=False)
        assert torch.allclose(alone(images), (model(views[0]) + model(views[2])) / 2, atol=1e-5)
        # A permutation reorders mirrors only: without them the outputs stay in order.
        assert torch.equal(ViewAveraged(model, (1.2,), [6, 5, 4, 3, 2, 1, 0], mirror=False)(images), model(views[2]))
    with pytest.raises(ValueError, match="at least one zoom"):
        ViewAveraged(model, ())


@needs_data
def test_publish_records_the_network_and_keeps_the_rest_of_the_manifest(quick_hcnn_run, tmp_path):
    shutil.copy(MANIFEST_PATH, tmp_path / "manifest.json")
    original = json.loads(MANIFEST_PATH.read_text())
    model, checkpoint = model_from_checkpoint(quick_hcnn_run)
    path, entry = publish(model, checkpoint, tmp_path)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    def besides_networks(values: dict) -> dict:
        return {key: value for key, value in values.items() if key != "networks"}

    assert besides_networks(manifest) == besides_networks(original)
    others = [n for n in original.get("networks", []) if n["name"] != "hcnn"]
    assert [n for n in manifest["networks"] if n["name"] != "hcnn"] == others
    (recorded,) = [n for n in manifest["networks"] if n["name"] == "hcnn"]
    assert recorded == entry
    assert recorded["bytes"] == path.stat().st_size
    assert recorded["classes"] == list(expression_classes())
    assert recorded["training"]["epochs"] == TrainConfig.quick().epochs
    assert recorded["inputs"][0]["shape"] == ["batch", 1, 48, 48]


def test_preprocessing_equalizes_each_face_on_its_own_and_scales_to_unit_range():
    rng = np.random.default_rng(3)
    dim = (rng.beta(2, 5, size=(48, 48)) * 60).astype(np.uint8)
    bright = (rng.beta(5, 2, size=(48, 48)) * 60 + 190).astype(np.uint8)
    equalized = equalize(np.stack([dim, bright]))
    # The face pipeline's equalization (tested against Pillow in test_face.py), image by image, not batch-wide.
    assert np.array_equal(equalized, np.stack([equalize_histogram(dim), equalize_histogram(bright)]))
    assert [int(np.ptp(image)) for image in equalized] == [255, 255]
    tensor = to_tensor(equalized)
    assert tensor.shape == (2, 1, 48, 48) and tensor.dtype == torch.float32
    assert float(tensor.min()) == 0.0 and float(tensor.max()) == 1.0
    with pytest.raises(ValueError, match="uint8"):
        equalize(np.zeros((1, 48, 48), dtype=np.float32))


def test_augment_without_randomness_is_the_identity_and_flips_mirror():
    images = torch.rand(3, 1, 48, 48)
    generator = torch.Generator().manual_seed(0)
    still = AugmentConfig(flip=False, max_rotation=0.0, max_zoom=1.0, max_shift=0.0)
    assert torch.allclose(augment(images, still, generator), images, atol=1e-5)
    flipped = [augment(images, AugmentConfig(max_rotation=0.0, max_zoom=1.0, max_shift=0.0), generator)
               for _ in range(8)]
    mirrored = images.flip(-1)
    assert all(torch.allclose(f[i], images[i], atol=1e-5) or torch.allclose(f[i], mirrored[i], atol=1e-5)
               for f in flipped for i in range(3))
    assert any(torch.allclose(f[0], mirrored[0], atol=1e-5) for f in flipped)
    varied = augment(images, AugmentConfig(), generator)
    assert varied.shape == images.shape and not torch.allclose(varied, images, atol=1e-2)


def test_augment_to_a_smaller_size_scales_the_same_crop():
    """Progressive resizing's small epochs: the crop a full-size epoch would see, in fewer pixels."""
    resize = torch.nn.functional.interpolate
    images = resize(torch.rand(3, 1, 6, 6), size=(48, 48), mode="bilinear", align_corners=False)  # smooth faces
    still = AugmentConfig(flip=False, max_rotation=0.0, max_zoom=1.0, max_shift=0.0)
    small, _ = augment_with_flips(images, still, torch.Generator().manual_seed(0), size=32)
    assert small.shape == (3, 1, 32, 32)
    assert torch.allclose(small, resize(images, size=(32, 32), mode="bilinear", align_corners=False), atol=1e-5)

    def crop(seed: int, size: int | None) -> torch.Tensor:
        return augment_with_flips(images, AugmentConfig(), torch.Generator().manual_seed(seed), size)[0]

    full_scaled = resize(crop(1, None), size=(32, 32), mode="bilinear", align_corners=False)
    same = (crop(1, 32) - full_scaled).abs().mean()
    other = (crop(2, 32) - full_scaled).abs().mean()
    assert same < 0.01 < other  # the same random crop (resampled once instead of twice), not another one


def test_progressive_resizing_trains_the_first_epochs_small():
    model = Hcnn(TINY)
    sizes = []
    model.stages.register_forward_pre_hook(lambda module, inputs: sizes.append(inputs[0].shape[-1]))
    plan = EpochPlan(3, 10, 0, False, AugmentConfig(), lambda epoch: 0.01, small_size=8, small_epochs=2)
    images, labels = torch.rand(20, 1, 16, 16), torch.randint(0, 7, (20,))
    fit_epochs(model, torch.optim.SGD(model.parameters(), lr=0.01), plan, images, labels,
               lambda logits, y: (torch.nn.functional.cross_entropy(logits, y), 0.0), dict, [], lambda history: None)
    assert sizes == [8, 8, 8, 8, 16, 16]  # two steps an epoch


def test_features_and_head_compose_to_the_forward_pass():
    model = Hcnn(HcnnConfig()).eval()
    images = torch.rand(2, 1, 48, 48)
    features = model.forward_features(images)
    assert features.shape == (2, model.feature_size)
    assert torch.allclose(model.forward_head(features), model(images))
    assert Hcnn(HcnnConfig.paper())(images).shape == (2, 7)


def test_configs_saved_before_read_size_read_their_crops_as_they_are():
    saved = HcnnConfig().as_dict()
    assert HcnnConfig.from_dict(saved) == HcnnConfig() and HcnnConfig().read_size == 36
    del saved["read_size"]  # a checkpoint or manifest from before the field: its network read 48x48
    assert HcnnConfig.from_dict(saved) == HcnnConfig(read_size=None)


def test_multiply_adds_count_every_convolution_and_fc_layer():
    # Per 48x48 image, one 3x3 convolution a stage: the stem 48*48*1*32*9, then at 24, 12 and 6 pixels a 2x2
    # stride-2 convolution (side^2 * in * out * 4) and a 3x3 one (side^2 * width^2 * 9), then FC 192*128 and 128*7.
    stem = 48 * 48 * 32 * 9
    stages = sum(side * side * (previous * width * 4 + width * width * 9)
                 for side, previous, width in [(24, 32, 64), (12, 64, 128), (6, 128, 192)])
    fc = 192 * 128 + 128 * 7
    model = Hcnn(HcnnConfig(depths=(1, 1, 1, 1), read_size=None))
    assert model.multiply_adds() == stem + stages + fc == 68_076_416
    assert model.training  # counting leaves the mode as it was
    assert model.multiply_adds(24) == (stem + stages) // 4 + fc  # the convolutions follow the pixels
    deeper = Hcnn(HcnnConfig(read_size=None)).multiply_adds()  # the default: two 3x3 convolutions at 12 and 6
    assert deeper - model.multiply_adds() == 12 * 12 * 128 * 128 * 9 + 6 * 6 * 192 * 192 * 9


def test_bad_configurations_are_refused():
    with pytest.raises(ValueError, match="one entry per stage"):
        HcnnConfig(widths=(8, 16), kernels=(3,), depths=(1, 1))
    with pytest.raises(ValueError, match="downsample_kernel"):
        HcnnConfig(downsample_kernel=3)
    with pytest.raises(ValueError, match="read_size 4 leaves the last stage no pixel"):
        HcnnConfig(read_size=4)
    with pytest.raises(UserError, match="schedule"):
        TrainConfig(schedule="exponential")
    with pytest.raises(UserError, match="needs a small_size"):
        TrainConfig(small_size=None, small_epochs=5)


def test_a_small_size_the_stages_cannot_halve_is_refused(tmp_path):
    with pytest.raises(UserError, match="multiple of 8"):
        train_hcnn(TrainConfig(epochs=1, small_size=36, small_epochs=1), HcnnConfig(), tmp_path)
    assert not (tmp_path / "last.pt").exists()


@pytest.mark.parametrize("native", [True, False])
def test_training_uses_bfloat16_only_where_the_cpu_has_it(monkeypatch, tmp_path, native):
    """Emulated bfloat16 is ten times slower than float32 (an AVX2-only CPU), so it is asked for, not forced."""
    for probe in ("_is_amx_tile_supported", "_is_avx512_bf16_supported"):
        monkeypatch.setattr(torch.cpu, probe, lambda: native)
    model = Hcnn(TINY)
    dtypes = set()
    model.stages.register_forward_hook(lambda module, inputs, output: dtypes.add(output.dtype))
    plan = EpochPlan(1, 10, 0, True, AugmentConfig(), lambda epoch: 0.01)
    images, labels = torch.rand(20, 1, 16, 16), torch.randint(0, 7, (20,))
    history = fit_epochs(model, torch.optim.SGD(model.parameters(), lr=0.01), plan, images, labels,
                         lambda logits, y: (torch.nn.functional.cross_entropy(logits, y), 0.0), dict, [],
                         lambda history: None)
    assert len(history) == 1
    assert dtypes == {torch.bfloat16 if native else torch.float32}
    assert training_dtype(False) == torch.float32  # not asked for: float32 whatever the CPU


@pytest.mark.parametrize(("arguments", "message"), [
    (["--quick", "--paper"], "pick one"),
    (["--resume", "last.pt", "--quick"], "the checkpoint's own recipe"),
    (["--threads", "0"], "--threads must be at least 1"),
    (["--epochs", "0"], "--epochs must be at least 1"),
])
def test_train_command_refuses_contradictory_options(exprgen_command, arguments, message):
    result = subprocess.run([*exprgen_command, "train", "hcnn", *arguments], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 2
    assert message in result.stderr


@needs_data
def test_data_sets_decode_to_seven_classes_without_contempt_and_split_ckplus_by_subject():
    train, test = load_faces("ckplus-train"), load_faces("ckplus-test")
    assert train.images.shape[1:] == test.images.shape[1:] == (48, 48) and train.images.dtype == np.uint8
    assert len(train) + len(test) == 981 - 54  # the README's count less contempt
    assert not any("contempt" in name for name in np.concatenate([train.files, test.files]))
    assert set(np.unique(train.labels)) <= set(range(len(expression_classes())))

    def subjects(faces):
        return {ckplus_subject(file) for file in faces.files}

    sequences = load_faces("ckplus-train-sequences")
    assert subjects(test) and all(subject % CKPLUS_HOLD_OUT_EVERY == 0 for subject in subjects(test))
    assert not subjects(test) & (subjects(train) | subjects(sequences))
    assert expression_classes().index("neutral") in sequences.labels  # the sequences' first frames
    with pytest.raises(UserError, match="not a CK\\+ file name"):
        ckplus_subject("joy/PrivateTest_1.jpg")
    with pytest.raises(UserError, match="unknown data set"):
        load_faces("imagenet")
