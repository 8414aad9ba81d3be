"""`exprgen train`, `exprgen export` and `exprgen evaluate`: the HCNN on its own, and every stage at once.

    exprgen train hcnn                # the CPU recipe: var/runs/hcnn/last.pt
    exprgen export hcnn               # models/hcnn.onnx and its models/manifest.json entry
    exprgen evaluate hcnn             # reports/hcnn/: accuracy per class and confusion matrices
    exprgen train all                 # every stage, exported to models/ (exprgen.transfer.cli)
    exprgen evaluate transfer         # reports/transfer/
"""

import argparse
import shlex
from dataclasses import replace
from pathlib import Path

from exprgen_core.errors import UserError
from exprgen_core.paths import MODELS_DIR, REPORTS_DIR, RUNS_DIR
from exprgen.transfer.cli import add_evaluate_transfer, add_train_all

DEFAULT_CHECKPOINT = RUNS_DIR / "hcnn" / "last.pt"


def add_network_commands(commands: argparse._SubParsersAction) -> None:
    """Register `train`, `export` and `evaluate`, each a group with one subcommand per network stage."""
    train = _group(commands, "train", "train a network (resumable; progress bars; checkpoints in var/runs)")
    hcnn = train.add_parser("hcnn", help="the Human CNN: seven expression classes from a 48x48 face crop",
                            description="Train the HCNN on FER2013's train split. Without options: the CPU "
                            "recipe that made models/hcnn.onnx (see models/MODEL_CARD.md).")
    hcnn.add_argument("--quick", action="store_true", help="a small subset for a minute or two (the tests' mode)")
    hcnn.add_argument("--paper", action="store_true",
                      help="the paper's schedule (lr 0.001, divided by 10 every 10 epochs) and Table 1's widths")
    hcnn.add_argument("--epochs", type=int, help="epochs to train in all (with --resume: to go on to)")
    hcnn.add_argument("--out", type=Path, help=f"checkpoint folder (default {RUNS_DIR}/hcnn, or hcnn-quick; "
                      "with --resume, the checkpoint's folder)")
    hcnn.add_argument("--resume", type=Path, metavar="CKPT", help="continue the run of this checkpoint")
    hcnn.add_argument("--threads", type=int, default=1,
                      help="CPU threads for torch (default 1: with other work on a 2-core machine a second thread "
                      "mostly waits, and --quick took 4.3 minutes on two against 70 to 90 seconds on one; with "
                      "nothing else running two are faster: --quick 1.8 minutes against 2.8 on a CPU without "
                      "native bfloat16)")
    hcnn.set_defaults(run=_train_hcnn)
    add_train_all(train)

    export = _group(commands, "export", "export a trained network to ONNX in models/ and the manifest")
    export_hcnn = export.add_parser("hcnn", help="models/hcnn.onnx from a checkpoint, checked against torch")
    export_hcnn.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT, help="default: %(default)s")
    export_hcnn.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    export_hcnn.set_defaults(run=_export_hcnn)

    evaluate = _group(commands, "evaluate", "evaluate an exported network; writes a report under reports/")
    evaluate_hcnn = evaluate.add_parser("hcnn", help="accuracy per class and confusion matrices on every test set")
    evaluate_hcnn.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    evaluate_hcnn.add_argument("--out", type=Path, default=REPORTS_DIR / "hcnn", help="default: %(default)s")
    evaluate_hcnn.set_defaults(run=_evaluate_hcnn)
    add_evaluate_transfer(evaluate)


def _group(commands: argparse._SubParsersAction, name: str, help_text: str) -> argparse._SubParsersAction:
    parser = commands.add_parser(name, help=help_text)
    return parser.add_subparsers(dest=f"{name}_stage", required=True, metavar="NETWORK")


def _train_hcnn(args: argparse.Namespace) -> int:
    import torch

    from exprgen.networks.hcnn import HcnnConfig
    from exprgen.networks.train import TrainConfig, resume_hcnn, train_hcnn

    if args.quick and args.paper:
        raise UserError("--quick and --paper are different recipes; pick one")
    if args.resume is not None and (args.quick or args.paper):
        raise UserError("--resume goes on with the checkpoint's own recipe; leave out --quick and --paper")
    if args.threads < 1:
        raise UserError(f"--threads must be at least 1, not {args.threads}")
    torch.set_num_threads(args.threads)
    if args.epochs is not None and args.epochs < 1:
        raise UserError(f"--epochs must be at least 1, not {args.epochs}")
    if args.out is not None:
        out = args.out
    elif args.resume is not None:
        out = args.resume.parent  # go on in the run's own folder
    else:
        out = RUNS_DIR / ("hcnn-quick" if args.quick else "hcnn")
    if args.resume is not None:
        result = resume_hcnn(args.resume, out, args.epochs)
    else:
        config = TrainConfig.quick() if args.quick else TrainConfig.paper() if args.paper else TrainConfig()
        if args.epochs is not None:
            config = replace(config, epochs=args.epochs)
        model_config = HcnnConfig.paper() if args.paper else HcnnConfig()
        result = train_hcnn(config, model_config, out, _recipe(args))
    last = result.history[-1]
    print(f"trained {last['epoch']} epochs in {last['seconds'] / 60:.1f} min: validation accuracy "
          f"{last['validation_accuracy']:.3f}; checkpoint {result.checkpoint}")
    return 0


def _recipe(args: argparse.Namespace) -> str:
    """The command that trains this model again (where the checkpoint goes is no part of the recipe)."""
    parts = ["exprgen", "train", "hcnn"]
    parts += ["--quick"] * args.quick + ["--paper"] * args.paper
    if args.epochs is not None:
        parts += ["--epochs", str(args.epochs)]
    parts += ["--threads", str(args.threads)]
    return shlex.join(parts)


def _export_hcnn(args: argparse.Namespace) -> int:
    from exprgen.networks.export import publish
    from exprgen.networks.train import model_from_checkpoint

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
