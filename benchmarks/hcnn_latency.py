"""Milliseconds per face of the expression network (models/hcnn.onnx) in onnxruntime: batch 1, one thread.

Prints the classifier alone (the network, then with equalization and scaling of a 48x48 crop) and, when
the face detector is in models/ (`exprgen face convert`), the two networks together and the whole photo
path (detection, alignment, equalization, classifier) on test photos of a few sizes, one face each
(benchmarks/face_pipeline.py's photos and timing). Issue 3's budget: at most 5 ms per face for the
detector plus the expression network.

    .venv/bin/python benchmarks/hcnn_latency.py [--runs 200] [--model PATH]

`--model` times another classifier graph (a candidate exported with exprgen.networks.export.export_onnx:
input `input`, output `logits`) in place of the manifest's.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import onnxruntime

from exprgen_core import paths
from exprgen.data.expressions import load_faces
from exprgen.face.networks import DETECTOR
from exprgen.networks.export import INPUT_NAME, NETWORK_NAME, OUTPUT_NAME
from exprgen.networks.preprocess import equalize, to_tensor
# benchmarks/ is on sys.path when this runs as a script: the face pipeline benchmark's photos and timing.
from face_pipeline import SIZES, test_photo, timing


def classifier_session(model: Path | None) -> onnxruntime.InferenceSession:
    if model is None:
        manifest = json.loads(paths.MANIFEST_PATH.read_text())
        entries = [n for n in manifest.get("networks", []) if n["name"] == NETWORK_NAME]
        if not entries:
            sys.exit("hcnn_latency.py: models/manifest.json has no hcnn network; run `exprgen export hcnn`")
        model = paths.MODELS_DIR / entries[0]["file"]
    if not model.is_file():
        sys.exit(f"hcnn_latency.py: {model} does not exist")
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    options.inter_op_num_threads = 1
    return onnxruntime.InferenceSession(str(model), options, providers=["CPUExecutionProvider"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200, help="timed runs per figure (default %(default)s)")
    parser.add_argument("--model", type=Path, help="a classifier graph to time instead of models/hcnn.onnx")
    args = parser.parse_args()
    runs = args.runs
    session = classifier_session(args.model)

    def classify(crop: np.ndarray) -> np.ndarray:
        return session.run([OUTPUT_NAME], {INPUT_NAME: to_tensor(equalize(crop[None])).numpy()})[0]

    crop = load_faces("fer2013-test").images[0]  # a raw test face, equalized by classify() as a photo crop is
    network_input = to_tensor(equalize(crop[None])).numpy()
    network = timing(lambda: session.run([OUTPUT_NAME], {INPUT_NAME: network_input}), runs)
    whole = timing(lambda: classify(crop), runs)
    print(f"ms per face, median (fastest) of {runs} runs, batch 1, one thread")
    print(f"classifier network alone: {network}; with equalization and scaling of the 48x48 crop: {whole}")

    if not (paths.MODELS_DIR / DETECTOR.file).is_file():
        print(f"detector {DETECTOR.file} not in models/: run `exprgen face convert` for the photo path")
        return
    from exprgen.face.pipeline import FacePipeline, FacePipelineOptions

    with FacePipeline(FacePipelineOptions(threads=1, equalize=True)) as pipeline:
        detector_input = np.zeros((1, 3, 128, 128), dtype=np.float32)
        both = timing(lambda: (pipeline.detector.session.run(None, {DETECTOR.input_name: detector_input}),
                               session.run([OUTPUT_NAME], {INPUT_NAME: network_input})), runs)
        print(f"detector network + classifier network: {both}")
        print("the whole photo path, from decoded pixels:")
        print(f"{'photo':>10}  {'detect + align':>16}  {'+ classifier':>16}")
        for width, height in SIZES:
            pixels = test_photo(width, height)
            if pipeline.detect(pixels) is None:
                sys.exit(f"hcnn_latency.py: no face found in the {width}x{height} test photo")
            detected = timing(lambda: pipeline.detect(pixels), runs)
            total = timing(lambda: session.run(
                [OUTPUT_NAME], {INPUT_NAME: to_tensor(pipeline.detect(pixels).crop[None]).numpy()}), runs)
            print(f"{width:>5}x{height:<4}  {detected:>16}  {total:>16}")


if __name__ == "__main__":
    main()
