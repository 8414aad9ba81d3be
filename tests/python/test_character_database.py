"""The character expression database (`exprgen.data.characters`): rigs that read as their class, renders
whose landmarks are where the geometry says, FER2013-like crops, and a cache that is hit or rebuilt."""

import numpy as np
import pytest
from scipy.optimize import nnls

from exprgen_core import paths
from exprgen.characters.landmarks import LANDMARKS
from exprgen.data import characters as database_module
from exprgen.data.characters import (
    CharacterDatabaseConfig,
    KeyPoseLibrary,
    build_character_database,
    character_crop,
    crop_renders,
    sample_rigs,
)
from exprgen_core.manifest import expression_classes
from exprgen_core.errors import UserError
from exprgen.face.align import LUMA, TEMPLATE
from exprgen.geometry.character import CharacterGeometry
from exprgen.geometry.features import FEATURES
from exprgen.geometry.visibility import VISIBLE_PIXELS, PoseVisibility
from exprgen_core.manifest import read_manifest
from exprgen.render.renderer import CharacterRenderer

MANIFEST = read_manifest()
ENTRIES = {entry["name"]: entry for entry in MANIFEST["characters"]}
CLASSES = expression_classes()
FEATURE = {name: i for i, name in enumerate(FEATURES)}
SIZE = 128


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("characters")


@pytest.fixture(scope="module")
def database(cache_dir):
    if not (paths.WEB_DIST_DIR / "render.html").is_file():
        pytest.fail("web/dist is missing: run `npm run build` (the renderer draws with the built viewer)")
    return build_character_database(CharacterDatabaseConfig.quick(), cache_dir=cache_dir)


@pytest.fixture(scope="module")
def renderer(database):
    with CharacterRenderer() as opened:
        yield opened


@pytest.fixture(scope="module")
def geometries():
    return {name: CharacterGeometry.load(entry) for name, entry in ENTRIES.items()}


def gray(frame: np.ndarray) -> np.ndarray:
    return LUMA[0] * frame[..., 0] + LUMA[1] * frame[..., 1] + LUMA[2] * frame[..., 2]


def key_pose(entry: dict, name: str) -> dict:
    return next(pose for pose in entry["keyPoses"] if pose["name"] == name)["rig"]


# ---- landmarks against renders


@pytest.mark.parametrize("name", ENTRIES)
def test_closing_the_eyes_changes_the_pixels_between_the_projected_eye_landmarks(renderer, geometries, name):
    geometry = geometries[name]
    rest = np.zeros((1, len(geometry.parameters)))
    # The eye-closing parameters, as the geometry sees them: those that shut the eyes at least half as far
    # as the strongest one (both sides for a rig with one per eye).
    drop = geometry.features(np.eye(len(geometry.parameters)))[:, FEATURE["eye_opening"]] - geometry.features(
        rest)[0, FEATURE["eye_opening"]]
    closing = {geometry.parameters[i]: 1.0 for i in np.flatnonzero(drop < 0.5 * drop.min())}
    open_eyes, shut_eyes = (gray(frame) for frame in renderer.render_frames(name, [{}, closing], SIZE))
    changed = np.abs(open_eyes - shut_eyes) > 30
    at = dict(zip(LANDMARKS, geometry.points(rest, SIZE)[0]))
    for side in ("R", "L"):
        (left, right), (top, bottom) = (sorted([at[f"eyeInner_{side}"][0], at[f"eyeOuter_{side}"][0]]),
                                        (at[f"upperLid_{side}"][1], at[f"lowerLid_{side}"][1]))
        x0, y0 = int(left) - 6, int(top) - 12
        ys, xs = np.nonzero(changed[y0 : int(bottom) + 12, x0 : int(right) + 7])
        xs, ys = xs + x0, ys + y0
        # Across, the eye that closed spans its corners (to 3 px: a tenth of the eye's width or so, and a
        # camera placed wrong by a tenth of its distance moves the corners more); up and down, it closed
        # between its lids (Finn's brow ridges move too, so the lids bound its middle, not its ends).
        assert abs(xs.min() - left) < 3 and abs(xs.max() + 1 - right) < 3, (side, xs.min(), xs.max(), left, right)
        assert top < ys.mean() + 0.5 < bottom, (side, ys.mean(), top, bottom)


@pytest.mark.parametrize("name", ENTRIES)
def test_projected_lips_bound_the_rendered_mouth_opening(renderer, geometries, name):
    rig = key_pose(ENTRIES[name], "surprise-3")  # the jaw dropped the furthest
    image = gray(renderer.render_frames(name, [rig], SIZE)[0])
    geometry = geometries[name]
    points = geometry.points(np.array([[rig.get(p, 0.0) for p in geometry.parameters]]), SIZE)[0]
    at = dict(zip(LANDMARKS, points))
    upper, lower = at["upperLipInner"], at["lowerLipInner"]
    assert lower[1] - upper[1] > 8  # open by a good part of the face
    dark = image < 60  # the inside of the mouth; teeth and tongue are lighter, lips and skin much lighter
    # Down the middle, the opening starts at the upper inner lip...
    column = dark[:, int(upper[0])]
    top = int(upper[1]) - 4 + np.argmax(column[int(upper[1]) - 4 :])
    assert abs(top + 0.5 - upper[1]) < 2.0
    # ...and across, it lies between the mouth corners and fills most of the way between them.
    right, left = at["mouthCorner_R"][0], at["mouthCorner_L"][0]
    row = dark[int((upper[1] + lower[1]) / 2), int(right) - 6 : int(left) + 7]
    xs = np.flatnonzero(row) + int(right) - 6 + 0.5
    assert right - 2 < xs.min() and xs.max() < left + 2
    assert xs.max() - xs.min() > 0.7 * (left - right)


# ---- the database


def test_database_holds_labelled_crops_rigs_and_features(database, geometries):
    quick = CharacterDatabaseConfig.quick()
    assert list(database) == list(ENTRIES)
    for name, images in database.items():
        count = quick.images_per_character
        parameters = tuple(p["name"] for p in ENTRIES[name]["parameters"])
        assert (images.name, images.parameters, len(images)) == (name, parameters, count)
        assert images.images.shape == (count, 48, 48) and images.images.dtype == np.uint8
        assert images.rigs.shape == (count, len(parameters)) and images.rigs.dtype == np.float32
        assert images.rigs.min() >= 0 and images.rigs.max() <= 1
        counts = np.bincount(images.labels, minlength=len(CLASSES))
        assert images.labels.dtype == np.int64 and counts.max() - counts.min() <= 1
        assert np.allclose(images.features, geometries[name].features(images.rigs), atol=1e-6)
        # Different rigs, different pictures; not equalized (storage keeps the render's own contrast).
        assert len(np.unique(images.images.reshape(count, -1), axis=0)) == count
        assert images.images.max() < 255 or images.images.min() > 0
        part = images.subset(np.array([3, 1]))
        assert np.array_equal(part.rigs, images.rigs[[3, 1]]) and part.name == name
        assert part.rest is images.rest
        # The rest pose's crop: nearest to the neutral samples (rest plus a little noise), far from the others.
        assert images.rest.shape == (48, 48) and images.rest.dtype == np.uint8
        distance = np.abs(images.images.astype(float) - images.rest).mean(axis=(1, 2))
        neutral = images.labels == CLASSES.index("neutral")
        assert np.median(distance[neutral]) < np.median(distance[~neutral])


def test_crops_centre_the_face_like_fer2013(database, geometries):
    for name, images in database.items():
        # Image: the mean neutral crop is most nearly mirror-symmetric about the crop's middle column.
        neutral = images.images[images.labels == CLASSES.index("neutral")].mean(axis=0)
        shifts = np.arange(-6, 7)  # rolling by s puts the column at 24 + s / 2 on the middle
        asymmetry = [np.abs(np.roll(neutral, s, axis=1) - np.roll(neutral, s, axis=1)[:, ::-1]).mean() for s in shifts]
        assert abs(shifts[np.argmin(asymmetry)]) <= 1, (name, asymmetry)
        # Geometry: the rest pose's eyes and mouth land near FER2013's (a stylized face's proportions are not
        # a person's, so the least-squares fit leaves a few pixels over).
        matrix = np.vstack([character_crop(geometries[name], SIZE), [0, 0, 1]])
        keypoints = geometries[name].keypoints(SIZE)[[0, 1, 3]]
        in_crop = (np.linalg.inv(matrix) @ np.c_[keypoints, np.ones(3)].T).T[:, :2]
        assert np.abs(in_crop - TEMPLATE * 48).max() < 0.1 * 48, (name, in_crop)
        assert abs(in_crop[0, 1] - in_crop[1, 1]) < 1e-6  # the eye line is level


def test_crop_matrix_is_the_same_from_an_entry_or_its_geometry_and_crops_are_48px(renderer, geometries):
    matrix = character_crop(ENTRIES["bolt"], SIZE)
    assert np.array_equal(matrix, character_crop(geometries["bolt"], SIZE))
    # Double the render, double the matrix: the crop shows the same face.
    assert np.allclose(character_crop(geometries["bolt"], 2 * SIZE), 2 * matrix)
    frames = renderer.render_frames("bolt", [{}, {}], SIZE)
    crops = crop_renders(frames, matrix)
    assert crops.shape == (2, 48, 48) and crops.dtype == np.uint8 and np.array_equal(crops[0], crops[1])


# ---- sampling


def test_sampling_is_balanced_reproducible_and_in_range():
    entry = ENTRIES["mira"]
    rigs, labels = sample_rigs(entry, 701, np.random.default_rng(5))
    again, same_labels = sample_rigs(entry, 701, np.random.default_rng(5))
    assert np.array_equal(rigs, again) and np.array_equal(labels, same_labels)
    assert sorted(np.bincount(labels)) == [100] * 6 + [101]
    assert rigs.dtype == np.float32 and rigs.min() >= 0 and rigs.max() <= 1
    # Not a handful of poses repeated: the noise and intensity make every rig its own.
    assert len(np.unique(rigs, axis=0)) == 701


@pytest.mark.parametrize("name", ENTRIES)
def test_expressive_samples_are_visible_and_neutral_ones_are_not(geometries, name):
    visibility = PoseVisibility.load(ENTRIES[name])
    rigs, labels = sample_rigs(ENTRIES[name], 700, np.random.default_rng(0), visibility=visibility)
    neutral = labels == CLASSES.index("neutral")
    pixels = visibility.pixels(rigs)
    assert pixels[~neutral].min() >= VISIBLE_PIXELS
    assert pixels[neutral].max() < VISIBLE_PIXELS
    features = geometries[name].features(rigs)
    rest = geometries[name].features(np.zeros((1, rigs.shape[1])))
    distance = np.linalg.norm(features - rest, axis=1)
    assert np.quantile(distance[neutral], 0.9) < np.quantile(distance[~neutral], 0.1)


def test_a_class_whose_poses_cannot_be_seen_is_refused():
    entry = ENTRIES["mira"]
    faint = [{**pose, "rig": {k: v * 0.05 for k, v in pose["rig"].items()}} if pose["class"] == "joy" else pose
             for pose in entry["keyPoses"]]
    with pytest.raises(UserError, match="no joy pose drawn from its key poses moves 6 px in a 256 px render"):
        sample_rigs({**entry, "keyPoses": faint}, 70, np.random.default_rng(0))


@pytest.mark.parametrize("name", ENTRIES)
def test_each_class_has_its_geometric_signature(geometries, name):
    rigs, labels = sample_rigs(ENTRIES[name], 700, np.random.default_rng(0))
    features = geometries[name].features(rigs)

    def share_above(cls: str, feature: str, other: str) -> float:
        """Share of `cls` samples above the 90th percentile of the `other` class's samples."""
        values = features[labels == CLASSES.index(cls), FEATURE[feature]]
        return float(np.mean(values > np.quantile(features[labels == CLASSES.index(other), FEATURE[feature]], 0.9)))

    for feature in ("mouth_opening", "brow_inner_height", "brow_outer_height"):
        assert share_above("surprise", feature, "neutral") > 0.95, feature
    assert share_above("joy", "lip_corner_height", "sadness") > 0.95
    assert share_above("fear", "mouth_width", "neutral") > 0.95
    # Anger draws the brows together: below neutral's 10th percentile of brow gap.
    anger_gap = features[labels == CLASSES.index("anger"), FEATURE["brow_gap"]]
    neutral_gap = features[labels == CLASSES.index("neutral"), FEATURE["brow_gap"]]
    assert np.mean(anger_gap < np.quantile(neutral_gap, 0.1)) > 0.95


@pytest.mark.parametrize("name", ENTRIES)
def test_the_labelled_class_dominates_each_expressive_rig(name):
    # Explain each rig as a non-negative mix of the key poses: the label's poses carry the most weight. Pose
    # noise and the cross-class blends (at most a quarter) leave that so for nearly every sample; blends of
    # up to 70% would not (about 0.7 here).
    entry = ENTRIES[name]
    library = KeyPoseLibrary.from_entry(entry, CLASSES)
    rigs, labels = sample_rigs(entry, 700, np.random.default_rng(0))
    expressive = labels != CLASSES.index("neutral")
    dominant = []
    for rig in rigs[expressive]:
        weights, _ = nnls(library.rigs.T, rig.astype(np.float64))
        dominant.append(np.argmax(np.bincount(library.labels, weights=weights, minlength=len(CLASSES))))
    assert np.mean(np.array(dominant) == labels[expressive]) > 0.85


# ---- the cache


def test_a_second_build_reads_the_cache_without_rendering(database, cache_dir, monkeypatch):
    def no_rendering(*args, **kwargs):
        raise AssertionError("rendered although every character was cached")

    monkeypatch.setattr("exprgen.render.renderer.CharacterRenderer", no_rendering)
    again = build_character_database(CharacterDatabaseConfig.quick(), cache_dir=cache_dir)
    for name, images in database.items():
        for field in ("images", "labels", "rigs", "features"):
            assert np.array_equal(getattr(again[name], field), getattr(images, field)), (name, field)
        assert (again[name].parameters, again[name].name) == (images.parameters, images.name)


def test_a_changed_config_rebuilds(database, cache_dir):
    before = set(cache_dir.iterdir())
    reseeded = CharacterDatabaseConfig(images_per_character=14, seed=1)
    [(name, images)] = build_character_database(reseeded, characters=["finn"], cache_dir=cache_dir).items()
    assert name == "finn" and len(images) == 14
    assert not np.array_equal(images.rigs, database["finn"].rigs[:14])
    assert len(set(cache_dir.iterdir()) - before) == 1
    # The cache is keyed by the config, not merely by the character: the quick database is still there.
    assert len(list(cache_dir.glob("finn-*.npz"))) == 2


def test_an_unknown_character_names_the_known_ones(cache_dir):
    with pytest.raises(UserError, match="unknown character 'nobody'; known characters: mira, bruno, finn, bolt"):
        build_character_database(CharacterDatabaseConfig.quick(), characters=["nobody"], cache_dir=cache_dir)


def test_the_cache_key_changes_with_what_the_images_depend_on():
    entry, config = ENTRIES["mira"], CharacterDatabaseConfig.quick()
    key = database_module._cache_key(entry, config, CLASSES)
    assert key == database_module._cache_key(dict(entry), CharacterDatabaseConfig.quick(), CLASSES)
    assert key != database_module._cache_key({**entry, "sha256": "0" * 64}, config, CLASSES)
    assert key != database_module._cache_key({**entry, "view": {**entry["view"], "fov": 31.0}}, config, CLASSES)
    assert key != database_module._cache_key(entry, CharacterDatabaseConfig(images_per_character=71), CLASSES)


@pytest.mark.parametrize("name", ENTRIES)
def test_every_sample_stays_in_the_rigs_range(name):
    rigs, _ = sample_rigs(ENTRIES[name], 2000, np.random.default_rng(3))
    assert rigs.min() >= 0.0 and rigs.max() <= 1.0
