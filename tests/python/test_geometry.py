"""Geometric features (training/exprgen/geometry/): the face mesh's 24 named landmarks on real faces, the
face mesh on aligned crops, and the geometric retargeting baseline.

Human faces are test images of ../shared/data (research-only, read in place), pasted into photos as
face_photos.py makes them.
"""

import io
import json
import os
import tarfile

import numpy as np
import pytest
from face_photos import DATA_DIR, data_images, photo
from PIL import Image

from exprgen.characters.landmarks import LANDMARKS
from exprgen.data.characters import KeyPoseLibrary
from exprgen_core.manifest import expression_classes
from exprgen.data.expressions import FACE_SETS
from exprgen_core.errors import UserError
from exprgen.face.align import ALIGN_KEYPOINTS, TEMPLATE, similarity_matrix
from exprgen.geometry import human
from exprgen.geometry.character import CharacterGeometry
from exprgen.geometry.features import FEATURES, eye_centres, geometric_features, human_points
from exprgen.geometry.human import CropLandmarker, crop_detection, crop_points, face_set_points
from exprgen.geometry.retarget import GeometricRetargeter
from exprgen.geometry.space import GeometrySpace
from exprgen_core.paths import MANIFEST_PATH

PER_CLASS = 40
# Where test photos get their face: X, Y and side in a 640x480 photo.
PLACE = (200, 120, 240)


pytestmark = pytest.mark.usefixtures("face_data")


def detector_points(pipeline, image: Image.Image) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The face mesh on `image` pasted into a photo (detector path): its (24, 2) points, detection box and
    (6, 2) detector keypoints, in `image`'s pixels."""
    x, y, side = PLACE
    face = pipeline.detect(np.asarray(photo([(image.convert("RGB"), x, y, side, 0.0)])))
    assert face is not None, "no face found in a test photo"
    scale = image.width / side
    return (human_points(face.landmarks - (x, y, 0)) * scale, (np.array(face.box) - (x, y, x, y)) * scale,
            (face.keypoints - (x, y)) * scale)


@pytest.fixture(scope="module")
def labelled_faces(pipeline):
    """PER_CLASS colour test faces of each class through the detector path: (N, 24, 2) points, (N,) labels."""
    classes = expression_classes()
    with tarfile.open(DATA_DIR / "effectnet" / "test.tar.gz") as tar:
        members = sorted((m for m in tar if m.isfile()), key=lambda m: m.name)
        by_class = {name: [m for m in members if m.name.split("/")[0] == name] for name in classes}
        chosen = [(label, m) for label, name in enumerate(classes) for m in by_class[name][::7][:PER_CLASS]]
        images = [(label, Image.open(io.BytesIO(tar.extractfile(m).read()))) for label, m in chosen]
    points = np.array([detector_points(pipeline, image)[0] for _, image in images])
    return points, np.array([label for label, _ in images])


def class_mean(features, labels, name: str, feature: str) -> float:
    return float(features[labels == expression_classes().index(name), FEATURES.index(feature)].mean())


# ---- the 24 landmarks on real faces


def test_landmarks_are_where_their_names_say(labelled_faces):
    points, _ = labelled_faces
    at = {name: points[:, i] for i, name in enumerate(LANDMARKS)}
    x, y = (lambda name: at[name][:, 0]), (lambda name: at[name][:, 1])  # image pixels, y down

    def always(condition: np.ndarray, what: str, share: float = 1.0) -> None:
        assert condition.mean() >= share, f"{what}: only {condition.mean():.1%} of faces"

    for side in "LR":
        always(y(f"upperLid_{side}") < y(f"lowerLid_{side}"), f"upperLid_{side} above lowerLid_{side}")
        for brow in ("browInner", "browMid"):
            always(y(f"{brow}_{side}") < y(f"upperLid_{side}"), f"{brow}_{side} above the eye")
        always(y(f"browOuter_{side}") < y(f"upperLid_{side}"), f"browOuter_{side} above the eye", 0.98)
    # The face's right is the image's left.
    always(x("eyeOuter_R") < x("eyeInner_R"), "eyeOuter_R left of eyeInner_R")
    always(x("eyeInner_R") < x("eyeInner_L"), "eyeInner_R left of eyeInner_L")
    always(x("eyeInner_L") < x("eyeOuter_L"), "eyeInner_L left of eyeOuter_L")
    always(x("browOuter_R") < x("browMid_R"), "browOuter_R left of browMid_R")
    always(x("browMid_R") < x("browInner_R"), "browMid_R left of browInner_R")
    always(x("browInner_L") < x("browMid_L"), "browInner_L left of browMid_L")
    always(x("browMid_L") < x("browOuter_L"), "browMid_L left of browOuter_L")
    always(x("mouthCorner_R") < x("upperLipInner"), "mouthCorner_R left of the lips' middle")
    always(x("upperLipInner") < x("mouthCorner_L"), "mouthCorner_L right of the lips' middle")
    always(x("cheek_R") < x("noseTip"), "cheek_R left of the nose")
    always(x("noseTip") < x("cheek_L"), "cheek_L right of the nose")
    always(y("noseTip") < y("upperLipOuter"), "nose above the upper lip")
    always(y("upperLipOuter") <= y("upperLipInner"), "upperLipOuter above upperLipInner")
    always(y("lowerLipInner") <= y("lowerLipOuter"), "lowerLipInner above lowerLipOuter")
    always(y("lowerLipOuter") < y("chin"), "chin below the lower lip")
    always(np.argmax(points[:, :, 1], axis=1) == LANDMARKS.index("chin"), "chin the lowest point")


def test_geometric_features_follow_the_expression(labelled_faces):
    points, labels = labelled_faces
    features = geometric_features(points)

    def mean(name, feature):
        return class_mean(features, labels, name, feature)

    # Raised brows (AU1+2) in surprise and fear, lowered (AU4) in anger.
    for raised in ("surprise", "fear"):
        assert mean(raised, "brow_inner_height") > mean("anger", "brow_inner_height") + 0.03, raised
    assert mean("surprise", "eye_opening") > mean("anger", "eye_opening")
    # Lip corners up (AU12) in joy, down (AU15) in sadness; a smile widens the mouth.
    assert mean("joy", "lip_corner_height") > mean("sadness", "lip_corner_height") + 0.04
    assert mean("joy", "mouth_width") > mean("neutral", "mouth_width") + 0.08
    # The lips part in surprise (the jaw's drop is too small beside how head pitch moves it to test here).
    assert mean("surprise", "mouth_opening") > mean("neutral", "mouth_opening") + 0.03


# ---- the face mesh on aligned crops


def test_crop_detection_is_where_the_detector_puts_its_box(pipeline):
    """BOX_CENTRE_ALONG and BOX_SIDE against real detections, each mapped into its face's TEMPLATE frame."""
    centres, sides = [], []
    for image in data_images("fer2013/test.tar.gz", 60, every=37) + data_images("effectnet/test.tar.gz", 60, every=47):
        _, box, keypoints = detector_points(pipeline, image)
        to_template = similarity_matrix(keypoints[list(ALIGN_KEYPOINTS)], TEMPLATE)
        centres.append(to_template[:, :2] @ ((box[:2] + box[2:]) / 2) + to_template[:, 2])
        sides.append(np.hypot(*to_template[:, 0]) * (box[2] - box[0]))
    implied = crop_detection(1)
    assert np.abs(np.mean(centres, axis=0) - (implied.box[:2] + implied.box[2:]) / 2).max() < 0.02
    assert abs(np.mean(sides) - (implied.box[2] - implied.box[0])) < 0.03


@pytest.mark.parametrize("archive, gray, tolerance", [
    ("fer2013/test.tar.gz", True, 0.08),  # the crops FER2013 has, not all aligned alike
    ("effectnet/test.tar.gz", False, 0.035),  # 112x112 colour, aligned alike
])
def test_crop_landmarks_match_the_detector_path(pipeline, archive, gray, tolerance):
    """The face mesh on a bare crop puts the landmarks where it does on the same face in a photo, to within
    `tolerance` of the distance between the eyes on average (the detector path disagrees with itself by
    2% to 3% when the photo is pasted at another size)."""
    images = data_images(archive, 40, every=53)
    expected = np.array([detector_points(pipeline, image)[0] for image in images])
    crops = np.stack([np.asarray(image.convert("L") if gray else image.convert("RGB")) for image in images])
    got = crop_points(crops)
    right, left = eye_centres(expected)
    error = np.linalg.norm(got - expected, axis=-1).mean(axis=1) / np.linalg.norm(left - right, axis=-1)
    assert error.mean() < tolerance, error.mean()
    assert np.corrcoef(geometric_features(got)[:, FEATURES.index("lip_corner_height")],
                       geometric_features(expected)[:, FEATURES.index("lip_corner_height")])[0, 1] > 0.9


def test_crop_landmarks_are_in_crop_pixels_at_any_size():
    image = data_images("effectnet/test.tar.gz", 1)[0]
    with CropLandmarker() as landmarker:
        small = landmarker.landmarks(np.asarray(image.resize((48, 48), Image.BILINEAR)))
        large = landmarker.landmarks(np.asarray(image))
    right, left = eye_centres(human_points(large))
    assert np.linalg.norm(small[:, :2] * 112 / 48 - large[:, :2], axis=1).mean() < 0.05 * np.linalg.norm(left - right)


def test_a_face_crop_must_be_square():
    with CropLandmarker() as landmarker, pytest.raises(UserError, match="square"):
        landmarker.landmarks(np.zeros((48, 64), np.uint8))


def test_face_set_points_are_cached_until_the_data_changes(tmp_path, monkeypatch):
    """A small stand-in for a data set's tarball (six FER2013 test faces) under a temporary data folder."""
    classes = expression_classes()
    tarball = tmp_path / "data" / FACE_SETS["fer2013-test"].tarball
    tarball.parent.mkdir(parents=True)
    images = data_images("fer2013/test.tar.gz", 6, every=101)

    def write_tarball(images):
        with tarfile.open(tarball, "w:gz") as tar:
            for i, image in enumerate(images):
                payload = io.BytesIO()
                image.convert("L").save(payload, "PNG")
                entry = tarfile.TarInfo(f"{classes[i % len(classes)]}/{i}.png")
                entry.size = payload.tell()
                payload.seek(0)
                tar.addfile(entry, payload)

    write_tarball(images)
    folders = {"data_dir": tmp_path / "data", "cache_dir": tmp_path / "cache"}
    points = face_set_points("fer2013-test", **folders)
    assert points.shape == (6, len(LANDMARKS), 2)
    expected = crop_points(np.stack([np.asarray(image.convert("L")) for image in images]))
    assert np.allclose(points, expected)

    def no_mesh(crops, models_dir):
        raise AssertionError("the face mesh ran again although nothing changed")

    monkeypatch.setattr(human, "crop_points", no_mesh)
    assert np.array_equal(face_set_points("fer2013-test", **folders), points)
    stat = tarball.stat()
    os.utime(tarball, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))  # a copy: same bytes, new date
    assert np.array_equal(face_set_points("fer2013-test", **folders), points)
    write_tarball(images[:5])
    with pytest.raises(AssertionError, match="ran again"):
        face_set_points("fer2013-test", **folders)


# ---- the geometric retargeting baseline


@pytest.fixture(scope="module")
def characters():
    """(entry, geometry, key-pose rigs) of every character in the manifest."""
    entries = json.loads(MANIFEST_PATH.read_text())["characters"]
    classes = expression_classes()
    return [(entry, CharacterGeometry.load(entry), KeyPoseLibrary.from_entry(entry, classes).rigs) for entry in entries]


def own_space(geometry, key_poses) -> GeometricRetargeter:
    """A retargeter whose 'human' is the character itself: targets are the features it is given."""
    space = GeometrySpace.character(geometry, key_poses)
    return GeometricRetargeter(geometry, space, space)


def retargeter_for(geometry, key_poses, neutral, scale) -> GeometricRetargeter:
    return GeometricRetargeter(geometry, GeometrySpace(neutral, scale), GeometrySpace.character(geometry, key_poses))


def test_fitting_a_characters_own_features_recovers_them(characters):
    rng = np.random.default_rng(0)
    for entry, geometry, key_poses in characters:
        retargeter = own_space(geometry, key_poses)
        count = len(geometry.parameters)
        # Sparse random rigs: a few controls at a time, as expressions use them.
        rigs = rng.uniform(0, 1, (12, count)) * (rng.uniform(size=(12, count)) < 0.3)
        targets = geometry.features(rigs)
        fitted = retargeter.fit(targets)
        assert fitted.shape == rigs.shape and fitted.min() >= 0 and fitted.max() <= 1
        error = np.abs(geometry.features(fitted) - targets) / retargeter.character.scale
        assert error.mean() < 0.02 and error.max() < 0.25, (entry["name"], error.mean(), error.max())


def test_a_neutral_human_gives_the_rest_pose(characters):
    for entry, geometry, key_poses in characters:
        neutral, scale = np.linspace(0.1, 1.0, len(FEATURES)), np.full(len(FEATURES), 0.05)
        rig = retargeter_for(geometry, key_poses, neutral, scale).fit(neutral[None])
        assert np.abs(rig).max() < 1e-3, entry["name"]


def test_raised_brows_raise_the_characters_brows(characters):
    neutral, scale = np.linspace(0.1, 1.0, len(FEATURES)), np.full(len(FEATURES), 0.05)
    raised = neutral.copy()
    for feature in ("brow_inner_height", "brow_outer_height"):
        raised[FEATURES.index(feature)] += 2 * scale[FEATURES.index(feature)]
    for entry, geometry, key_poses in characters:
        retargeter = retargeter_for(geometry, key_poses, neutral, scale)
        rig = retargeter.fit(raised[None])
        change = retargeter.character(geometry.features(rig)[0])
        assert change[FEATURES.index("brow_inner_height")] > 1.0, (entry["name"], change)
        assert np.abs(change[FEATURES.index("mouth_width")]) < 0.3, (entry["name"], change)


def test_fits_stay_within_the_rig_for_extreme_faces(characters):
    entry, geometry, key_poses = characters[0]
    neutral, scale = np.zeros(len(FEATURES)), np.ones(len(FEATURES))
    extremes = np.random.default_rng(1).choice([-6.0, 6.0], size=(4, len(FEATURES)))
    rigs = retargeter_for(geometry, key_poses, neutral, scale).fit(extremes)
    assert rigs.min() >= 0 and rigs.max() <= 1 and rigs.max() > 0.9


def test_human_space_is_the_neutral_mean_and_the_overall_spread(characters):
    _, geometry, key_poses = characters[0]
    points = geometry.points(np.concatenate([np.zeros((3, len(geometry.parameters))), key_poses]), 48)
    neutral_label = expression_classes().index("neutral")
    labels = np.array([neutral_label] * 3 + [neutral_label + 1] * len(key_poses))
    human = GeometrySpace.human(geometric_features(points), labels, neutral_label)
    assert np.allclose(human.neutral, geometry.features(np.zeros((1, len(geometry.parameters))))[0])
    assert np.allclose(human.scale, geometric_features(points).std(axis=0))
    with pytest.raises(ValueError, match="neutral"):
        GeometrySpace.human(geometric_features(points), labels, neutral_label + 2)


def test_human_expressions_drive_the_characters_rig(labelled_faces, characters):
    """Calibrated on the labelled faces, the baseline gives joyful faces' characters higher lip corners than
    sad ones', and surprised faces' higher brows than angry ones'."""
    points, labels = labelled_faces
    human = GeometrySpace.human(geometric_features(points), labels, expression_classes().index("neutral"))
    # A quarter of each of the four classes compared, so four characters' fits take seconds.
    compared = [expression_classes().index(name) for name in ("joy", "sadness", "surprise", "anger")]
    chosen = np.flatnonzero(np.isin(labels, compared))[::4]
    points, labels = points[chosen], labels[chosen]
    for entry, geometry, key_poses in characters:
        retargeter = GeometricRetargeter(geometry, human, GeometrySpace.character(geometry, key_poses))
        features = geometry.features(retargeter.fit(geometric_features(points)))
        assert (class_mean(features, labels, "joy", "lip_corner_height")
                > class_mean(features, labels, "sadness", "lip_corner_height")), entry["name"]
        assert (class_mean(features, labels, "surprise", "brow_inner_height")
                > class_mean(features, labels, "anger", "brow_inner_height")), entry["name"]
