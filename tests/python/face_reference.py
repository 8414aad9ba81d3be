"""Python's face-pipeline results for tests/web/face.test.js, which runs this and compares the browser code.

    .venv/bin/python tests/python/face_reference.py OUT_DIR

Writes OUT_DIR/cases.json and, per case, OUT_DIR/NAME.rgba: the RGBA pixels Python decoded, which the
JS test feeds to its pipeline, so the comparison covers the pipeline rather than two image decoders.
Exits 3 with the reason on stderr when ../shared/data is missing.
"""

import json
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).parent))

from face_photos import MissingDataError, faces, photo  # noqa: E402

from exprgen.face.images import load_image  # noqa: E402
from exprgen.face.pipeline import Face, FacePipeline, FacePipelineOptions  # noqa: E402


# The small face's box as pasted: the whole-photo pass misses it, the tiles find it (test_face.py).
SMALL_FACE = (250, 225, 320, 295)


def cases() -> list[tuple[str, Image.Image, FacePipelineOptions, tuple | None]]:
    """(name, photo, options, the box of its face as pasted where the JS test checks it)."""
    first, second = faces(2)
    two_faces = photo([(first, 330, 110, 240, 12.0), (second, 40, 200, 150, 0.0)]).convert("RGBA")
    # Partly transparent: the pipeline composites over black in both languages.
    alpha = np.linspace(96, 255, two_faces.width).astype(np.uint8)[None, :].repeat(two_faces.height, axis=0)
    two_faces.putalpha(Image.fromarray(alpha))
    large = photo([(second, 700, 350, 800, -20.0)], size=(2000, 1500))
    x0, y0, x1, _ = SMALL_FACE
    small = photo([(first, x0, y0, x1 - x0, 0.0)])
    blank = Image.linear_gradient("L").resize((320, 240)).convert("RGB")
    return [
        ("two-faces-rgba", two_faces, FacePipelineOptions(landmarks=True, equalize=True), None),
        ("large-colour", large, FacePipelineOptions(landmarks=True, crop_size=64, grayscale=False), None),
        ("small-face", small, FacePipelineOptions(landmarks=True), SMALL_FACE),
        ("no-face", blank, FacePipelineOptions(), None),
    ]


def face_json(face: Face | None) -> dict | None:
    """A Face with the field names and shapes of the JS pipeline's result."""
    if face is None:
        return None
    crop = face.crop
    return {
        "box": list(face.box),
        "score": face.score,
        "count": face.count,
        "keypoints": face.keypoints.tolist(),
        "crop": {"data": crop.ravel().tolist(), "width": crop.shape[1], "height": crop.shape[0],
                 "channels": 1 if crop.ndim == 2 else crop.shape[2]},
        "cropMatrix": face.crop_matrix.tolist(),
        "landmarks": None if face.landmarks is None else face.landmarks.tolist(),
    }


def js_options(options: FacePipelineOptions) -> dict:
    return {"cropSize": options.crop_size, "grayscale": options.grayscale, "equalize": options.equalize,
            "landmarks": options.landmarks, "minScore": options.min_score, "nmsThreshold": options.nms_threshold,
            "tiles": options.tiles}


def main(out_dir: Path) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, image, options, pasted in cases():
        with tempfile.TemporaryDirectory() as scratch:
            path = Path(scratch) / f"{name}.png"
            image.save(path)
            pixels = load_image(path)
        (out_dir / f"{name}.rgba").write_bytes(pixels.tobytes())
        with FacePipeline(options) as pipeline:
            expected = face_json(pipeline.detect(pixels))
        written.append({"name": name, "width": pixels.shape[1], "height": pixels.shape[0],
                        "pixels": f"{name}.rgba", "options": js_options(options), "expected": expected,
                        "pasted": pasted})
    (out_dir / "cases.json").write_text(json.dumps(written))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: face_reference.py OUT_DIR")
    try:
        main(Path(sys.argv[1]))
    except MissingDataError as error:
        print(f"face_reference.py: {error}", file=sys.stderr)
        sys.exit(3)
