"""The SGD loop every image network trains with (HCNN, SCNN, 3D-CNN): repeatable epochs, a learning rate
set per step, bfloat16 autocast where the CPU has it, progress bars, a checkpoint after every epoch.

    history = fit_epochs(model, optimizer, plan, images, targets, loss, validate, history, save)

Every epoch reseeds its shuffling, augmentation and dropout from (seed, epoch), so a resumed run draws what
an uninterrupted one would have.
"""

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from exprgen_core.errors import UserError
from exprgen.stages.augment import AugmentConfig, augment_with_flips


def native_bf16() -> bool:
    """Whether this CPU computes bfloat16 in hardware (Intel AMX or AVX512-BF16).

    Elsewhere torch emulates bfloat16, and autocast makes training slower, not faster: on an AMD EPYC with
    AVX2 only, one HCNN training step (batch 50, two threads) took 2.1 s in bfloat16 against 0.18 s in float32
    (benchmarks/training_step.py).
    """
    probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")  # torch.cpu's own capability checks
    return any(getattr(torch.cpu, probe, lambda: False)() for probe in probes)


def training_dtype(bf16: bool) -> torch.dtype:
    """The dtype the forward and backward passes run in: bfloat16 if asked for and native here, else float32."""
    return torch.bfloat16 if bf16 and native_bf16() else torch.float32


def cosine_rate(lr: float, epoch: float, epochs: int, warmup_epochs: float) -> float:
    """A linear warm-up over `warmup_epochs`, then a cosine decay to 0 at `epochs` (epoch may be fractional)."""
    if epoch < warmup_epochs:
        return lr * epoch / warmup_epochs
    progress = (epoch - warmup_epochs) / max(epochs - warmup_epochs, 1e-9)
    return lr * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))


@dataclass(frozen=True)
class EpochPlan:
    """What fit_epochs needs of a training configuration."""

    epochs: int
    batch_size: int
    seed: int
    bf16: bool
    """bfloat16 autocast where the CPU has it natively (training_dtype)."""
    augment: AugmentConfig
    learning_rate: Callable[[float], float]
    """Learning rate at a fractional epoch."""
    small_size: int | None = None
    small_epochs: int = 0
    """Progressive resizing: the first `small_epochs` epochs train on crops scaled to small_size x small_size
    (augment_with_flips' `size`), the rest at the images' own size."""

    def image_size(self, epoch: int) -> int | None:
        """The side epoch `epoch` (from 0) trains at; None: the images' own."""
        return self.small_size if epoch < self.small_epochs else None


@dataclass(frozen=True)
class SgdRecipe:
    """SGD with momentum and weight decay on a warm-up-then-cosine schedule: how the networks that start from
    the HCNN's weights train (the SCNN, the 3D-CNN)."""

    epochs: int = 8
    batch_size: int = 50
    lr: float = 0.01
    """A fifth of the HCNN's: the convolutions start trained (the paper lowers the rate for every later
    network)."""
    warmup_epochs: float = 0.5
    momentum: float = 0.9
    weight_decay: float = 5e-4
    bf16: bool = True
    seed: int = 0
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def plan(self) -> EpochPlan:
        return EpochPlan(self.epochs, self.batch_size, self.seed, self.bf16, self.augment,
                         lambda epoch: cosine_rate(self.lr, epoch, self.epochs, self.warmup_epochs))

    def optimizer(self, model: torch.nn.Module) -> torch.optim.SGD:
        return torch.optim.SGD(model.parameters(), lr=self.lr, momentum=self.momentum, weight_decay=self.weight_decay)

    def as_dict(self) -> dict:
        return asdict(self)


Loss = Callable[[torch.Tensor, torch.Tensor], tuple[torch.Tensor, float]]
"""(outputs, targets) -> (the loss to minimise, a score summed over the batch: correct answers, say)."""


def train_step(model: torch.nn.Module, optimizer: torch.optim.Optimizer, x: torch.Tensor, y: torch.Tensor,
               loss: Loss, dtype: torch.dtype) -> tuple[float, float]:
    """One SGD step on the batch (x, y), the forward pass in `dtype` (training_dtype); the model is taken to be
    in channels_last (fit_epochs puts it there). Returns the loss and the loss's score for the batch."""
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype == torch.bfloat16):
        outputs = model(x.contiguous(memory_format=torch.channels_last))
    value, score = loss(outputs.float(), y)
    optimizer.zero_grad(set_to_none=True)
    value.backward()
    optimizer.step()
    return value.item(), score


def fit_epochs(
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    plan: EpochPlan,
    images: torch.Tensor,
    targets: torch.Tensor,
    loss: Loss,
    validate: Callable[[], dict],
    history: list[dict],
    save: Callable[[list[dict]], None],
    mirror_targets: Callable[[torch.Tensor], torch.Tensor] | None = None,
    score_name: str = "train_score",
) -> list[dict]:
    """Train from epoch len(history) to plan.epochs on (N, C, H, W) `images` and their (N, ...) `targets`.

    `mirror_targets` maps the targets of mirrored images (a rig's left and right swapped); without it
    targets are taken to be the same for a face and its mirror (an expression class). After each epoch
    `validate()` gives the metrics recorded beside loss, train score and time, and `save(history)` writes
    the checkpoint. The loss's score, averaged over the epoch's images, is recorded as `score_name`. Returns
    the history, one entry per epoch.
    """
    # channels_last: oneDNN's convolutions run about 1.5x faster on this layout (in place: the optimizer
    # keeps the same parameter objects).
    model.to(memory_format=torch.channels_last)
    steps = len(images) // plan.batch_size  # the last partial batch is dropped: BN wants full batches
    if steps == 0:
        raise UserError(f"{len(images)} training images are fewer than one batch of {plan.batch_size}")
    seconds = history[-1]["seconds"] if history else 0.0
    dtype = training_dtype(plan.bf16)
    if plan.bf16 and dtype != torch.bfloat16:
        tqdm.write("training in float32: this CPU has no native bfloat16 (AMX or AVX512-BF16), and emulated "
                   "bfloat16 would be ten times slower")
    for epoch in range(len(history), plan.epochs):
        began = time.perf_counter()
        generator = torch.Generator().manual_seed(plan.seed * 100_003 + epoch)
        torch.manual_seed(plan.seed * 100_003 + epoch)  # dropout
        order = torch.randperm(len(images), generator=generator)
        model.train()
        total_loss, total_score = 0.0, 0.0
        bar = tqdm(range(steps), desc=f"epoch {epoch + 1}/{plan.epochs}", unit=" batch", leave=False)
        for step in bar:
            batch = order[step * plan.batch_size:(step + 1) * plan.batch_size]
            x, mirrored = augment_with_flips(images[batch], plan.augment, generator, plan.image_size(epoch))
            y = targets[batch]
            if mirror_targets is not None:
                y = torch.where(mirrored.view(-1, *[1] * (y.ndim - 1)), mirror_targets(y), y)
            for group in optimizer.param_groups:
                group["lr"] = plan.learning_rate(epoch + step / steps)
            value, score = train_step(model, optimizer, x, y, loss, dtype)
            total_loss += value
            total_score += score
            if step % 20 == 0:
                bar.set_postfix(loss=f"{total_loss / (step + 1):.3f}", lr=f"{optimizer.param_groups[0]['lr']:.4f}")
        metrics = validate()
        seconds += time.perf_counter() - began
        history.append({
            "epoch": epoch + 1,
            "loss": round(total_loss / steps, 4),
            score_name: round(total_score / (steps * plan.batch_size), 4),
            **{key: round(value, 4) for key, value in metrics.items()},
            "seconds": round(seconds, 1),
        })
        shown = ", ".join(f"{key.replace('_', ' ')} {value:.3f}" for key, value in history[-1].items()
                          if key not in ("epoch", "seconds"))
        tqdm.write(f"epoch {epoch + 1}/{plan.epochs}: {shown}, {seconds:.0f} s")
        save(history)
    return history


def split(count: int, validation_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of a random (train, validation) split of `count` items."""
    order = np.random.default_rng(seed).permutation(count)
    cut = int(round(count * validation_fraction))
    return np.sort(order[cut:]), np.sort(order[:cut])
