"""`exprgen transfer`, `exprgen perceive`, `exprgen evaluate transfer`, `readability` and `avatars`.

    exprgen transfer photo.jpg --json       # expression and every character's rig
    exprgen transfer face.png --face-crop   # an aligned face crop as research sets ship them
    exprgen transfer photo.jpg --method geometric
    exprgen perceive render.png --json      # the SCNN's reading of a character render
    exprgen evaluate transfer               # reports/transfer/
    exprgen evaluate readability            # reports/readability/: blind sheets, continuity (--score: names)
    exprgen evaluate avatars                # reports/avatars/: the ARKit head and the VRM read as the face?
"""

import argparse
import json
from pathlib import Path

import numpy as np

from exprgen_core.vocabulary import METHODS
from exprgen_core.errors import UserError
from exprgen_core.paths import MODELS_DIR, REPORTS_DIR



def add_transfer_commands(commands: argparse._SubParsersAction) -> None:
    """Register `exprgen transfer` and `exprgen perceive`."""
    transfer = commands.add_parser("transfer", help="a human face's expression and every character's rig",
                                   description="For each photo: the largest face, its expression and the rig of "
                                   "every character that shows it.")
    transfer.add_argument("images", nargs="+", type=Path, metavar="IMAGE", help="JPEG, PNG, WebP, GIF or BMP files")
    transfer.add_argument("--json", action="store_true",
                          help='one JSON object a line: {"file", "face", "expression", "rigs"} or {"file", "error"}')
    transfer.add_argument("--face-crop", action="store_true",
                          help="the images are already aligned face crops (as FER2013's 48x48): skip detection")
    transfer.add_argument("--method", choices=METHODS, default="exprgen",
                          help="exprgen: the networks (default); geometric: the least-squares baseline that only "
                          "matches the face's shape")
    transfer.add_argument("--expressiveness", type=float, default=1.0,
                          help="how strongly the characters show the expression: 1 (default) the trained "
                          "strength, 0.5 half as strong, 2 twice (clipped to each rig's range); exprgen method only")
    transfer.add_argument("--pose-map", type=Path, action="append", default=[], metavar="MAP",
                          help="a pose map saved in the viewer for a rig of your own: its rig is printed too, "
                          "under the map's file name (without .json); repeatable; exprgen method only")
    transfer.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    transfer.set_defaults(run=_transfer)

    perceive = commands.add_parser("perceive", help="which expression a character render reads as (the SCNN)",
                                   description="The SCNN's reading of character images as `exprgen render` "
                                   "draws them (square, the character's own view).")
    perceive.add_argument("images", nargs="+", type=Path, metavar="IMAGE", help="square renders of one character")
    perceive.add_argument("--character", default=None,
                          help="whose renders they are: their face crop, and the rest pose the SCNN reads them "
                          "against (default: the primary character)")
    perceive.add_argument("--reader", choices=("scnn", "judge"), default="scnn",
                          help="scnn (default), or the evaluation's independent judge")
    perceive.add_argument("--json", action="store_true", help='one JSON object a line: {"file", "expression"}')
    perceive.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    perceive.set_defaults(run=_perceive)


def add_evaluate_transfer(evaluate: argparse._SubParsersAction) -> None:
    parser = evaluate.add_parser("transfer", help="perceptual agreement, consistency and geometric correlation "
                                 "of ExprGen and the geometric baseline on held-out human images")
    parser.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    parser.add_argument("--out", type=Path, default=REPORTS_DIR / "transfer", help="default: %(default)s")
    parser.add_argument("--per-set", type=int, default=600,
                        help="human test images per data set, drawn at random (default: %(default)s)")
    parser.set_defaults(run=_evaluate_transfer)

    readability = evaluate.add_parser(
        "readability", help="blind sheets for a person to name, and rig continuity between two faces",
        description="Without --score: CK+ sequences' neutral and peak frames cross-dissolved and morphed into "
        "each other through the networks (the largest rig change from one step to the next) and blind sheets (faces' characters and key poses, shuffled and "
        "numbered, the key apart in key/), with a names file beside each sheet. With --score: the names a "
        "person wrote, scored against the key.")
    readability.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    readability.add_argument("--out", type=Path, default=REPORTS_DIR / "readability", help="default: %(default)s")
    readability.add_argument("--per-class", type=int, default=4, help="faces per true class on each face sheet "
                             "(default: %(default)s)")
    _add_scoring(readability)
    readability.set_defaults(run=_evaluate_readability)

    avatars = evaluate.add_parser(
        "avatars", help="whether the sample avatars (ARKit head, VRM), driven from the primary, read as the face",
        description="The test faces of `evaluate transfer` drive the primary and, through the page's drivers, "
        "the sample avatars of models/avatars; the SCNN reads each render against the avatar's rest render "
        "(cropped at the face mesh's eyes, nose and mouth on it): agreement with the HCNN's class, and a blind sheet per "
        "avatar for a person (the key apart in key/). With --score: the names a person wrote, scored.")
    avatars.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    avatars.add_argument("--out", type=Path, default=REPORTS_DIR / "avatars", help="default: %(default)s")
    avatars.add_argument("--per-set", type=int, default=200,
                         help="human test images per data set, drawn at random (default: %(default)s)")
    _add_scoring(avatars)
    avatars.set_defaults(run=_evaluate_avatars)


def _add_scoring(parser: argparse.ArgumentParser) -> None:
    """`--score` and `--named-by`, for the commands that write blind sheets."""
    parser.add_argument("--score", action="store_true",
                        help="score the names files (`NUMBER CLASS` a line) against the key")
    parser.add_argument("--named-by", help="with --score: who named the sheets, for the report; each namer's "
                        "scores and names are kept beside the others' (the same namer again replaces their own)")


def _evaluate_readability(args: argparse.Namespace) -> int:
    from exprgen.transfer.readability import (BLENDS, face_pairs, load_sequences, measure_continuity,
                                              measure_faint_readings, score_sheets, write_results, write_sheets)
    from exprgen.transfer.runtime import TransferNetworks

    if args.score:
        from exprgen_core.manifest import expression_classes

        classes = expression_classes(args.models_dir / "manifest.json")
        written = write_results(args.out, scores=score_sheets(args.out, classes), named_by=args.named_by)
    else:
        if args.per_class < 1:
            raise UserError(f"--per-class must be at least 1, not {args.per_class}")
        networks = TransferNetworks.load(args.models_dir)
        sequences = load_sequences()
        written = write_sheets(networks, sequences, args.out, args.per_class)
        pairs = face_pairs(sequences)
        continuity = [measure_continuity(networks, pairs, blend) for blend in BLENDS]
        written += write_results(args.out, continuity=continuity, faint=measure_faint_readings(networks))
    for path in written:
        print(f"wrote {path}")
    return 0


def _evaluate_avatars(args: argparse.Namespace) -> int:
    from exprgen.transfer.avatars import evaluate_avatars, write_results
    from exprgen.transfer.readability import score_sheets

    if args.score:
        from exprgen_core.manifest import expression_classes

        classes = expression_classes(args.models_dir / "manifest.json")
        written = write_results(args.out, scores=score_sheets(args.out, classes), named_by=args.named_by)
    else:
        if args.per_set < 1:
            raise UserError(f"--per-set must be at least 1, not {args.per_set}")
        written = evaluate_avatars(args.out, args.models_dir, args.per_set)
    for path in written:
        print(f"wrote {path}")
    return 0


def _crop_from_image(pixels: np.ndarray) -> np.ndarray:
    """An aligned face crop as users hand it over (--face-crop): gray, resized to the networks' 48x48."""
    from PIL import Image

    from exprgen.data.expressions import IMAGE_SIZE

    gray = Image.fromarray(pixels[..., :3]).convert("L")
    if gray.size != (IMAGE_SIZE, IMAGE_SIZE):
        gray = gray.resize((IMAGE_SIZE, IMAGE_SIZE), Image.Resampling.BILINEAR)
    return np.asarray(gray)


def _transfer(args: argparse.Namespace) -> int:
    from exprgen.face.images import ImageError, load_image
    from exprgen.face.pipeline import FacePipeline, FacePipelineOptions
    from exprgen.geometry.human import CropLandmarker
    from exprgen.transfer.baseline import geometric_baseline
    from exprgen.transfer.rigs import face_geometry, geometric_rigs, network_rigs
    from exprgen.transfer.runtime import TransferNetworks

    geometric = args.method == "geometric"
    networks = TransferNetworks.load(args.models_dir)
    networks.check_expressiveness(args.expressiveness)
    pose_maps = _pose_maps(args.pose_map, networks, geometric)
    retargeters = geometric_baseline(networks.manifest, args.models_dir) if geometric else None
    # Landmarks for both methods: each follows the face's geometry.
    detector = None if args.face_crop else FacePipeline(FacePipelineOptions(landmarks=True,
                                                                            models_dir=args.models_dir))
    landmarker = CropLandmarker(models_dir=args.models_dir) if args.face_crop else None
    failed = 0
    for path in args.images:
        try:
            pixels = load_image(path)
        except ImageError as error:
            failed += 1
            print(json.dumps({"file": str(path), "error": str(error)}) if args.json else f"{path}: {error}")
            continue
        if args.face_crop:
            if pixels.shape[0] != pixels.shape[1]:
                failed += 1
                error = (f"a face crop must be square, not {pixels.shape[1]}x{pixels.shape[0]}; leave out "
                         "--face-crop to find the face in a photo")
                print(json.dumps({"file": str(path), "error": error}) if args.json else f"{path}: {error}")
                continue
            crop = _crop_from_image(pixels)
            summary = {"box": [0, 0, pixels.shape[1], pixels.shape[0]], "score": None, "count": 1}
            landmarks = landmarker.landmarks(pixels[..., :3])
        else:
            face = detector.detect(pixels)
            if face is None:
                print(json.dumps({"file": str(path), "face": None, "expression": None, "rigs": {}})
                      if args.json else f"{path}: no face found")
                continue
            crop, summary, landmarks = face.crop, face.summary(), face.landmarks
        geometry = face_geometry(landmarks)
        result = networks.transfer(crop[None], geometry, args.expressiveness)
        expression = {name: round(float(p), 4) for name, p in zip(networks.classes, result.expression[0])}
        rigs = geometric_rigs(networks, retargeters, geometry) if geometric else network_rigs(networks, result)
        if pose_maps:
            primary_rig = dict(zip(networks.parameters[networks.primary], map(float, result.rigs[networks.primary][0])))
            for name, pose_map in pose_maps.items():
                rigs[name] = {key: round(value, 4) for key, value in pose_map.rig_from_primary(primary_rig).items()}
        if args.json:
            print(json.dumps({"file": str(path), "face": summary, "expression": expression, "rigs": rigs,
                              "method": args.method}))
        else:
            best = max(expression, key=expression.get)
            others = f", the largest of {summary['count']} faces" if summary["count"] > 1 else ""
            print(f"{path}: {best} ({expression[best]:.2f}){others}; rigs for {', '.join(rigs)} "
                  "(--json prints them)")
    return 1 if failed else 0


def _pose_maps(paths: list[Path], networks, geometric: bool) -> dict:
    """`--pose-map`'s maps by name (the file's stem), checked against the manifest's primary."""
    from exprgen.transfer.posemap import PoseMap

    if paths and geometric:
        raise UserError("--pose-map reads the networks' primary rig; leave out --method geometric")
    primary = next(entry for entry in networks.manifest["characters"] if entry["name"] == networks.primary)
    maps = {}
    for path in paths:
        name = path.name.removesuffix(".json")
        if name in networks.parameters or name in maps:
            raise UserError(f"--pose-map {path}: its name {name!r} is taken (a character, or another map); rename the "
                            "file")
        try:
            saved = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise UserError(f"--pose-map {path}: no such file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
            raise UserError(f"--pose-map {path}: not a JSON file ({error})") from None
        try:
            maps[name] = PoseMap.from_json(saved, primary)
        except UserError as error:
            raise UserError(f"--pose-map {path}: {error}") from None
    return maps


def _perceive(args: argparse.Namespace) -> int:
    from exprgen.data.characters import character_crop, crop_renders
    from exprgen.face.images import ImageError, load_image
    from exprgen.render.rigs import character_entry
    from exprgen.transfer.runtime import TransferNetworks

    networks = TransferNetworks.load(args.models_dir)
    entry = character_entry(networks.manifest, args.character or networks.primary)
    failed = 0
    for path in args.images:
        try:
            pixels = load_image(path)
            if pixels.shape[0] != pixels.shape[1]:
                raise ImageError(f"{path} is {pixels.shape[1]}x{pixels.shape[0]}; character images are square "
                                 "renders in the character's own view (`exprgen render`)")
        except ImageError as error:
            failed += 1
            print(json.dumps({"file": str(path), "error": str(error)}) if args.json else f"{path}: {error}")
            continue
        crop = crop_renders(pixels[None, ..., :3], character_crop(entry, pixels.shape[0]))
        probabilities = networks.perceive(crop, entry["name"], args.reader)[0]
        expression = {name: round(float(p), 4) for name, p in zip(networks.classes, probabilities)}
        if args.json:
            print(json.dumps({"file": str(path), "expression": expression}))
        else:
            ranked = sorted(expression, key=expression.get, reverse=True)
            print(f"{path}: " + ", ".join(f"{name} {expression[name]:.2f}" for name in ranked[:3]))
    return 1 if failed else 0


def _evaluate_transfer(args: argparse.Namespace) -> int:
    from exprgen.transfer.evaluate import evaluate_transfer
    from exprgen.transfer.report import write_report

    if args.per_set < 1:
        raise UserError(f"--per-set must be at least 1, not {args.per_set}")
    evaluation = evaluate_transfer(args.models_dir, args.per_set)
    for path in write_report(evaluation, args.out):
        print(f"wrote {path}")
    return 0
