"""Seconds per HCNN training step (batch 50: augmentation, forward, backward, SGD step) on this CPU, in
float32 and in bfloat16 autocast, at each side the recipe (TrainConfig) trains at; what its run of FER2013's
train split would take at those rates, the multiply-adds a second they mean, and how many epochs at each side
fit in issue 3's 45-minute budget.

Training runs in bfloat16 only where the CPU computes it natively (exprgen.stages.fit.training_dtype);
this shows why, and what the HCNN's 45-minute budget (issue 3) means on the machine at hand.

    .venv/bin/python benchmarks/training_step.py [--threads 2] [--steps 30] [--depths 1,1,1,1] [--size 48]
"""

import argparse
import statistics
import time
from collections import Counter

import torch
import torch.nn.functional as F

from exprgen.stages.augment import AugmentConfig, augment_with_flips
from exprgen.stages.fit import native_bf16, train_step
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.stages.hcnn import TrainConfig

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
                        help="time every epoch at this side instead of the recipe's (TrainConfig.small_size)")
    parser.add_argument("--float32-only", action="store_true", help="skip the bfloat16 figure")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model_config = HcnnConfig(depths=tuple(int(d) for d in args.depths.split(","))) if args.depths else HcnnConfig()
    recipe = TrainConfig()
    steps_per_epoch = FER2013_TRAIN_IMAGES // recipe.batch_size
    plan = recipe.plan()
    # {side: epochs}: what each epoch of the recipe trains at (its small epochs' side, else the model's).
    sides = Counter(args.size or plan.image_size(epoch) or model_config.image_size for epoch in range(plan.epochs))
    print(f"CPU capability {torch.backends.cpu.get_cpu_capability()}, native bfloat16: {native_bf16()}; "
          f"{args.threads} threads, depths {model_config.depths}, batch {recipe.batch_size}, median of "
          f"{args.steps}; {recipe.epochs} epochs: "
          + ", ".join(f"{epochs} at {side}x{side}" for side, epochs in sides.items()))
    for dtype in (torch.float32,) if args.float32_only else (torch.float32, torch.bfloat16):
        run_seconds = 0.0
        for side, epochs in sides.items():
            seconds = step_seconds(model_config, dtype, args.steps, recipe.batch_size, side)
            run_seconds += seconds * steps_per_epoch * epochs
            # A training step is about three forward passes: the forward, and the input and weight gradients.
            step_multiply_adds = 3 * recipe.batch_size * Hcnn(model_config).multiply_adds(side)
            print(f"{str(dtype).removeprefix('torch.'):>9} at {side}x{side}: {seconds:.3f} s a step, "
                  f"{steps_per_epoch * seconds:.0f} s an epoch; {step_multiply_adds / seconds / 1e9:.0f} billion "
                  f"multiply-adds a second; {BUDGET_SECONDS / seconds / steps_per_epoch:.1f} epochs fit in "
                  f"{BUDGET_SECONDS // 60} minutes")
        print(f"{str(dtype).removeprefix('torch.'):>9}: {run_seconds / 60:.0f} min for the {recipe.epochs} epochs "
              "(without validation)")


if __name__ == "__main__":
    main()
