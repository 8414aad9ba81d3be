"""Seconds per HCNN training step (batch 50: augmentation, forward, backward, SGD step) on this CPU, in
float32 and in bfloat16 autocast, and what a 50-epoch run of FER2013's train split would take at that rate.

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
from exprgen.networks.fit import native_bf16
from exprgen.networks.hcnn import Hcnn, HcnnConfig
from exprgen.networks.train import TrainConfig

FER2013_TRAIN_IMAGES = 28_709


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
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype == torch.bfloat16):
            logits = model(x.contiguous(memory_format=torch.channels_last))
        loss = F.cross_entropy(logits.float(), labels)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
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
    for dtype in (torch.float32,) if args.float32_only else (torch.float32, torch.bfloat16):
        seconds = step_seconds(model_config, dtype, args.steps, recipe.batch_size, args.size)
        run = seconds * steps_per_epoch * recipe.epochs / 60
        print(f"{str(dtype).removeprefix('torch.'):>9}: {seconds:.3f} s a step, {steps_per_epoch * seconds:.0f} s "
              f"an epoch, {run:.0f} min for {recipe.epochs} epochs (without validation)")


if __name__ == "__main__":
    main()
