"""Milliseconds per face of the transfer (models/transfer.onnx: expression and every character's rig) and of
the geometric baseline, batch 1, one thread.

    .venv/bin/python benchmarks/transfer_latency.py [--runs 100] [--faces 40]

Prints the transfer graph alone, the SCNN reading one character crop, and the baseline's least-squares fit
per character (on real FER2013 test faces' landmarks, which the fit's iteration count depends on).
"""

import argparse
import time

from exprgen.data.expressions import load_faces
from exprgen.geometry.features import geometric_features
from exprgen.geometry.human import crop_points
from exprgen_core.paths import MODELS_DIR
from exprgen.transfer.baseline import geometric_baseline
from exprgen.transfer.runtime import TransferNetworks
# benchmarks/ is on sys.path when this runs as a script.
from face_pipeline import timing


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=100, help="timed runs per network figure (default %(default)s)")
    parser.add_argument("--faces", type=int, default=40, help="faces the baseline fits (default %(default)s)")
    args = parser.parse_args()
    networks = TransferNetworks.load(MODELS_DIR, threads=1)
    faces = load_faces("fer2013-test").images
    crop = faces[:1]
    features = geometric_features(crop_points(faces[:args.faces]))
    print(f"ms per face, median (fastest) of {args.runs} runs, batch 1, one thread")
    print(f"transfer graph (expression + {len(networks.rig_outputs)} rigs), with equalization: "
          f"{timing(lambda: networks.transfer(crop, features[:1]), args.runs)}")
    print(f"SCNN on one character crop and its rest crop, with equalization: "
          f"{timing(lambda: networks.perceive(crop, networks.primary), args.runs)}")
    for name, retargeter in geometric_baseline(networks.manifest, MODELS_DIR).items():
        began = time.perf_counter()
        retargeter.fit(features)
        per_face = (time.perf_counter() - began) / len(features) * 1000
        print(f"geometric baseline, {name} ({retargeter.parameter_count} parameters): {per_face:.1f} ms per face "
              f"(mean of {len(features)} faces)")


if __name__ == "__main__":
    main()
