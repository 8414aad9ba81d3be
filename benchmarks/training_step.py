"""Seconds per HCNN training step (batch 50: augmentation, forward, backward, SGD step) on this CPU, in
float32 and in bfloat16 autocast, what a 50-epoch run of FER2013's train split would take at that rate, the
multiply-adds a second that rate means, and how many epochs fit in issue 3's 45-minute budget.

Training runs in bfloat16 only where the CPU computes it natively (exprgen.networks.fit.training_dtype);
this shows why, and what the HCNN's 45-minute budget (issue 3) means on the machine at hand.

    .venv/bin/python benchmarks/training_step.py [--threads 2] [--steps 30] [--depths 1,1,1,1] [--size 32]
"""

import argparse
import statistics
import time

import torch
import torch.nn.functional as F

from exprgen.networks.augment import AugmentConfig, augment_with_flips
from exprgen.networks.fit import native_bf16, train_step
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.networks.train import TrainConfig

FER2013_TRAIN_IMAGES = 28_709
BUDGET_SECONDS = 45 * 60  # issue 3: the whole HCNN training in 45 minutes on this machine's CPU


def cross_entropy(logits: torch.Tensor, labels: torch.Tensor) -> tuple[torch.Tensor, float]:
    """fit_epochs' Loss shape: the loss and no score (the benchmark times steps, not learning)."""
    return F.cross_entropy(logits, labels), 0.0


def step_seconds(model_config: HcnnConfig, dtype: torch.dtype, steps: int, batch_size: int,
                 size: int | None = None) -> float:
    """Median seconds of `steps` training steps on random images, after three warm-up steps; with `size`,
    on crops scaled to size x size (progressive resizing's small epochs)."""
    torch.manual_seed(0)
    model = Hcnn(model_config).to(memory_format=torch.channels_last).train()
    optimizer = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9)
    images = torch.rand(batch_size, 1, model_config.image_size, model_config.image_size)
    labels = torch.randint(0, model_config.num_classes, (batch_size,))
    generator = torch.Generator().manual_seed(0)
    times = []
    for step in range(steps + 3):
        began = time.perf_counter()
        x, _ = augment_with_flips(images, AugmentConfig(), generator, size)
        train_step(model, optimizer, x, labels, cross_entropy, dtype)
        if step >= 3:
            times.append(time.perf_counter() - began)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2, help="torch threads (default %(default)s, the recipe's)")
    parser.add_argument("--steps", type=int, default=30, help="timed steps per figure (default %(default)s)")
    parser.add_argument("--depths", default=None,
                        help="stride-1 convolutions per stage, comma-separated (default: HcnnConfig's)")
    parser.add_argument("--size", type=int, default=None,
                        help="train on crops scaled to this side (TrainConfig.small_size; default: 48, the model's)")
    parser.add_argument("--float32-only", action="store_true", help="skip the bfloat16 figure")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model_config = HcnnConfig(depths=tuple(int(d) for d in args.depths.split(","))) if args.depths else HcnnConfig()
    recipe = TrainConfig()
    steps_per_epoch = FER2013_TRAIN_IMAGES // recipe.batch_size
    print(f"CPU capability {torch.backends.cpu.get_cpu_capability()}, native bfloat16: {native_bf16()}; "
          f"{args.threads} threads, depths {model_config.depths}, crops {args.size or model_config.image_size}px, "
          f"batch {recipe.batch_size}, median of {args.steps}")
    # A training step is about three forward passes: the forward, and the backward's input and weight gradients.
    step_multiply_adds = 3 * recipe.batch_size * Hcnn(model_config).multiply_adds(args.size)
    for dtype in (torch.float32,) if args.float32_only else (torch.float32, torch.bfloat16):
        seconds = step_seconds(model_config, dtype, args.steps, recipe.batch_size, args.size)
        run = seconds * steps_per_epoch * recipe.epochs / 60
        budget_epochs = BUDGET_SECONDS / seconds / steps_per_epoch
        print(f"{str(dtype).removeprefix('torch.'):>9}: {seconds:.3f} s a step, {steps_per_epoch * seconds:.0f} s "
              f"an epoch, {run:.0f} min for {recipe.epochs} epochs (without validation); "
              f"{step_multiply_adds / seconds / 1e9:.0f} billion multiply-adds a second; "
              f"{budget_epochs:.1f} epochs fit in {BUDGET_SECONDS // 60} minutes")


if __name__ == "__main__":
    main()
