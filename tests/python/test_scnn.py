"""The SCNN's pieces on their own: reading an image against its character's rest pose, the training variants
that widen its database, and the runtime's checks on what it is given. The trained SCNN is in
test_transfer.py."""

import dataclasses

import numpy as np
import pytest
import torch

from exprgen.characters.specs import BOLT, BRUNO, FINN, MIRA
from exprgen.characters.variants import PROPORTIONS, VariantConfig, variant_specs, write_variants
from exprgen.data.characters import CharacterImages
from exprgen_core.manifest import read_manifest
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.networks.scnn import RestRelative
from exprgen.networks.views import ViewAveraged
from exprgen_core.paths import MODELS_DIR
from exprgen.networks.preprocess import pair_input
from exprgen.transfer.runtime import TransferNetworks
from exprgen.stages.scnn import ScnnTrainConfig, load_reader, reader_input

# One convolution a stage: at these widths a random network with two loses almost all of its input's variation.
SMALL = HcnnConfig(widths=(4, 8, 8, 8), depths=(1, 1, 1, 1), hidden=8)
BASES = (MIRA, BRUNO, FINN)


def small_reader(seed: int = 0) -> RestRelative:
    torch.manual_seed(seed)
    return RestRelative(Hcnn(SMALL)).eval()


def crops(count: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (count, 48, 48), dtype=np.uint8)


# ---- reading against the rest pose

def test_the_head_reads_the_image_features_minus_the_rest_features():
    reader = small_reader()
    images, rest = crops(3, 0), crops(1, 1)[0]
    pairs = pair_input(images, rest)
    assert pairs.shape == (3, 2, 48, 48)
    with torch.no_grad():
        expected = (reader.network.forward_features(pairs[:, :1]) - reader.network.forward_features(pairs[:, 1:]))
        assert torch.allclose(reader.forward_features(pairs), expected, atol=1e-6)
        # The rest pose read against itself has no features at all, whatever the character looks like.
        at_rest = pair_input(np.stack([rest, images[0]]), rest)[:1]
        assert torch.allclose(reader.forward_features(at_rest), torch.zeros(1, SMALL.widths[-1]), atol=1e-6)
        # Another rest pose, another reading of the same image.
        assert not torch.allclose(reader(pair_input(images, crops(1, 2)[0])), reader(pairs))


def test_mirroring_flips_the_image_and_its_rest_together():
    reader = small_reader()
    pairs = pair_input(crops(2, 3), crops(1, 4)[0])
    with torch.no_grad():
        mirrored = ViewAveraged(reader)(pairs.flip(-1))
        assert torch.allclose(ViewAveraged(reader)(pairs), mirrored, atol=1e-5)


def test_a_checkpoint_loads_as_the_reader_it_was_trained_as():
    reader = small_reader()
    checkpoint = {"model_config": SMALL.as_dict(), "model": reader.state_dict(),
                  "train_config": ScnnTrainConfig().as_dict()}
    loaded = load_reader(checkpoint)
    pairs = pair_input(crops(2, 5), crops(1, 6)[0])
    assert isinstance(loaded, RestRelative)
    with torch.no_grad():
        assert torch.equal(loaded(pairs), reader(pairs))
    judge = Hcnn(SMALL)
    loaded = load_reader({"model_config": SMALL.as_dict(), "model": judge.state_dict(),
                          "train_config": ScnnTrainConfig.judge().as_dict()})
    assert isinstance(loaded, Hcnn)


def test_reader_input_stacks_the_rest_only_for_the_rest_relative_reader():
    images = CharacterImages(crops(4, 7), np.zeros(4, dtype=np.int64), np.zeros((4, 2), np.float32),
                             np.zeros((4, 9), np.float32), ("a", "b"), "someone", crops(1, 8)[0])
    assert reader_input(images, rest_relative=True).shape == (4, 2, 48, 48)
    assert reader_input(images, rest_relative=False).shape == (4, 1, 48, 48)
    assert torch.equal(reader_input(images, True)[:, 1], reader_input(images.subset(np.zeros(4, int)), True)[:, 1])


# ---- training variants

def test_variants_keep_a_base_rig_and_draw_proportions_within_the_widened_span():
    config = VariantConfig(count=9, widen=0.5, seed=3)
    specs = variant_specs(BASES, config)
    assert [s.name for s in specs] == [f"variant{i:02d}" for i in range(9)]
    assert variant_specs(BASES, config) == specs  # reproducible
    for index, spec in enumerate(specs):
        base = BASES[index % 3]
        assert spec.controls == base.controls and spec.pose_extras == base.pose_extras
        assert spec.face.view_target == base.face.view_target and spec.role == "variant"
    for name in PROPORTIONS:
        values = np.array([np.asarray(getattr(b.face, name), dtype=float) for b in BASES])
        low, high = values.min(0), values.max(0)
        drawn = np.array([np.asarray(getattr(s.face, name), dtype=float) for s in specs])
        margin = 0.5 * (high - low) + 1e-9
        assert np.all(drawn >= low - margin) and np.all(drawn <= high + margin), name
    # Nothing of the held-out robot's that no base has: his boxy head (squareness 4) is out of every range.
    assert max(s.face.squareness for s in specs) < BOLT.face.squareness
    assert not any(s.face.brow_square for s in specs)
    assert len({s.face.palette.skin for s in specs}) == 9


def test_without_widening_a_variant_stays_between_its_bases():
    spec = variant_specs([MIRA, BRUNO], VariantConfig(count=1, widen=0.0))[0]
    for name in PROPORTIONS:
        low = np.minimum(np.asarray(getattr(MIRA.face, name)), np.asarray(getattr(BRUNO.face, name)))
        high = np.maximum(np.asarray(getattr(MIRA.face, name)), np.asarray(getattr(BRUNO.face, name)))
        assert np.all(np.asarray(getattr(spec.face, name)) >= low - 1e-9), name
        assert np.all(np.asarray(getattr(spec.face, name)) <= high + 1e-9), name
    with pytest.raises(ValueError, match="at least one base"):
        variant_specs([], VariantConfig())


def test_variants_are_written_as_a_manifest_of_their_own(tmp_path):
    specs = variant_specs(BASES, VariantConfig(count=2))
    manifest = read_manifest(write_variants(specs, tmp_path))
    assert [c["name"] for c in manifest["characters"]] == ["variant00", "variant01"]
    for entry, spec in zip(manifest["characters"], specs):
        assert (tmp_path / entry["file"]).stat().st_size == entry["bytes"]
        assert [p["name"] for p in entry["parameters"]] == [c.name for c in spec.controls]
        assert {pose["class"] for pose in entry["keyPoses"]} == set(manifest["classes"])
    # The shipped manifest is not touched.
    assert "variant00" not in {c["name"] for c in read_manifest(MODELS_DIR / "manifest.json")["characters"]}


def test_a_variant_is_a_new_face_not_a_copy_of_its_base():
    spec = variant_specs(BASES, VariantConfig(count=1))[0]
    changed = [name for name in PROPORTIONS if getattr(spec.face, name) != getattr(MIRA.face, name)]
    assert len(changed) > len(PROPORTIONS) // 2
    assert dataclasses.replace(spec.face, **{n: getattr(MIRA.face, n) for n in PROPORTIONS},
                               palette=MIRA.face.palette) == MIRA.face


# ---- the exported SCNN in the runtime

@pytest.fixture(scope="module")
def networks():
    return TransferNetworks.load(MODELS_DIR)


def test_the_shipped_scnn_has_every_characters_rest_crop(networks):
    names = [c["name"] for c in networks.manifest["characters"]]
    assert list(networks.rest_crops) == names
    for rest in networks.rest_crops.values():
        assert rest.shape == (48, 48) and rest.dtype == np.uint8 and rest.std() > 10


def test_a_shipped_characters_rest_reads_as_neutral(networks):
    for name, rest in networks.rest_crops.items():
        reading = networks.perceive(rest[None], name)[0]
        assert networks.classes[int(reading.argmax())] == "neutral", (name, reading)


def test_perceive_takes_a_name_or_the_rest_crop_itself_and_refuses_anything_else(networks):
    image = networks.rest_crops["bolt"][None]
    assert np.allclose(networks.perceive(image, "bolt"), networks.perceive(image, networks.rest_crops["bolt"]))
    with pytest.raises(Exception, match="no rest crop of 'nobody'.*known: mira, bruno, finn, bolt"):
        networks.perceive(image, "nobody")
    with pytest.raises(ValueError, match=r"rest must be a \(48, 48\) uint8 crop"):
        networks.perceive(image, np.zeros((64, 64), np.uint8))
    # The judge reads the image alone.
    assert np.allclose(networks.perceive(image, "nobody", "judge"), networks.perceive(image, "bolt", "judge"))
