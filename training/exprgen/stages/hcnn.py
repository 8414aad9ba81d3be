"""The HCNN stage: SGD with momentum as in the paper, resumable from checkpoints that carry their config.

    result = train_hcnn(TrainConfig(), HcnnConfig(), out_dir)   # writes out_dir/last.pt after every epoch
    result = resume_hcnn(out_dir / "last.pt", out_dir)          # continues where that run stopped

Runs are repeatable (exprgen.stages.fit): every epoch reseeds its shuffling, augmentation and dropout from
(seed, epoch), so a resumed run draws what an uninterrupted one would have. In `exprgen train all` the
HCNN is the first stage (HcnnStage), resumed epoch by epoch; the stages after it build on its checkpoint's
digest, so any retraining of it trains them again.
"""

import hashlib
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from exprgen.checkpoints import load_checkpoint, save_checkpoint
from exprgen.data.expressions import Faces, load_faces
from exprgen_core.errors import UserError
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.networks.preprocess import equalize, to_tensor
from exprgen.stages.augment import AugmentConfig
from exprgen.stages.fit import EpochPlan, cosine_rate, fit_epochs
from exprgen.stages.stage import Stage

STAGE = "hcnn"
# Kaggle's protocol for FER2013: PublicTest is the validation split (watched while training), PrivateTest the
# test split. Evaluation reports both and the union.
VALIDATION_SET = "fer2013-test-equalized"
VALIDATION_MARK = "PublicTest_"
EVAL_BATCH = 500


@dataclass(frozen=True)
class TrainConfig:
    """How to train; the default is the CPU recipe (see models/MODEL_CARD.md), TrainConfig.paper() the paper's."""

    epochs: int = 30
    batch_size: int = 50
    lr: float = 0.05
    momentum: float = 0.9
    weight_decay: float = 5e-4
    schedule: str = "cosine"
    """"step": lr divided by 10 every `step_epochs` (the paper); "cosine": linear warm-up over
    `warmup_epochs`, then a cosine decay to 0 at the last step, which gets further in a short budget."""
    step_epochs: int = 10
    warmup_epochs: float = 1.0
    label_smoothing: float = 0.0
    small_size: int | None = 32
    small_epochs: int = 30
    """Progressive resizing: the first `small_epochs` epochs train on crops scaled to small_size x small_size,
    the rest at the model's 48x48. The network is convolutional up to its global average pool, so the same
    weights read either size, and a step costs about (small_size / 48)^2 of a full one. The recipe trains
    every epoch at 32x32 and the network reads at 36 (HcnnConfig.read_size): on a 2-core CPU more epochs at
    32 beat fewer at 48 by 2.6 points, and a 48x48 finish set the network back (models/MODEL_CARD.md)."""
    bf16: bool = True
    """Run the forward and backward passes in bfloat16 (autocast; weights and optimizer stay float32) where
    the CPU has it natively (AMX or AVX512-BF16: about 1.5x faster there); elsewhere in float32, since
    emulated bfloat16 is ten times slower (exprgen.stages.fit.training_dtype)."""
    train_sets: tuple[str, ...] = ("fer2013-train", "effectnet-train", "ckplus-train", "ckplus-train-sequences")
    """What the HCNN learns from (keys of exprgen.data.expressions.FACE_SETS): web faces (FER2013), in-the-wild
    colour faces read in gray (the effectnet set), and posed lab faces of CK+'s training subjects."""
    train_limit: int | None = None
    """Train on this many images only, drawn at random: the quick mode."""
    validation_limit: int | None = None
    seed: int = 0
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self) -> None:
        if self.schedule not in ("step", "cosine"):
            raise UserError(f"schedule must be 'step' or 'cosine', not {self.schedule!r}")
        if self.epochs < 1 or self.batch_size < 1 or self.lr <= 0:
            raise UserError(f"epochs, batch size and learning rate must be positive: {self.epochs}, "
                            f"{self.batch_size}, {self.lr}")
        if self.small_epochs and not self.small_size:
            raise UserError(f"small_epochs {self.small_epochs} needs a small_size to train those epochs at")

    @classmethod
    def paper(cls) -> "TrainConfig":
        """Section 4.1: lr 0.001, divided by 10 every 10 epochs (SGD, momentum 0.9, wd 5e-4, batch 50)."""
        return cls(epochs=50, lr=0.001, schedule="step", step_epochs=10, small_size=None, small_epochs=0)

    @classmethod
    def quick(cls) -> "TrainConfig":
        """A small subset for the test suite, at the recipe's 32x32: well above chance (34% on PublicTest,
        where the commonest class is 25%) in 90 seconds on one thread of an AMD EPYC without native bfloat16
        (`exprgen train hcnn --quick`, the whole command; at 48x48 it took 2.8 minutes there)."""
        return cls(epochs=6, small_epochs=6, lr=0.05, train_sets=("fer2013-train",), train_limit=4000,
                   validation_limit=1000)

    def learning_rate(self, epoch: float) -> float:
        """The learning rate at a fractional epoch (epoch 2.5 = halfway through the third epoch)."""
        if self.schedule == "step":
            return self.lr * 0.1 ** math.floor(epoch / self.step_epochs)
        return cosine_rate(self.lr, epoch, self.epochs, self.warmup_epochs)

    def plan(self) -> EpochPlan:
        """What fit_epochs needs of this recipe (as SgdRecipe.plan for the later networks)."""
        return EpochPlan(self.epochs, self.batch_size, self.seed, self.bf16, self.augment, self.learning_rate,
                         self.small_size, self.small_epochs)

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> "TrainConfig":
        values = dict(values)
        values["augment"] = AugmentConfig(**values["augment"])
        values["train_sets"] = tuple(values["train_sets"])
        return cls(**values)


@dataclass
class TrainResult:
    model: Hcnn
    checkpoint: Path
    history: list[dict]
    """One entry per epoch: epoch, loss, train_accuracy, validation_accuracy, seconds (cumulative)."""


def train_hcnn(config: TrainConfig, model_config: HcnnConfig, out_dir: Path, command: str = "") -> TrainResult:
    """Train an HCNN from scratch; out_dir/last.pt is written after every epoch. `command` is recorded in the
    checkpoint (and from there in the manifest) as the way to make this model again."""
    torch.manual_seed(config.seed)  # the initial weights
    model = Hcnn(model_config)
    optimizer = _optimizer(model, config)
    return _train(model, optimizer, config, [], out_dir, command)


def resume_hcnn(checkpoint_path: Path, out_dir: Path, epochs: int | None = None) -> TrainResult:
    """Go on with the run that wrote `checkpoint_path`, with its configuration, to its planned epoch count or
    to `epochs` (more than it planned extends the learning-rate schedule to the new total)."""
    checkpoint = load_checkpoint(checkpoint_path, STAGE)
    config = TrainConfig.from_dict(checkpoint["train_config"])
    if epochs is not None:
        config = replace(config, epochs=epochs)
    history = checkpoint["history"]
    if len(history) >= config.epochs:
        raise UserError(f"{checkpoint_path} has already trained {len(history)} epochs; pass --epochs above that "
                        "to go on")
    model = Hcnn(HcnnConfig.from_dict(checkpoint["model_config"]))
    model.load_state_dict(checkpoint["model"])
    optimizer = _optimizer(model, config)
    optimizer.load_state_dict(checkpoint["optimizer"])
    return _train(model, optimizer, config, history, out_dir, checkpoint["command"])


def _optimizer(model: Hcnn, config: TrainConfig) -> torch.optim.SGD:
    return torch.optim.SGD(model.parameters(), lr=config.lr, momentum=config.momentum,
                           weight_decay=config.weight_decay)


def _train(model: Hcnn, optimizer: torch.optim.SGD, config: TrainConfig, history: list[dict], out_dir: Path,
           command: str) -> TrainResult:
    """The epochs from len(history) to config.epochs."""
    if config.small_size and config.small_size % model.config.size_multiple:
        raise UserError(f"small_size {config.small_size} must halve {len(model.config.widths) - 1} times, as the "
                        f"model's stages do (a multiple of {model.config.size_multiple})")
    train, validation = training_data(config)
    images, labels = to_tensor(train.images), torch.from_numpy(train.labels)
    validation_images, validation_labels = to_tensor(validation.images), torch.from_numpy(validation.labels)
    out_dir.mkdir(parents=True, exist_ok=True)
    checkpoint_path = out_dir / "last.pt"
    plan = config.plan()

    def loss(logits: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, float]:
        value = F.cross_entropy(logits, y, label_smoothing=config.label_smoothing)
        return value, float((logits.argmax(1) == y).sum())

    def validate() -> dict:
        return {"validation_accuracy": accuracy(predict(model, validation_images), validation_labels)}

    def save(history: list[dict]) -> None:
        save_checkpoint(checkpoint_path, STAGE, {
            "model_config": model.config.as_dict(),
            "train_config": config.as_dict(),
            "model": model.state_dict(),
            "optimizer": optimizer.state_dict(),
            "history": history,
            "command": command,
        })

    history = fit_epochs(model, optimizer, plan, images, labels, loss, validate, history, save,
                         score_name="train_accuracy")
    return TrainResult(model, checkpoint_path, history)


def training_data(config: TrainConfig) -> tuple[Faces, Faces]:
    """The equalized training images and the validation images (FER2013 PublicTest)."""
    sets = [load_faces(name) for name in config.train_sets]
    train = Faces(
        np.concatenate([s.images for s in sets]),
        np.concatenate([s.labels for s in sets]),
        np.concatenate([s.files for s in sets]),
    )
    validation = load_faces(VALIDATION_SET).where_file_contains(VALIDATION_MARK)
    rng = np.random.default_rng(config.seed)
    if config.train_limit is not None:
        train = train.subset(rng.permutation(len(train))[:config.train_limit])
    if config.validation_limit is not None:
        validation = validation.subset(rng.permutation(len(validation))[:config.validation_limit])
    return (
        Faces(equalize(train.images), train.labels, train.files),
        Faces(equalize(validation.images), validation.labels, validation.files),
    )


@torch.no_grad()
def predict(model: Hcnn, images: torch.Tensor) -> torch.Tensor:
    """(N, 1, H, W) inputs -> (N, classes) float32 logits, in evaluation mode (the model is left so)."""
    model.eval()
    return torch.cat([model(images[i:i + EVAL_BATCH]) for i in range(0, len(images), EVAL_BATCH)])


def accuracy(logits: torch.Tensor, labels: torch.Tensor) -> float:
    return float((logits.argmax(1) == labels).float().mean())


def model_from_checkpoint(path: Path) -> tuple[Hcnn, dict]:
    """The trained model (in evaluation mode) and the checkpoint it came from."""
    checkpoint = load_checkpoint(path, STAGE)
    return HcnnStage.network(checkpoint), checkpoint


class HcnnStage(Stage):
    """`exprgen train all`'s first stage: trained, or resumed to its planned epochs, in its runs folder."""

    name = STAGE

    def finished(self, path: Path, key: str) -> dict | None:
        if not path.is_file():
            return None
        checkpoint = load_checkpoint(path, STAGE)
        if TrainConfig.from_dict(checkpoint["train_config"]) != self.config:
            raise UserError(f"{path} was trained with another recipe than this pipeline's; move it away or pass "
                            "another --runs")
        return checkpoint if len(checkpoint["history"]) >= self.config.epochs else None

    def run(self, inputs, path: Path, command: str, key: str) -> dict:
        return self.train(inputs, path, command)

    def train(self, inputs, path: Path, command: str) -> dict:
        if path.is_file():
            resume_hcnn(path, path.parent)
        else:
            train_hcnn(self.config, HcnnConfig(), path.parent, command)
        return load_checkpoint(path, STAGE)

    def output_key(self, path: Path, key: str) -> str:
        return hashlib.sha256(path.read_bytes()).hexdigest()

    def from_checkpoint(self, checkpoint: dict, inputs) -> Hcnn:
        return self.network(checkpoint)

    @staticmethod
    def network(checkpoint: dict) -> Hcnn:
        """The HCNN of a checkpoint, in evaluation mode."""
        model = Hcnn(HcnnConfig.from_dict(checkpoint["model_config"]))
        model.load_state_dict(checkpoint["model"])
        return model.eval()
