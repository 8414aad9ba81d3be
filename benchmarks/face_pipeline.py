"""Milliseconds per face of the face pipeline in onnxruntime: batch 1, one thread (intra_op_num_threads=1).

Prints the median and the fastest run, for photos of a few sizes with one face: the detector network alone,
detection (letterbox, network, decoding), detection plus alignment (what FacePipeline.detect does by
default) and with the 468 landmarks; and FacePipeline.detect on the same photo without its face, which
runs the whole-photo pass and then every zoomed tile (the most one photo costs).
The face is a test image of ../shared/data (research-only, read in place), pasted onto a plain photo.
Issue 3's budget: at most 5 ms per face for the detector plus the expression network.

    .venv/bin/python benchmarks/face_pipeline.py [--runs 200]
"""

import argparse
import io
import statistics
import sys
import tarfile
import time

import numpy as np
from PIL import Image

from exprgen_core import paths
from exprgen.face.pipeline import FacePipeline, FacePipelineOptions
from exprgen.face.warp import as_rgb

FACE_ARCHIVE = paths.SHARED_DIR / "data" / "effectnet" / "test.tar.gz"
SIZES = ((640, 480), (1280, 720), (4032, 3024))
BACKGROUND = (96, 112, 128)


def test_photo(width: int, height: int) -> np.ndarray:
    """RGBA pixels of a plain photo with one face filling 40% of its height."""
    if not FACE_ARCHIVE.is_file():
        sys.exit(f"face_pipeline.py: needs {FACE_ARCHIVE} (the research data sets beside the checkout)")
    with tarfile.open(FACE_ARCHIVE) as tar:
        face = Image.open(io.BytesIO(tar.extractfile("joy/0.jpg").read())).convert("RGB")
    side = int(height * 0.4)
    canvas = Image.new("RGB", (width, height), BACKGROUND)
    canvas.paste(face.resize((side, side), Image.BICUBIC), (width // 2, height // 4))
    return np.asarray(canvas.convert("RGBA"))


def timing(run, runs: int) -> str:
    """The median and the fastest run in ms, as "median (fastest)": the fastest shows what a busy machine hides."""
    run()  # warm-up
    times = []
    for _ in range(runs):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return f"{1000 * statistics.median(times):.2f} ({1000 * min(times):.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="timed runs per figure (median; default %(default)s)")
    runs = parser.parse_args().runs

    with FacePipeline(FacePipelineOptions(threads=1)) as plain, \
            FacePipeline(FacePipelineOptions(threads=1, landmarks=True)) as full:
        network_input = np.zeros((1, 3, 128, 128), dtype=np.float32)
        network = timing(lambda: plain.detector.session.run(None, {"input": network_input}), runs)
        print(f"ms per face, batch 1, one thread, median (fastest) of {runs} runs")
        print(f"detector network alone: {network}")
        print(f"{'photo':>10}  {'detection':>13}  {'+ alignment':>13}  {'+ landmarks':>13}  {'no face, tiles':>14}")
        for width, height in SIZES:
            pixels = test_photo(width, height)
            if plain.detect(pixels) is None:
                sys.exit(f"face_pipeline.py: no face found in the {width}x{height} test photo")
            rgb = as_rgb(pixels)
            detection = timing(lambda: plain.detector.detect(rgb), runs)
            aligned = timing(lambda: plain.detect(pixels), runs)
            landmarks = timing(lambda: full.detect(pixels), runs)
            blank = np.full_like(pixels, 255)
            blank[..., :3] = BACKGROUND
            tiles = timing(lambda: plain.detect(blank), runs)
            print(f"{width:>5}x{height:<4}  {detection:>13}  {aligned:>13}  {landmarks:>13}  {tiles:>14}")


if __name__ == "__main__":
    main()
