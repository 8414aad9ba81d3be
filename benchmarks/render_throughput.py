"""Images per second of batch rendering (`exprgen render --rigs`), at 128 x 128 by default.

Renders random rigs of a character through `CharacterRenderer.render` (frames, read back, PNG-encoded:
what the batch command does before writing files) and prints the figure, with the viewer's look
(antialiased) and without antialiasing. Target: at least 50 images a second on a 2-core machine.

    .venv/bin/python benchmarks/render_throughput.py [--character mira] [--size 128] [--count 256] [--rounds 3]
"""

import argparse
import json
import os
import statistics
import time

import numpy as np

from exprgen_core import paths
from exprgen.render.renderer import CharacterRenderer


def random_rigs(parameters: list[str], count: int, seed: int = 0) -> list[dict[str, float]]:
    """Rigs like a data set's: every parameter set, most of them low."""
    rng = np.random.default_rng(seed)
    return [dict(zip(parameters, map(float, rng.beta(0.6, 1.8, len(parameters))))) for _ in range(count)]


def measure(character: str, size: int, count: int, rounds: int, antialias: bool) -> list[float]:
    """Images per second of each round."""
    manifest = json.loads(paths.MANIFEST_PATH.read_text())
    entry = next(entry for entry in manifest["characters"] if entry["name"] == character)
    rigs = random_rigs([parameter["name"] for parameter in entry["parameters"]], count)
    rates = []
    with CharacterRenderer(antialias=antialias) as renderer:
        renderer.render(character, rigs[:16], size)  # warm-up: load, compile shaders
        for _ in range(rounds):
            started = time.perf_counter()
            pngs = renderer.render(character, rigs, size)
            rates.append(len(pngs) / (time.perf_counter() - started))
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--character", default="mira")
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--count", type=int, default=256, help="images per round")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    # Other work on the machine slows software WebGL down; the load average says how quiet it was.
    load = ", ".join(f"{value:.2f}" for value in os.getloadavg())
    print(f"{args.character}, {args.size}x{args.size}, {args.rounds} x {args.count} random rigs; {os.cpu_count()} CPUs, load {load}")
    for antialias in (True, False):
        rates = measure(args.character, args.size, args.count, args.rounds, antialias)
        look = "antialiased (the viewer's look)" if antialias else "no antialiasing (--no-antialias)"
        rounds = " ".join(f"{rate:.1f}" for rate in rates)
        print(f"  {look:36s} best {max(rates):5.1f} images/s, median {statistics.median(rates):5.1f} (rounds: {rounds})")


if __name__ == "__main__":
    main()
