"""What the stages train from: the character database, the human images and their geometry, and the trained
networks of the stages before, each made the first time a stage asks for it (a run whose stages are all up
to date builds the database and measures nothing else).

The f-CNN learns from a draw of the training humans whose geometry is measured; the 3D-CNN from every one of
them. The full recipe measures the whole set once (its face-mesh points are cached with the data set) and
both draw from it; the quick one measures its draws (cached under the runs folder).
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from exprgen.caches import save_npz
from exprgen.data.characters import CharacterImages, build_character_database
from exprgen.data.expressions import load_faces
from exprgen.geometry.features import geometric_features
from exprgen.geometry.human import crop_points, face_set_points
from exprgen.geometry.space import GeometrySpace
from exprgen.networks.preprocess import batched, network_input
from exprgen.stages.cmlp import Readings, read_images
from exprgen.stages.fcnn import Side
from exprgen.stages.scnn import reader_input
from exprgen.stages.stage import stage_key
from exprgen_core.manifest import expression_classes, read_manifest

if TYPE_CHECKING:
    from exprgen.stages.pipeline import PipelineConfig

DATA_KEYS = ("database", "variants", "humans", "expressive")
"""What StageInputs.keys holds: the keys of the data (and of the rig's configuration) stages need besides stages."""
HUMAN_VALIDATION_SET = "fer2013-test-equalized"
HUMAN_VALIDATION_MARK = "PublicTest_"  # the HCNN's validation split; PrivateTest stays for the evaluation


@dataclass(frozen=True)
class HumanImages:
    images: np.ndarray  # (N, 48, 48) uint8
    labels: np.ndarray  # (N,) true classes
    features: np.ndarray | None  # (N, F) geometric features, where measured
    index: np.ndarray  # (N,) the images' indices in their data set


class StageInputs:
    """The data of one `exprgen train all` run and the networks its stages have trained so far."""

    def __init__(self, config: PipelineConfig, runs_dir: Path, manifest_path: Path) -> None:
        self.config = config
        self.runs_dir = runs_dir
        self.manifest_path = manifest_path
        self.models_dir = manifest_path.parent
        self.classes = expression_classes(manifest_path)
        self.entries = {entry["name"]: entry for entry in read_manifest(manifest_path)["characters"]}
        self.primary = next(name for name, entry in self.entries.items() if entry["role"] == "primary")
        self.networks: dict[str, object] = {}
        """Each stage's trained network (Stage.from_checkpoint), by stage name, once the pipeline has it."""
        self._shared: dict[str, object] = {}

    def shared(self, name: str, make: Callable[[], object]) -> object:
        """`make()`, made once for every stage that asks for `name` (several stages of one kind)."""
        if name not in self._shared:
            self._shared[name] = make()
        return self._shared[name]

    # ---- the keys the stages' own build on, besides the stages before them (Stage.needs)

    @cached_property
    def keys(self) -> dict[str, str | dict]:
        """DATA_KEYS' keys: the characters' database and training variants (their configuration and the
        characters' files), the humans drawn, and the configuration of the primary's rig."""
        characters = {name: self.entries[name]["sha256"] for name in self.database}
        config = self.config
        return {
            "database": stage_key(asdict(config.database), characters),
            "variants": stage_key(config.variants.as_dict(), characters),
            "humans": stage_key({"set": config.human_set, "limit": config.human_limit,
                                 "geometry": config.geometry_humans, "validation": config.validation_limit,
                                 "seed": config.seed}, []),
            "expressive": config.expressive.as_dict(),
        }

    # ---- the characters

    @cached_property
    def database(self) -> dict[str, CharacterImages]:
        """Every shipped character's expression database (exprgen.data.characters)."""
        return build_character_database(self.config.database, manifest_path=self.manifest_path)

    @cached_property
    def primary_images(self) -> CharacterImages:
        return self.database[self.primary]

    @cached_property
    def primary_space(self) -> GeometrySpace:
        return GeometrySpace.for_character(self.entries[self.primary], self.models_dir)

    @cached_property
    def primary_readings(self) -> Readings:
        """The primary's images as the SCNN reads them."""
        return read_images(self.networks["scnn"], self.primary_images, self.primary_space)

    # ---- the humans

    @cached_property
    def geometry_humans(self) -> HumanImages:
        """The training humans whose geometry is measured (the f-CNN's, and the geometric space's)."""
        config = self.config
        humans = _human_images(config.human_set, None, config.geometry_humans, config.seed + 1)
        return self._with_features(humans, f"{config.human_set}-{config.geometry_humans}.npz")

    def training_humans(self) -> HumanImages:
        """The 3D-CNN's training humans (every one of the set's, or `human_limit` of them), with geometry."""
        config = self.config
        humans = _human_images(config.human_set, None, config.human_limit, config.seed)
        return self._with_features(humans, f"{config.human_set}-{config.human_limit}-{config.seed}.npz")

    @cached_property
    def validation(self) -> HumanImages:
        """FER2013 PublicTest images that score the f-CNN and the 3D-CNN after every epoch."""
        humans = _human_images(HUMAN_VALIDATION_SET, HUMAN_VALIDATION_MARK, self.config.validation_limit,
                               self.config.seed)
        return _with_geometry(humans, self.runs_dir / "humans" / f"validation-{self.config.validation_limit}.npz")

    @cached_property
    def validation_inputs(self) -> torch.Tensor:
        return network_input(self.validation.images)

    @cached_property
    def human_space(self) -> GeometrySpace:
        humans = self.geometry_humans
        return GeometrySpace.human(humans.features, humans.labels, self.classes.index("neutral"))

    # ---- the sides the f-CNN compares (exprgen.stages.fcnn.Side)

    @cached_property
    def geometry_side(self) -> Side:
        """The geometry humans by the HCNN: its features and class, and their standardized geometry."""
        return self._human_side(self.geometry_humans, network_input(self.geometry_humans.images))

    @cached_property
    def validation_side(self) -> Side:
        return self._human_side(self.validation, self.validation_inputs)

    @cached_property
    def character_side(self) -> Side:
        """The primary's images by the SCNN: its features, the images' classes, their standardized geometry."""
        images = self.primary_images
        features = batched(self.networks["scnn"], reader_input(images, rest_relative=True), "forward_features")
        return Side(features, torch.from_numpy(images.labels),
                    torch.from_numpy(self.primary_space(images.features)).float())

    @cached_property
    def target_side(self) -> Side:
        """The primary's images the 3D-CNN's targets (and the C-MLPs' human pairs, which reuse them) are matched
        among: those that read as their class. The database blends a quarter of another class into some
        images, and the f-CNN matched FER2013's disgust faces, brows lowered, to disgust images blended with
        anger that the SCNN reads as anger."""
        classes = sure_classes(self.primary_images.labels, self.primary_readings.probabilities,
                               self.config.rigcnn.target_confidence)
        return replace(self.character_side, classes=torch.from_numpy(classes))

    def _human_side(self, humans: HumanImages, inputs: torch.Tensor) -> Side:
        hcnn = self.networks["hcnn"]
        return Side(batched(hcnn, inputs, "forward_features"), batched(hcnn, inputs).argmax(1),
                    torch.from_numpy(self.human_space(humans.features)).float())

    def _with_features(self, humans: HumanImages, cache_name: str) -> HumanImages:
        if self.config.human_limit is None:
            return _from_whole_set(humans, self.config.human_set)
        return _with_geometry(humans, self.runs_dir / "humans" / cache_name)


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


def _human_images(name: str, mark: str | None, limit: int | None, seed: int) -> HumanImages:
    """A data set's images (those whose file name has `mark`; `limit` of them at random), without geometry."""
    faces = load_faces(name)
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
    # As many meshes as the training has threads: nothing else runs while the stages prepare their data.
    features = geometric_features(crop_points(humans.images, threads=torch.get_num_threads()))
    save_npz(cache, key=key, features=features)
    return replace(humans, features=features)
