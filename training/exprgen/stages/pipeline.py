"""`exprgen train all`: every stage from the data in ../shared to the networks in models/, in order.

    hcnn -> scnn, judge -> fcnn -> rigcnn -> cmlp-<secondary> (each secondary) -> export (exprgen.transfer.export)

Each stage is a file of this package (exprgen.stages.stage.Stage: its configuration, what it needs, how it
trains, how its network is rebuilt from its checkpoint); the data they train from is StageInputs'. Each
stage's checkpoint records a key of its configuration and of everything it needs; a rerun loads the stages
whose key still matches and trains from the first that changed or never finished, so an interrupted
`exprgen train all` goes on where it stopped. The HCNN stage is `exprgen train hcnn`'s, resumed epoch by
epoch.
"""

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from exprgen.characters.variants import VariantConfig
from exprgen.data.characters import CharacterDatabaseConfig
from exprgen.geometry.space import GeometrySpace
from exprgen.networks.cmlp import Cmlp
from exprgen.networks.expressive import ExpressiveConfig, ExpressiveRig
from exprgen.networks.fcnn import FusedSimilarity
from exprgen.networks.hcnn import Hcnn
from exprgen.networks.rigcnn import RigCnn
from exprgen.networks.scnn import RestRelative
from exprgen.stages.cmlp import CmlpStage, CmlpTrainConfig
from exprgen.stages.fcnn import FcnnStage, FcnnTrainConfig
from exprgen.stages.hcnn import HcnnStage, TrainConfig
from exprgen.stages.inputs import StageInputs
from exprgen.stages.rigcnn import RigCnnStage, RigTrainConfig
from exprgen.stages.scnn import JudgeStage, ScnnStage, ScnnTrainConfig
from exprgen.stages.stage import Stage
from exprgen_core.paths import MANIFEST_PATH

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
            scnn=replace(ScnnTrainConfig(), epochs=3, lr=0.03),
            judge=replace(ScnnTrainConfig.judge(), epochs=4),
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


def stages(config: PipelineConfig, inputs: StageInputs) -> list[Stage]:
    """Every stage in training order: each after the stages it needs."""
    secondaries = [name for name, entry in inputs.entries.items() if entry["role"] == "secondary"]
    return [HcnnStage(config.hcnn), ScnnStage(config.scnn), JudgeStage(config.judge), FcnnStage(config.fcnn),
            RigCnnStage(config.rigcnn), *(CmlpStage(config.cmlp, name) for name in secondaries)]


def train_all(config: PipelineConfig, runs_dir: Path, command: str,
              manifest_path: Path = MANIFEST_PATH) -> TrainedPipeline:
    """Run (or load) every stage; each one's checkpoints go to runs_dir/<stage>/last.pt."""
    inputs = StageInputs(config, runs_dir, manifest_path)
    keys, checkpoints = {}, {}
    for stage in stages(config, inputs):
        path = runs_dir / stage.name / "last.pt"
        key = stage.key([keys[name] if name in keys else inputs.keys[name] for name in stage.needs])
        checkpoint = stage.finished(path, key)
        if checkpoint is None:
            checkpoint = stage.run(inputs, path, command, key)
        else:
            tqdm.write(f"{stage.name}: up to date ({path})")
        keys[stage.name] = stage.output_key(path, key)
        checkpoints[stage.name] = checkpoint
        inputs.networks[stage.name] = stage.from_checkpoint(checkpoint, inputs)
    networks, rig = inputs.networks, inputs.networks["rigcnn"]
    return TrainedPipeline(
        networks["hcnn"], networks["scnn"], networks["judge"], networks["fcnn"], rig.rigcnn, rig.primary_rig,
        {name.removeprefix("cmlp-"): network for name, network in networks.items() if name.startswith("cmlp-")},
        checkpoints["scnn"]["characters"], checkpoints["scnn"]["variants"],
        {name: images.rest for name, images in inputs.database.items()}, config.scnn.held_out, inputs.human_space,
        {name: checkpoint["history"] for name, checkpoint in checkpoints.items()})
