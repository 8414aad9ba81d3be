"""ExprGen's expression network beside @vladmandic/face-api's, on the same test images in one run.

Four test sets, each given to both models as that model takes it (the same images to both: up to
`--per-set` of each, an equal share per class where the set has enough, since face-api takes about 0.4 s a
crop in Chromium's JavaScript here):

- `fer2013-test`: FER2013 PublicTest + PrivateTest as published (48x48 gray crops; ExprGen equalizes them as
  it does every input, face-api gets them as they are);
- `ckplus-test`: CK+'s held-out subjects (exprgen.data.expressions.ckplus_held_out; ExprGen trains on the
  others, face-api's training data is its own);
- `effectnet-test`: the in-the-wild colour test split (ExprGen reads its 48x48 gray decoding, face-api the
  112x112 colour original);
- `photos`: faces of effectnet-test staged as users' photos (StagedPhoto: placed in a 640x480 frame on a
  plain background, scaled, turned, dimmed and recompressed), through each model's whole pipeline: ExprGen's
  face pipeline (BlazeFace, alignment, the HCNN, as `exprgen transfer`) and face-api's tiny face detector
  with its expression net. A photo where no face is found counts as wrong; the table also gives how many
  faces each pipeline found, and ExprGen's misses and bad alignments by scale, turn and light.

face-api is a yardstick only: never trained on, distilled from or ensembled with. It runs in headless
Chromium (benchmarks/face_api_expressions.mjs); ExprGen in onnxruntime. The images are research data: they
are written to a temporary folder for the run and removed after it.

    .venv/bin/python benchmarks/hcnn_vs_face_api.py [--per-set 700] [--photos 350] [--model PATH] [--json PATH]

face-api's answers are kept in var/benchmarks/ by image content (they depend on nothing of ExprGen's), so a run
for another ExprGen network (`--model`, a candidate exported with exprgen.networks.export.export_onnx) asks
face-api only about images it has not answered.
"""

import argparse
import hashlib
import io
import json
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageEnhance

from exprgen_core import paths
from exprgen_core.manifest import expression_classes
from exprgen.data.expressions import Faces, load_faces
from exprgen.face.pipeline import FacePipeline, FacePipelineOptions
from exprgen.networks.evaluate import onnx_logits

RUNNER = Path(__file__).with_name("face_api_expressions.mjs")
EFFECTNET_ARCHIVE = paths.SHARED_DATA_DIR / "effectnet" / "test.tar.gz"
FRAME = (640, 480)
MISALIGNED = 0.25
"""A face whose eyes and mouth land further than this share of its eye distance from where they belong."""
SEED = 0
PEER_CACHE = paths.REPO_ROOT / "var" / "benchmarks" / "face-api-predictions.json"


@dataclass(frozen=True)
class StagedPhoto:
    """How one face was staged: its side in pixels, turn in degrees, light (1 = as it was), JPEG quality."""

    side: int
    turn: float
    light: float
    quality: int
    centre: tuple[float, float]

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "StagedPhoto":
        """Sides 60 to 300 px (log-uniform: a face across a room to a selfie), turns up to 30 degrees, light
        0.3 to 1, quality 30 to 90, anywhere the face stays whole in the frame."""
        side = int(round(np.exp(rng.uniform(np.log(60), np.log(300)))))
        reach = side * 0.71  # half the diagonal: the turned square stays inside the frame
        centre = (rng.uniform(reach, FRAME[0] - reach), rng.uniform(reach, FRAME[1] - reach))
        return cls(side, float(rng.uniform(-30, 30)), float(rng.uniform(0.3, 1.0)), int(rng.integers(30, 91)),
                   centre)

    def matrix(self, source_side: int) -> np.ndarray:
        """(2, 3): source-face pixels to photo pixels (scale, turn about the face's centre, move)."""
        scale = self.side / source_side
        angle = np.deg2rad(self.turn)
        cos, sin = scale * np.cos(angle), scale * np.sin(angle)
        half = source_side / 2
        return np.array([[cos, -sin, self.centre[0] - (cos * half - sin * half)],
                         [sin, cos, self.centre[1] - (sin * half + cos * half)]])

    def render(self, face: Image.Image, background: tuple[int, int, int]) -> bytes:
        """The JPEG of the face staged in a plain FRAME-sized photo."""
        layer = face.convert("RGBA").resize((self.side, self.side), Image.Resampling.BICUBIC)
        layer = layer.rotate(-self.turn, Image.Resampling.BICUBIC, expand=True)  # PIL turns anticlockwise
        photo = Image.new("RGB", FRAME, background)
        photo.paste(layer, (int(round(self.centre[0] - layer.width / 2)),
                            int(round(self.centre[1] - layer.height / 2))), layer)
        photo = ImageEnhance.Brightness(photo).enhance(self.light)
        out = io.BytesIO()
        photo.save(out, "JPEG", quality=self.quality)
        return out.getvalue()


def sample(faces: Faces, count: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of up to `count` faces, as even a share per class as the set allows, sorted."""
    by_class = [rng.permutation(np.flatnonzero(faces.labels == c)) for c in np.unique(faces.labels)]
    # One of each class in turn, until a class runs out; then the others go on.
    dealt = [members[turn] for turn in range(max(map(len, by_class))) for members in by_class if turn < len(members)]
    return np.sort(np.array(dealt[:count], dtype=np.int64))


def effectnet_originals(files: np.ndarray) -> list[bytes]:
    """The 112x112 colour JPEGs of effectnet-test's entries `files`, from its tarball."""
    with tarfile.open(EFFECTNET_ARCHIVE) as tar:
        return [tar.extractfile(str(file)).read() for file in files]


def reference_keypoints(pipeline: FacePipeline, face: Image.Image) -> np.ndarray | None:
    """(6, 2) keypoints in the source face's pixels, from the face upright at twice its size in a plain frame:
    where the staged photo's keypoints belong once mapped by its matrix."""
    side = face.width
    canvas = Image.new("RGB", (side * 4, side * 4), (128, 128, 128))
    canvas.paste(face.convert("RGB").resize((side * 2, side * 2), Image.Resampling.BICUBIC), (side, side))
    found = pipeline.detect(np.asarray(canvas))
    return None if found is None else (found.keypoints - side) / 2


def exprgen_photos(pipeline: FacePipeline, jpegs: list[bytes], stagings: list[StagedPhoto],
                   sources: list[Image.Image], model: Path) -> dict:
    """ExprGen's pipeline on the staged photos of the faces `sources`: predicted class (-1 without a face) and
    alignment error."""
    errors, crops = [], []
    for jpeg, staging, source in zip(jpegs, stagings, sources):
        face = pipeline.detect(np.asarray(Image.open(io.BytesIO(jpeg)).convert("RGB")))
        crops.append(None if face is None else face.crop)
        reference = None if face is None else reference_keypoints(pipeline, source)
        if reference is None:
            errors.append(None)
            continue
        matrix = staging.matrix(source.width)
        expected = reference @ matrix[:, :2].T + matrix[:, 2]  # (6, 2) photo pixels
        eyes = np.linalg.norm(expected[0] - expected[1])
        errors.append(float(np.linalg.norm(face.keypoints[[0, 1, 3]] - expected[[0, 1, 3]], axis=1).mean() / eyes))
    found = [i for i, crop in enumerate(crops) if crop is not None]
    classes = np.full(len(jpegs), -1)
    if found:
        classes[found] = onnx_logits(model, np.stack([crops[i] for i in found])).argmax(1)
    return {"predicted": classes, "alignment": errors}


def face_api(items: list[dict], folder: Path, classes: tuple[str, ...], cache_path: Path) -> dict:
    """face-api's probabilities per item id (None: no face found), from its runner in Chromium. Its answers
    are kept in `cache_path` by image content and mode (they depend on nothing of ExprGen's), so a run after
    ExprGen's network changed asks face-api only about images it has not seen."""
    version = json.loads((paths.REPO_ROOT / "node_modules/@vladmandic/face-api/package.json").read_text())["version"]
    cache = json.loads(cache_path.read_text()) if cache_path.is_file() else {}
    if cache.get("peer") != f"@vladmandic/face-api {version}" or cache.get("classes") != list(classes):
        cache = {"peer": f"@vladmandic/face-api {version}", "classes": list(classes), "predictions": {}}

    def key(item: dict) -> str:
        return f"{item['mode']} {hashlib.sha256(Path(item['path']).read_bytes()).hexdigest()}"

    keys = {item["id"]: key(item) for item in items}
    missing = [item for item in items if keys[item["id"]] not in cache["predictions"]]
    if missing:
        listing, out = folder / "list.json", folder / "face-api.json"
        listing.write_text(json.dumps({"classes": list(classes), "items": missing}))
        subprocess.run(["node", str(RUNNER), "--images", str(listing), "--out", str(out)], check=True)
        answers = json.loads(out.read_text())
        cache["backend"] = answers["backend"]
        cache["predictions"].update({keys[i]: p for i, p in answers["predictions"].items()})
        cache_path.parent.mkdir(parents=True, exist_ok=True)
        partial = cache_path.with_suffix(".partial")
        partial.write_text(json.dumps(cache))
        partial.replace(cache_path)
    print(f"face-api answered {len(missing)} images, {len(items) - len(missing)} from {cache_path}")
    return {"peer": cache["peer"], "backend": cache["backend"],
            "predictions": {i: cache["predictions"][k] for i, k in keys.items()}}


def table(name: str, labels: np.ndarray, columns: dict[str, np.ndarray], classes: tuple[str, ...]) -> dict:
    """Prints one set's accuracy per model, overall and per class; returns the same as JSON."""
    result = {"images": int(len(labels)), "models": {}}
    print(f"\n{name}: {len(labels)} images")
    print(f"{'':>22} {'all':>6} " + " ".join(f"{c[:8]:>8}" for c in classes))
    for model, predicted in columns.items():
        per_class = {c: (float((predicted[labels == i] == i).mean()) if (labels == i).any() else None)
                     for i, c in enumerate(classes)}
        overall = float((predicted == labels).mean())
        result["models"][model] = {"accuracy": overall, "perClass": per_class}
        cells = " ".join(f"{'-':>8}" if a is None else f"{100 * a:8.1f}" for a in per_class.values())
        print(f"{model:>22} {100 * overall:6.1f} {cells}")
    return result


def breakdown(stagings: list[StagedPhoto], found: np.ndarray, errors: list, correct: np.ndarray) -> dict:
    """ExprGen's photos by staging: faces found, aligned within MISALIGNED, and read right, per band."""
    bands = {
        "side < 100 px": [s.side < 100 for s in stagings],
        "side 100-180 px": [100 <= s.side < 180 for s in stagings],
        "side >= 180 px": [s.side >= 180 for s in stagings],
        "turn < 10 deg": [abs(s.turn) < 10 for s in stagings],
        "turn 10-20 deg": [10 <= abs(s.turn) < 20 for s in stagings],
        "turn >= 20 deg": [abs(s.turn) >= 20 for s in stagings],
        "light < 0.5": [s.light < 0.5 for s in stagings],
        "light >= 0.5": [s.light >= 0.5 for s in stagings],
        "quality < 50": [s.quality < 50 for s in stagings],
    }
    misaligned = np.array([e is not None and e > MISALIGNED for e in errors])
    print(f"\nExprGen's pipeline on the photos, by staging (misaligned: keypoints off by > {MISALIGNED} of the "
          "eye distance)")
    print(f"{'':>16} {'photos':>7} {'found':>7} {'misaligned':>11} {'right':>7}")
    out = {}
    for band, members in bands.items():
        members = np.array(members)
        count = int(members.sum())
        row = {"photos": count, "found": float(found[members].mean()),
               "misaligned": float(misaligned[members].sum() / max(found[members].sum(), 1)),
               "right": float(correct[members].mean())}
        out[band] = row
        print(f"{band:>16} {count:7d} {100 * row['found']:6.1f}% {100 * row['misaligned']:10.1f}% "
              f"{100 * row['right']:6.1f}%")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-set", type=int, default=700, help="crops per test set (default %(default)s)")
    parser.add_argument("--photos", type=int, default=350, help="staged photos, from effectnet-test (default "
                        "%(default)s, an equal share per class)")
    parser.add_argument("--model", type=Path, default=paths.MODELS_DIR / "hcnn.onnx",
                        help="ExprGen's expression network (default %(default)s)")
    parser.add_argument("--json", type=Path, help="also write the figures here")
    args = parser.parse_args()
    classes = expression_classes()
    model = args.model
    if not model.is_file():
        sys.exit(f"hcnn_vs_face_api.py: {model} is missing; run `exprgen export hcnn`")
    rng = np.random.default_rng(SEED)
    every_effectnet = load_faces("effectnet-test")
    fer, ckplus, effectnet = (faces.subset(sample(faces, args.per_set, rng)) for faces in (
        load_faces("fer2013-test"), load_faces("ckplus-test"), every_effectnet))
    chosen = sample(every_effectnet, args.photos, rng)
    originals = effectnet_originals(effectnet.files)
    stagings = [StagedPhoto.draw(rng) for _ in chosen]
    backgrounds = [tuple(int(v) for v in rng.integers(40, 220, 3)) for _ in chosen]
    faces = [Image.open(io.BytesIO(original)) for original in effectnet_originals(every_effectnet.files[chosen])]
    jpegs = [staging.render(face, background) for staging, face, background in zip(stagings, faces, backgrounds)]
    with tempfile.TemporaryDirectory(prefix="exprgen-peer-") as temporary:
        folder = Path(temporary)
        items = []

        def add(set_name: str, index: int, data: bytes, suffix: str, mode: str) -> None:
            path = folder / f"{set_name}-{index}{suffix}"
            path.write_bytes(data)
            items.append({"id": f"{set_name}/{index}", "path": str(path), "mode": mode})

        def png(pixels: np.ndarray) -> bytes:
            out = io.BytesIO()
            Image.fromarray(pixels).save(out, "PNG")
            return out.getvalue()

        for i, image in enumerate(fer.images):
            add("fer2013-test", i, png(image), ".png", "crop")
        for i, image in enumerate(ckplus.images):
            add("ckplus-test", i, png(image), ".png", "crop")
        for i, original in enumerate(originals):
            add("effectnet-test", i, original, ".jpg", "crop")
        for i, jpeg in enumerate(jpegs):
            add("photos", i, jpeg, ".jpg", "photo")
        peer = face_api(items, folder, classes, PEER_CACHE)

    def peer_classes(set_name: str, count: int) -> np.ndarray:
        probabilities = [peer["predictions"][f"{set_name}/{i}"] for i in range(count)]
        return np.array([-1 if p is None else int(np.argmax(p)) for p in probabilities])

    with FacePipeline(FacePipelineOptions()) as pipeline:
        photos = exprgen_photos(pipeline, jpegs, stagings, faces, model)
    photo_labels = every_effectnet.labels[chosen]
    print(f"ExprGen {model.name} (onnxruntime) beside {peer['peer']} ({peer['backend']} in Chromium)")
    results = {"peer": peer["peer"], "backend": peer["backend"], "sets": {}}
    for name, faces_of_set in (("fer2013-test", fer), ("ckplus-test", ckplus), ("effectnet-test", effectnet)):
        ours = onnx_logits(model, faces_of_set.images).argmax(1)
        results["sets"][name] = table(name, faces_of_set.labels, {
            "ExprGen": ours, "face-api": peer_classes(name, len(faces_of_set))}, classes)
    peer_photos = peer_classes("photos", len(chosen))
    results["sets"]["photos"] = table("photos (no face found counts as wrong)", photo_labels, {
        "ExprGen": photos["predicted"], "face-api": peer_photos,
        "ExprGen on its crops": onnx_logits(model, every_effectnet.images[chosen]).argmax(1)}, classes)
    found = photos["predicted"] >= 0
    results["sets"]["photos"]["found"] = {"ExprGen": float(found.mean()), "face-api": float((peer_photos >= 0).mean())}
    print(f"faces found: ExprGen {100 * found.mean():.1f}%, face-api {100 * (peer_photos >= 0).mean():.1f}%")
    results["photoStaging"] = breakdown(stagings, found, photos["alignment"], photos["predicted"] == photo_labels)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
