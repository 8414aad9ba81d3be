"""Python's transfer results for tests/web/transfer.test.js, which runs this and compares the browser code.

    .venv/bin/python tests/python/transfer_reference.py OUT_DIR MODELS_DIR

Takes a few 48x48 gray crops (FER2013 test images as they are, and the face pipeline's aligned crop of a
photo) with their face-mesh landmarks (the crop's own for FER2013, the photo's for the photo), runs
TransferNetworks.transfer and perceive on them with MODELS_DIR's networks, and writes OUT_DIR/cases.json (with
each case's landmarks and geometric features) and, per case, OUT_DIR/NAME.gray: the crop's bytes, which the JS
test feeds to ExpressionTransfer with the landmarks. Exits 3 with the reason on stderr when ../shared/data is
missing, 2 when MODELS_DIR has no transfer networks.
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))

from face_photos import MissingDataError, data_images, faces, photo  # noqa: E402

from exprgen_core.errors import UserError  # noqa: E402
from exprgen.face.pipeline import FacePipeline, FacePipelineOptions  # noqa: E402
from exprgen.geometry.human import CropLandmarker  # noqa: E402
from exprgen.transfer.rigs import face_geometry  # noqa: E402
from exprgen.transfer.runtime import TransferNetworks  # noqa: E402


def crops() -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, (48, 48) uint8 crop, not equalized, (468, 3) landmarks) triples."""
    # Every 1700th by sorted name: spread over the class folders.
    fer = [np.asarray(image.convert("L")) for image in data_images("fer2013/test.tar.gz", 4, every=1700)]
    with CropLandmarker() as landmarker:
        fer_landmarks = [landmarker.landmarks(np.repeat(crop[..., None], 3, axis=2)) for crop in fer]
    with FacePipeline(FacePipelineOptions(landmarks=True)) as pipeline:
        face = pipeline.detect(np.asarray(photo([(faces(1)[0], 200, 90, 260, 8.0)])))
    if face is None:
        raise RuntimeError("transfer_reference.py: the face pipeline found no face in the test photo")
    return [*((f"fer2013-{index}", crop, points) for index, (crop, points) in enumerate(zip(fer, fer_landmarks))),
            ("photo-crop", face.crop, face.landmarks)]


BOLDER = 1.5
"""An expressiveness past the trained strength, for the rigs under "bolder"."""


def main(out_dir: Path, models_dir: Path) -> None:
    torch.set_num_threads(1)
    out_dir.mkdir(parents=True, exist_ok=True)
    cases = crops()
    networks = TransferNetworks.load(models_dir)
    batch = np.stack([crop for _, crop, _ in cases])  # (N, 48, 48)
    geometry = np.concatenate([face_geometry(landmarks) for _, _, landmarks in cases])  # (N, features)
    transfer = networks.transfer(batch, geometry)
    bolder = networks.transfer(batch, geometry, BOLDER)
    perceived = networks.perceive(batch, networks.primary)  # read against the primary's rest pose
    written = []
    for index, (name, crop, landmarks) in enumerate(cases):
        (out_dir / f"{name}.gray").write_bytes(crop.tobytes())
        written.append({
            "name": name,
            "crop": f"{name}.gray",
            "width": crop.shape[1],
            "height": crop.shape[0],
            "landmarks": np.asarray(landmarks).tolist(),
            "geometry": geometry[index].tolist(),
            "transfer": {
                "expression": dict(zip(networks.classes, transfer.expression[index].tolist())),
                "rigs": {character: dict(zip(networks.parameters[character], rig[index].tolist()))
                         for character, rig in transfer.rigs.items()},
            },
            "bolder": {character: dict(zip(networks.parameters[character], rig[index].tolist()))
                       for character, rig in bolder.rigs.items()},
            "perceive": {"expression": dict(zip(networks.classes, perceived[index].tolist()))},
        })
    (out_dir / "cases.json").write_text(json.dumps(written))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: transfer_reference.py OUT_DIR MODELS_DIR")
    try:
        main(Path(sys.argv[1]), Path(sys.argv[2]))
    except MissingDataError as error:
        print(f"transfer_reference.py: {error}", file=sys.stderr)
        sys.exit(3)
    except UserError as error:
        print(f"transfer_reference.py: {error}", file=sys.stderr)
        sys.exit(2)
