"""`exprgen evaluate transfer`: ExprGen against the geometric baseline on human images no stage trained on.

For every test image, both methods give every character a rig from the image and its face-mesh geometry; each
rig is rendered by the viewer's own stage and read back by the SCNN, against the character's rest pose (the
paper's protocol, with the HCNN standing in for the raters who perceived the human). The same renders are also
read by the judge, a reader of images alone trained from random weights on every character and no variant
(exprgen.stages.scnn): agreement measured by both cannot owe itself to the SCNN sharing the HCNN's
starting weights or to its rest-pose reading. Both methods follow the geometry they are compared against; the
correlation is also measured against the face mesh run again on the mirrored crop, whose measurement noise no
rig followed.
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from exprgen.data.characters import character_crop, crop_renders
from exprgen.data.expressions import load_faces
from exprgen.geometry.character import CharacterGeometry
from exprgen.geometry.features import geometric_features
from exprgen.networks.expressive import middle_strengths
from exprgen.geometry.human import crop_points
from exprgen.transfer.baseline import geometric_baseline
from exprgen.transfer.runtime import TransferNetworks

RENDER_SIZE = 128
READERS = ("scnn", "judge")


@dataclass(frozen=True)
class TestSet:
    key: str
    source: str
    file_mark: str | None
    description: str


TEST_SETS = (
    TestSet("fer2013-private", "fer2013-test-equalized", "PrivateTest_",
            "FER2013 PrivateTest (no stage trained or validated on it)"),
    TestSet("effectnet-test", "effectnet-test", None, "the in-the-wild colour test split (gray 48x48)"),
    TestSet("ckplus-test", "ckplus-test", None, "CK+ held-out subjects (the HCNN trains on the others)"),
)


@dataclass
class MethodResult:
    """One method's rigs for one character on one test set, and how they read."""

    rigs: np.ndarray  # (N, parameters)
    readings: dict[str, np.ndarray]  # reader -> (N, classes) probabilities of the rendered rigs
    features: np.ndarray  # (N, F) the character's geometric features under the rigs


@dataclass
class SetResult:
    test_set: TestSet
    labels: np.ndarray  # (N,) true classes
    human: np.ndarray  # (N, classes) the HCNN's probabilities
    human_features: np.ndarray  # (N, F) what both methods follow
    mirror_features: np.ndarray  # (N, F) measured again on the mirrored crops: noise the rigs never saw
    methods: dict[str, dict[str, MethodResult]] = field(default_factory=dict)  # method -> character -> result


@dataclass
class TransferEvaluation:
    classes: tuple[str, ...]
    primary: str
    held_out: str | None
    characters: list[str]
    sets: list[SetResult]
    middle_strengths: dict[str, np.ndarray]
    """Each character's (classes,) strength of its classes' middle key poses: what a rig's strength is
    measured against."""


def sample_test_faces(test_set: TestSet, per_set: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """`per_set` random faces of `test_set` (the same ones for the same seed): (N, 48, 48) uint8 images and
    their (N,) true classes."""
    faces = load_faces(test_set.source)
    index = np.arange(len(faces))
    if test_set.file_mark is not None:
        index = np.flatnonzero(np.char.find(faces.files.astype(str), test_set.file_mark) >= 0)
    index = np.sort(np.random.default_rng(seed).permutation(index)[:per_set])
    return faces.images[index], faces.labels[index]


def evaluate_transfer(models_dir: Path, per_set: int, seed: int = 0) -> TransferEvaluation:
    """Transfer, render and read `per_set` random images of every TEST_SETS entry."""
    from exprgen.render.renderer import CharacterRenderer

    networks = TransferNetworks.load(models_dir)
    entries = {entry["name"]: entry for entry in networks.manifest["characters"]}
    characters = list(networks.rig_outputs)
    baseline = geometric_baseline(networks.manifest, models_dir)
    geometries = {name: CharacterGeometry.load(entries[name], models_dir) for name in characters}
    crops = {name: character_crop(entries[name], RENDER_SIZE) for name in characters}
    results = []
    with CharacterRenderer(models_dir=models_dir) as renderer:
        for test_set in TEST_SETS:
            images, labels = sample_test_faces(test_set, per_set, seed)
            human_features = geometric_features(crop_points(images, models_dir))
            # The features are left-right symmetric, so the mirrored crop measures the same face again.
            mirror_features = geometric_features(crop_points(images[:, :, ::-1], models_dir))
            transferred = networks.transfer(images, human_features)
            result = SetResult(test_set, labels, transferred.expression, human_features,
                               mirror_features)
            rigs_by_method = {
                "exprgen": transferred.rigs,
                "geometric": {name: baseline[name].fit(human_features) for name in characters},
            }
            for method, rigs in rigs_by_method.items():
                result.methods[method] = {}
                for name in tqdm(characters, desc=f"{test_set.key}, {method}", leave=False):
                    parameters = networks.parameters[name]
                    frames = renderer.render_frames(name, [dict(zip(parameters, map(float, rig)))
                                                           for rig in rigs[name]], RENDER_SIZE)
                    character_crops = crop_renders(frames, crops[name])
                    result.methods[method][name] = MethodResult(
                        rigs[name],
                        {reader: networks.perceive(character_crops, name, reader) for reader in READERS},
                        geometries[name].features(rigs[name]),
                    )
            results.append(result)
    trained_on = next(e["trainedOn"] for e in networks.manifest["networks"] if e["name"] == "scnn")
    unseen = [name for name in characters if name not in trained_on]
    middle = {name: middle_strengths(entries[name]["keyPoses"], networks.parameters[name], networks.classes).numpy()
              for name in characters}
    return TransferEvaluation(networks.classes, networks.primary, unseen[0] if unseen else None, characters,
                              results, middle)


def agreement(reference: np.ndarray, readings: np.ndarray, classes: int) -> tuple[float, list[float | None],
                                                                                   np.ndarray]:
    """Agreement of the character's read class with `reference` classes: overall, per reference class (the
    mean over classes is the paper's figure) and the (classes x classes) confusion, rows the reference."""
    read = readings.argmax(1)
    confusion = np.zeros((classes, classes), dtype=np.int64)
    np.add.at(confusion, (reference, read), 1)
    per_class = [float(confusion[c, c] / confusion[c].sum()) if confusion[c].sum() else None for c in range(classes)]
    return float((read == reference).mean()), per_class, confusion


def rig_strength(rigs: np.ndarray, human: np.ndarray, middle: np.ndarray, neutral: int,
                 confidence: float = 0.6) -> dict:
    """How strong the rigs of clearly read faces are: over the faces whose HCNN probability (N, classes)
    `human` is at least `confidence` for a class other than neutral, each rig's strength (the sum of its
    parameters) over the strength of the HCNN class's middle key pose (`middle`, (classes,)); per class the
    face count, the median ratio and the share of faces at 0.8 or more."""
    top, sure = human.argmax(1), human.max(1) >= confidence
    ratio = rigs.sum(1) / middle[top]
    per_class = []
    for c in range(len(middle)):
        members = sure & (top == c)
        if c == neutral or not members.any():
            per_class.append(None)
            continue
        per_class.append({"faces": int(members.sum()), "median": float(np.median(ratio[members])),
                          "at_least_0_8": float(np.mean(ratio[members] >= 0.8))})
    return {"confidence": confidence, "per_class": per_class}


def class_mean(per_class: list[float | None]) -> float:
    values = [v for v in per_class if v is not None]
    return float(np.mean(values)) if values else float("nan")


def consistency(rigs: np.ndarray, classes_of: np.ndarray, classes: int) -> dict:
    """Fig. 7's question, how alike the rigs of different people with one expression are: per class, the mean
    distance between two rigs of that class, beside the mean distance between rigs of different classes."""
    rng = np.random.default_rng(0)
    within = []
    for c in range(classes):
        members = rigs[classes_of == c]
        if len(members) < 2:
            within.append(None)
            continue
        a, b = rng.integers(0, len(members), (2, 2000))
        keep = a != b
        within.append(float(np.linalg.norm(members[a[keep]] - members[b[keep]], axis=1).mean()))
    a, b = rng.integers(0, len(rigs), (2, 4000))
    different = classes_of[a] != classes_of[b]
    between = float(np.linalg.norm(rigs[a[different]] - rigs[b[different]], axis=1).mean())
    return {"within": within, "between": between}
