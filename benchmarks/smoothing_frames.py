"""Frames for benchmarks/rig_smoothing.mjs: a face held still, then a change of expression, as a camera sees
them, made from the in-the-wild test set (never committed).

    .venv/bin/python benchmarks/smoothing_frames.py OUT_DIR [--frames N]

Writes OUT_DIR/still-K.rgba (N frames of a neutral face, each with the sensor noise and the shake of a
hand-held camera: Gaussian noise of 4 grey levels and the face moved by up to 2 pixels) and
OUT_DIR/step-K.rgba (N frames of that face, then N of a joyful one, likewise), 640x480 RGBA, and OUT_DIR/frames.json
listing them. Exits 3 with the reason on stderr when ../shared/data is missing.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent.parent / "tests" / "python"))

from face_photos import MissingDataError, labelled_face, photo  # noqa: E402

SIZE = (640, 480)
NOISE_GREY_LEVELS = 4.0
SHAKE_PIXELS = 2


def frame(face, rng: np.random.Generator) -> bytes:
    dx, dy = rng.integers(-SHAKE_PIXELS, SHAKE_PIXELS + 1, size=2)
    pixels = np.asarray(photo([(face, 190 + int(dx), 100 + int(dy), 250, 0.0)], size=SIZE), dtype=np.float32)
    noisy = np.clip(pixels + rng.normal(0.0, NOISE_GREY_LEVELS, pixels.shape), 0, 255).astype(np.uint8)
    alpha = np.full(noisy.shape[:2] + (1,), 255, dtype=np.uint8)
    return np.concatenate([noisy, alpha], axis=2).tobytes()


def main(out_dir: Path, count: int) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    held, changed = labelled_face("neutral"), labelled_face("joy")
    rng = np.random.default_rng(0)
    listing = {"width": SIZE[0], "height": SIZE[1], "still": [], "step": []}
    for name, sequence in (("still", [held] * count), ("step", [held] * count + [changed] * count)):
        for k, face in enumerate(sequence):
            path = out_dir / f"{name}-{k}.rgba"
            path.write_bytes(frame(face, rng))
            listing[name].append(path.name)
    (out_dir / "frames.json").write_text(json.dumps(listing))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--frames", type=int, default=30)
    arguments = parser.parse_args()
    try:
        main(arguments.out_dir, arguments.frames)
    except MissingDataError as error:
        print(error, file=sys.stderr)
        sys.exit(3)
