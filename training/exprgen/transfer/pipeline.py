"""`exprgen train all`: every stage from the data in ../shared to the networks in models/, in order.

    hcnn -> character database -> human geometry -> training variants -> scnn, judge -> fcnn -> rigcnn
    -> cmlp (each secondary) -> export

Each stage's checkpoint records a key of its configuration and of everything upstream; a rerun loads the
stages whose key still matches and trains from the first that changed or never finished, so an interrupted
`exprgen train all` goes on where it stopped. The HCNN stage is `exprgen train hcnn`'s, resumed
epoch by epoch.
"""

import functools
import hashlib
import json
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from exprgen.characters.specs import character
from exprgen.characters.variants import VariantConfig, variant_specs, write_variants
from exprgen.data.characters import CharacterDatabaseConfig, CharacterImages, build_character_database
from exprgen_core.manifest import expression_classes
from exprgen.data.expressions import Faces, load_faces
from exprgen.caches import save_npz
from exprgen_core.errors import UserError
from exprgen.geometry.features import FEATURES, geometric_features
from exprgen.geometry.human import crop_points, face_set_points
from exprgen.geometry.space import GeometrySpace
from exprgen_core.manifest import read_manifest
from exprgen.networks.cmlp import Cmlp, CmlpConfig
from exprgen.networks.expressive import ExpressiveConfig, ExpressiveRig, middle_strengths
from exprgen.networks.fcnn import FcnnConfig, FusedSimilarity
from exprgen.networks.follow import FollowConfig, GeometricFollow
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.networks.rigcnn import RigCnn, RigCnnConfig, mirror_permutation
from exprgen.networks.scnn import RestRelative
from exprgen.networks.train import TrainConfig, load_checkpoint, resume_hcnn, train_hcnn
from exprgen_core.paths import DATA_CACHE_DIR, MANIFEST_PATH
from exprgen.transfer.checkpoints import load_stage, save_stage
from exprgen.transfer.cmlp_stage import CmlpTrainConfig, Readings, pair_images, train_cmlp
from exprgen.transfer.data import batched, network_input
from exprgen.transfer.fcnn_stage import FcnnTrainConfig, Side, best_matches, train_fcnn
from exprgen.transfer.rig_stage import RigExamples, RigTrainConfig, train_rigcnn
from exprgen.transfer.scnn_stage import ScnnTrainConfig, load_reader, reader_input, train_scnn

HUMAN_VALIDATION_SET = "fer2013-test-equalized"
HUMAN_VALIDATION_MARK = "PublicTest_"  # the HCNN's validation split; PrivateTest stays for the evaluation
VARIANTS_DIR = DATA_CACHE_DIR / "variants"  # the training variants' GLBs and manifest, rebuilt in seconds


@dataclass(frozen=True)
class PipelineConfig:
    """Every stage's configuration; the default is the CPU recipe behind the committed models."""

    hcnn: TrainConfig = field(default_factory=TrainConfig)
    database: CharacterDatabaseConfig = field(default_factory=CharacterDatabaseConfig)
    human_set: str = "fer2013-train"
    human_limit: int | None = None
    """Train the 3D-CNN on this many human images only (drawn at random): the quick mode."""
    geometry_humans: int = 10_000
    """Human images whose geometry is measured (the face mesh, about 10 ms each) for the f-CNN's triplets."""
    validation_limit: int | None = 1000
    """FER2013 PublicTest images that score the f-CNN and 3D-CNN after every epoch."""
    variants: VariantConfig = field(default_factory=VariantConfig)
    """Characters drawn around the SCNN's training characters, added to its database only."""
    scnn: ScnnTrainConfig = field(default_factory=ScnnTrainConfig)
    judge: ScnnTrainConfig = field(default_factory=ScnnTrainConfig.judge)
    fcnn: FcnnTrainConfig = field(default_factory=FcnnTrainConfig)
    rigcnn: RigTrainConfig = field(default_factory=RigTrainConfig)
    cmlp: CmlpTrainConfig = field(default_factory=CmlpTrainConfig)
    expressive: ExpressiveConfig = field(default_factory=ExpressiveConfig)
    """How the primary's rig is made from the 3D-CNN's experts (exprgen.networks.expressive): the graph's, and
    the C-MLPs' human examples'."""
    seed: int = 0

    @classmethod
    def quick(cls) -> "PipelineConfig":
        """Minutes, for the test suite: the HCNN's quick mode, a small database, a few thousand humans."""
        return cls(
            hcnn=TrainConfig.quick(),
            database=replace(CharacterDatabaseConfig(), images_per_character=560),
            human_limit=4000,
            geometry_humans=1500,
            validation_limit=300,
            variants=replace(VariantConfig(), count=3, images_per_variant=280),
            scnn=replace(ScnnTrainConfig(), epochs=8, lr=0.03),
            judge=replace(ScnnTrainConfig.judge(), epochs=8),
            fcnn=replace(FcnnTrainConfig(), epochs=6, pool=128),
            cmlp=replace(CmlpTrainConfig(), epochs=400),
        )


@dataclass
class TrainedPipeline:
    """The trained networks, and the calibration the geometric baseline and the evaluation reuse."""

    hcnn: Hcnn
    scnn: RestRelative
    judge: Hcnn
    fcnn: FusedSimilarity
    rigcnn: RigCnn
    primary_rig: ExpressiveRig
    """The primary's rig from the experts, the HCNN's logits and the face's geometry."""
    cmlps: dict[str, Cmlp]
    scnn_characters: list[str]
    scnn_variants: list[str]
    rest_crops: dict[str, np.ndarray]
    """Every shipped character's (48, 48) uint8 rest-pose crop, what the SCNN reads its images against."""
    held_out: str | None
    human_space: GeometrySpace
    history: dict[str, list[dict]]
    """Each stage's training history."""


def train_all(config: PipelineConfig, runs_dir: Path, hcnn_run: Path, command: str,
              manifest_path: Path = MANIFEST_PATH) -> TrainedPipeline:
    """Run (or load) every stage; checkpoints go to runs_dir/<stage>/last.pt, the HCNN's to hcnn_run/last.pt."""
    manifest = read_manifest(manifest_path)
    classes = expression_classes(manifest_path)
    entries = {entry["name"]: entry for entry in manifest["characters"]}
    primary = next(name for name, entry in entries.items() if entry["role"] == "primary")
    history: dict[str, list[dict]] = {}

    hcnn, hcnn_key = _hcnn_stage(config.hcnn, hcnn_run, command)
    history["hcnn"] = load_checkpoint(hcnn_run / "last.pt")["history"]
    database = build_character_database(config.database, manifest_path=manifest_path)
    database_key = _key(asdict(config.database), {name: entries[name]["sha256"] for name in database})

    # The f-CNN learns from a draw of the training humans whose geometry is measured; the 3D-CNN from every
    # one of them (loaded in its stage, only when it trains). The full recipe measures the whole set once (its
    # face-mesh points are cached with the data set) and both draw from it; the quick one measures its draws.
    whole_set = config.human_limit is None
    geometry_humans = _human_images(config.human_set, None, config.geometry_humans, config.seed + 1)
    geometry_humans = (_from_whole_set(geometry_humans, config.human_set) if whole_set else _with_geometry(
        geometry_humans, runs_dir / "humans" / f"{config.human_set}-{config.geometry_humans}.npz"))
    human_space = GeometrySpace.human(geometry_humans.features, geometry_humans.labels, classes.index("neutral"))
    validation = _with_geometry(
        _human_images(HUMAN_VALIDATION_SET, HUMAN_VALIDATION_MARK, config.validation_limit, config.seed),
        runs_dir / "humans" / f"validation-{config.validation_limit}.npz")
    validation_inputs = network_input(validation.images)
    geometry_inputs = network_input(geometry_humans.images)

    def stage(name: str, stage_config, upstream: list[str], train):
        """Load `name`'s checkpoint when its key matches, else train it (train(key) -> checkpoint)."""
        key = _key(asdict(stage_config) if stage_config is not None else None, upstream)
        path = runs_dir / name / "last.pt"
        if path.is_file():
            try:
                checkpoint = load_stage(path, name)
                if checkpoint.get("key") == key:
                    tqdm.write(f"{name}: up to date ({path})")
                    history[name] = checkpoint["history"]
                    return checkpoint, key
            except UserError:
                pass  # unreadable or another stage's: train it again
        checkpoint = train(path, key)
        history[name] = checkpoint["history"]
        return checkpoint, key

    def keyed(trainer):
        """Train, then store the key in the checkpoint (so only a finished stage counts as up to date)."""
        def run(path: Path, key: str) -> dict:
            checkpoint = trainer(path)
            checkpoint["key"] = key
            save_stage(path, path.parent.name, checkpoint)
            return checkpoint
        return run

    variants_key = _key(config.variants.as_dict(), {name: entries[name]["sha256"] for name in database})

    def train_reader(path: Path) -> dict:
        # The variants are drawn, built and rendered (or read from the database cache) only to train on.
        bases = [character(name) for name in database if name != config.scnn.held_out]
        variants_dir = VARIANTS_DIR / variants_key[:16]  # a folder per draw: the quick one and the full one apart
        variants = build_character_database(
            replace(config.database, images_per_character=config.variants.images_per_variant),
            manifest_path=write_variants(variant_specs(bases, config.variants), variants_dir),
            models_dir=variants_dir)
        return train_scnn(config.scnn, hcnn, database, path, command, variants=variants)[1]

    scnn_checkpoint, scnn_key = stage("scnn", config.scnn, [hcnn_key, database_key, variants_key],
                                      keyed(train_reader))
    scnn = load_reader(scnn_checkpoint)
    judge_checkpoint, _ = stage("judge", config.judge, [hcnn_key, database_key], keyed(
        lambda path: train_scnn(config.judge, hcnn, database, path, command, stage="judge")[1]))
    judge = load_reader(judge_checkpoint)

    primary_images = database[primary]
    models_dir = manifest_path.parent
    primary_space = GeometrySpace.for_character(entries[primary], models_dir)
    geometry_side = Side(batched(hcnn, geometry_inputs, "forward_features"), batched(hcnn, geometry_inputs).argmax(1),
                         torch.from_numpy(human_space(geometry_humans.features)).float())
    validation_side = Side(batched(hcnn, validation_inputs, "forward_features"),
                           batched(hcnn, validation_inputs).argmax(1),
                           torch.from_numpy(human_space(validation.features)).float())
    character_side = Side(batched(scnn, reader_input(primary_images, rest_relative=True), "forward_features"),
                          torch.from_numpy(primary_images.labels),
                          torch.from_numpy(primary_space(primary_images.features)).float())
    human_key = _key({"set": config.human_set, "limit": config.human_limit, "geometry": config.geometry_humans,
                      "validation": config.validation_limit, "seed": config.seed}, [])
    fcnn_checkpoint, fcnn_key = stage("fcnn", config.fcnn, [scnn_key, human_key], keyed(
        lambda path: train_fcnn(config.fcnn, geometry_side, validation_side, character_side, path, command)[1]))
    fcnn = FusedSimilarity(FcnnConfig(**fcnn_checkpoint["model_config"]))
    fcnn.load_state_dict(fcnn_checkpoint["model"])
    fcnn.eval()
    primary_readings = _readings(scnn, primary_images, primary_space)
    # The 3D-CNN's targets (and the C-MLPs' human pairs, which reuse them) are matched among the primary images
    # that read as their class: the database blends a quarter of another class into some images, and the
    # f-CNN matched FER2013's disgust faces, brows lowered, to disgust images blended with anger that the SCNN
    # reads as anger.
    target_side = replace(character_side, classes=torch.from_numpy(sure_classes(
        primary_images.labels, primary_readings.probabilities, config.rigcnn.target_confidence)))

    def train_rig(path: Path) -> dict:
        humans = _human_images(config.human_set, None, config.human_limit, config.seed)
        human_inputs = network_input(humans.images)
        features = (_from_whole_set(humans, config.human_set) if whole_set else _with_geometry(
            humans, runs_dir / "humans" / f"{config.human_set}-{config.human_limit}-{config.seed}.npz")).features
        examples = _rig_examples(hcnn, fcnn, human_inputs, torch.from_numpy(features).float(), target_side,
                                 primary_images.rigs, mirror=permutation)
        validation_examples = _rig_examples(hcnn, fcnn, validation_inputs,
                                            torch.from_numpy(validation.features).float(), target_side,
                                            primary_images.rigs)
        class_rigs = torch.stack([torch.from_numpy(primary_images.rigs[primary_images.labels == c].mean(0))
                                  for c in range(len(classes))]).float()
        return train_rigcnn(config.rigcnn, hcnn, primary, primary_images.parameters, examples, validation_examples,
                            class_rigs, primary_images.rigs, primary_space(primary_images.features), human_space,
                            path, command)[2]

    permutation = mirror_permutation(primary_images.parameters)
    rig_checkpoint, rig_key = stage("rigcnn", config.rigcnn, [fcnn_key], keyed(train_rig))
    rigcnn = RigCnn(RigCnnConfig.from_dict(rig_checkpoint["model_config"]))
    rigcnn.load_state_dict(rig_checkpoint["model"])
    rigcnn.eval()
    follow = GeometricFollow(FollowConfig(**rig_checkpoint["train_config"]["follow"]), len(primary_images.parameters),
                             len(FEATURES), len(classes))
    follow.load_state_dict(rig_checkpoint["follow"])
    primary_rig = ExpressiveRig(config.expressive, follow,
                                middle_strengths(entries[primary]["keyPoses"], list(primary_images.parameters), classes),
                                classes.index("neutral"))

    held_out = config.scnn.held_out

    @functools.cache
    def human_examples() -> tuple[np.ndarray, np.ndarray]:
        """The primary rigs a C-MLP is given at run time are the 3D-CNN's, fainter than the database's, so it
        also learns from the f-CNN's humans: each human's followed 3D-CNN rig, paired as its best-matching
        primary image is. As many humans per HCNN class as the database has images per class (with repeats
        where a class has fewer: the HCNN rarely answers disgust), so no class's pairs outweigh another's."""
        rigs, matches = _primary_rigs(hcnn, rigcnn, primary_rig, fcnn, geometry_side, target_side,
                                      torch.from_numpy(geometry_humans.features).float())
        drawn = balanced_draw(geometry_side.classes.numpy(), len(primary_images) // len(classes), config.seed)
        return rigs[drawn], matches[drawn]

    cmlps = {}
    for name in database:
        if name == primary:
            continue
        secondary_space = GeometrySpace.for_character(entries[name], models_dir)

        def train_pair(path: Path, name=name, secondary_space=secondary_space) -> dict:
            readings = _readings(scnn, database[name], secondary_space)
            paired = pair_images(primary_readings, readings, seen=name != held_out,
                                 confidence=config.cmlp.pairing_confidence)
            inputs, targets = primary_images.rigs, database[name].rigs[paired]
            if config.cmlp.human_pairs:
                human_rigs, human_matches = human_examples()
                inputs = np.concatenate([inputs, human_rigs])
                targets = np.concatenate([targets, targets[human_matches]])
            model_config = CmlpConfig(primary, name, primary_images.parameters, database[name].parameters)
            return train_cmlp(config.cmlp, model_config, inputs, targets, path, command)[1]

        checkpoint, _ = stage(f"cmlp-{name}", config.cmlp,
                              [scnn_key, database_key, rig_key, config.expressive.as_dict()], keyed(train_pair))
        cmlps[name] = Cmlp(CmlpConfig.from_dict(checkpoint["model_config"]))
        cmlps[name].load_state_dict(checkpoint["model"])
        cmlps[name].eval()
    return TrainedPipeline(hcnn.eval(), scnn, judge, fcnn, rigcnn, primary_rig, cmlps, scnn_checkpoint["characters"],
                           scnn_checkpoint["variants"], {name: images.rest for name, images in database.items()},
                           held_out, human_space, history)


def _hcnn_stage(config: TrainConfig, run: Path, command: str) -> tuple[Hcnn, str]:
    """The HCNN of `run`, trained or resumed to config.epochs first if it is not there yet."""
    checkpoint_path = run / "last.pt"
    if checkpoint_path.is_file():
        checkpoint = load_checkpoint(checkpoint_path)
        if TrainConfig.from_dict(checkpoint["train_config"]) != config:
            raise UserError(f"{checkpoint_path} was trained with another recipe than this pipeline's; move it away "
                            "or pass another --hcnn-run")
        if len(checkpoint["history"]) < config.epochs:
            resume_hcnn(checkpoint_path, run)
    else:
        train_hcnn(config, HcnnConfig(), run, command)
    checkpoint = load_checkpoint(checkpoint_path)
    model = Hcnn(HcnnConfig.from_dict(checkpoint["model_config"]))
    model.load_state_dict(checkpoint["model"])
    digest = hashlib.sha256(checkpoint_path.read_bytes()).hexdigest()
    return model.eval(), digest


@dataclass(frozen=True)
class HumanImages:
    images: np.ndarray  # (N, 48, 48) uint8
    labels: np.ndarray  # (N,) true classes
    features: np.ndarray | None  # (N, F) geometric features, where measured
    index: np.ndarray  # (N,) the images' indices in their data set


def _human_images(name: str, mark: str | None, limit: int | None, seed: int) -> HumanImages:
    """A data set's images (those whose file name has `mark`; `limit` of them at random), without geometry."""
    faces: Faces = load_faces(name)
    index = np.arange(len(faces))
    if mark is not None:
        index = np.flatnonzero(np.char.find(faces.files.astype(str), mark) >= 0)
    if limit is not None:
        index = np.sort(np.random.default_rng(seed).permutation(index)[:limit])
    return HumanImages(faces.images[index], faces.labels[index], None, index)


def _from_whole_set(humans: HumanImages, name: str) -> HumanImages:
    """`humans` (images of data set `name`) with their geometric features, from the whole set's face-mesh points
    (exprgen.geometry.human.face_set_points: measured once, about 8 minutes for FER2013 train, then cached)."""
    return replace(humans, features=geometric_features(face_set_points(name)[humans.index]))


def _with_geometry(humans: HumanImages, cache: Path) -> HumanImages:
    """`humans` with their geometric features, from the face mesh (cached at `cache` for these images: the
    mesh is the slowest part of the human data, about 10 ms a face)."""
    key = hashlib.sha256(humans.images.tobytes()).hexdigest()
    if cache.is_file():
        with np.load(cache) as cached:
            if str(cached["key"]) == key:
                return replace(humans, features=cached["features"])
    features = geometric_features(crop_points(humans.images))
    save_npz(cache, key=key, features=features)
    return replace(humans, features=features)


def _rig_examples(hcnn: Hcnn, fcnn: FusedSimilarity, inputs: torch.Tensor, geometry: torch.Tensor,
                  characters: Side, rigs: np.ndarray, mirror: list[int] | None = None) -> RigExamples:
    """The 3D-CNN's examples from (N, 1, 48, 48) human network inputs and their (N, F) raw geometric
    features: the HCNN's features and class, and the rig of the primary image the f-CNN matches best among
    that class's; with `mirror` (the rig's left-right permutation), every face's mirror image as well."""
    features = batched(hcnn, inputs, "forward_features")
    classes = batched(hcnn, features, "forward_head").argmax(1)
    targets = torch.from_numpy(np.asarray(rigs, dtype=np.float32)[
        best_matches(fcnn, features, characters.features, (classes, characters.classes)).numpy()])
    if mirror is None:
        return RigExamples(features, classes, targets, geometry)
    mirrored = batched(hcnn, inputs.flip(-1), "forward_features")
    return RigExamples(torch.cat([features, mirrored]), classes.repeat(2), torch.cat([targets, targets[:, mirror]]),
                       geometry.repeat(2, 1))


@torch.no_grad()
def _primary_rigs(hcnn: Hcnn, rigcnn: RigCnn, primary_rig: ExpressiveRig, fcnn: FusedSimilarity, humans: Side,
                  characters: Side, geometry: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    """The (N, P) primary rigs the transfer graph gives `humans` (their experts, blended, followed by their
    (N, F) raw `geometry` and intensified) and the (N,) index of the primary image the f-CNN matches best to
    each within its class (the expert's training target)."""
    rigs = primary_rig(rigcnn.forward_head(humans.features), hcnn.forward_head(humans.features), geometry)
    matches = best_matches(fcnn, humans.features, characters.features, (humans.classes, characters.classes))
    return rigs.numpy(), matches.numpy()


def balanced_draw(classes: np.ndarray, per_class: int, seed: int) -> np.ndarray:
    """Indices drawing `per_class` of each class present in (N,) `classes`, with repeats where it has fewer."""
    rng = np.random.default_rng(seed)
    members = [np.flatnonzero(classes == c) for c in np.unique(classes)]
    return np.concatenate([rng.choice(m, per_class, replace=len(m) < per_class) for m in members])


def sure_classes(labels: np.ndarray, probabilities: np.ndarray, confidence: float) -> np.ndarray:
    """(N,) classes of a character's images, -1 for each image the SCNN's (N, classes) `probabilities` do not
    give its class with at least `confidence`; every image of a class none of whose images is read so surely
    keeps its class."""
    sure = probabilities[np.arange(len(labels)), labels] >= confidence
    for c in np.unique(labels):
        members = labels == c
        if not sure[members].any():
            sure[members] = True
    return np.where(sure, labels, -1)


def _readings(scnn: RestRelative, images: CharacterImages, space: GeometrySpace) -> Readings:
    probabilities = torch.softmax(batched(scnn, reader_input(images, rest_relative=True)), 1).numpy()
    return Readings(images.rigs, probabilities, space(images.features))


def _key(config: dict | None, upstream: list | dict) -> str:
    text = json.dumps({"config": config, "upstream": upstream}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()
