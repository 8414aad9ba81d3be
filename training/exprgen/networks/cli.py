"""`exprgen export hcnn` and `exprgen evaluate hcnn`: the HCNN on its own.

    exprgen export hcnn               # models/hcnn.onnx and its models/manifest.json entry
    exprgen evaluate hcnn             # reports/hcnn/: accuracy per class and confusion matrices
"""

import argparse
from pathlib import Path

from exprgen_core.errors import UserError
from exprgen_core.paths import MODELS_DIR, REPORTS_DIR, RUNS_DIR

DEFAULT_CHECKPOINT = RUNS_DIR / "hcnn" / "last.pt"


def add_export_commands(export: argparse._SubParsersAction) -> None:
    """Register `export hcnn` (the later networks are exported by `exprgen train all`)."""
    export_hcnn = export.add_parser("hcnn", help="models/hcnn.onnx from a checkpoint, checked against torch")
    export_hcnn.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT, help="default: %(default)s")
    export_hcnn.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    export_hcnn.set_defaults(run=_export_hcnn)


def add_evaluate_hcnn(evaluate: argparse._SubParsersAction) -> None:
    """Register `evaluate hcnn`."""
    evaluate_hcnn = evaluate.add_parser("hcnn", help="accuracy per class and confusion matrices on every test set")
    evaluate_hcnn.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    evaluate_hcnn.add_argument("--out", type=Path, default=REPORTS_DIR / "hcnn", help="default: %(default)s")
    evaluate_hcnn.set_defaults(run=_evaluate_hcnn)


def _export_hcnn(args: argparse.Namespace) -> int:
    from exprgen.networks.export import publish
    from exprgen.stages.hcnn import model_from_checkpoint

    model, checkpoint = model_from_checkpoint(args.checkpoint)
    path, entry = publish(model, checkpoint, args.models_dir)
    print(f"wrote {path} ({entry['bytes']} bytes, onnxruntime agrees with torch) and its manifest entry")
    return 0


def _evaluate_hcnn(args: argparse.Namespace) -> int:
    import json

    from exprgen.networks.evaluate import evaluate_model
    from exprgen.networks.export import NETWORK_NAME
    from exprgen.networks.report import write_report

    manifest_path = args.models_dir / "manifest.json"
    try:
        manifest = json.loads(manifest_path.read_text())
        entry = next(n for n in manifest.get("networks", []) if n["name"] == NETWORK_NAME)
    except (FileNotFoundError, json.JSONDecodeError, StopIteration):
        raise UserError(f"{manifest_path} has no `{NETWORK_NAME}` network; run `exprgen export hcnn`") from None
    model_path = args.models_dir / entry["file"]
    classes = tuple(entry["classes"])
    evaluations = evaluate_model(model_path, classes)
    for path in write_report(evaluations, classes, model_path, model_path.read_bytes(), entry["training"], args.out):
        print(f"wrote {path}")
    for e in evaluations:
        print(f"{e.set.key}: {100 * e.accuracy:.1f}% of {e.images}")
    return 0
