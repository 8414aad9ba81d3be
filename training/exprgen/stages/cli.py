"""`exprgen train`: the HCNN on its own, and every stage at once.

    exprgen train hcnn                # the CPU recipe: var/runs/hcnn/last.pt
    exprgen train hcnn --quick        # a small subset for a minute or two (the tests' mode)
    exprgen train all                 # every stage, exported to models/ (resumable)
"""

import argparse
import json
import shlex
from dataclasses import replace
from pathlib import Path

from exprgen_core.errors import UserError
from exprgen_core.paths import MODELS_DIR, RUNS_DIR


def add_train_commands(train: argparse._SubParsersAction) -> None:
    """Register `train hcnn` and `train all`."""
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

    parser = train.add_parser("all", help="every stage in order, from ../shared/data to models/ (resumable)",
                              description="HCNN, character database, SCNN and judge, f-CNN, 3D-CNN, C-MLPs, then "
                              "the export to models/. Stages whose inputs have not changed are loaded, not "
                              "trained again.")
    parser.add_argument("--quick", action="store_true", help="a few minutes on small subsets (the tests' mode)")
    parser.add_argument("--runs", type=Path, help=f"checkpoint folder (default {RUNS_DIR}, or {RUNS_DIR}/quick)")
    parser.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="where to export (default: %(default)s)")
    parser.add_argument("--threads", type=int, default=1, help="CPU threads for torch (default: %(default)s)")
    parser.set_defaults(run=_train_all)


def _train_hcnn(args: argparse.Namespace) -> int:
    import torch

    from exprgen.networks.hcnn import HcnnConfig
    from exprgen.stages.hcnn import TrainConfig, resume_hcnn, train_hcnn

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


def _train_all(args: argparse.Namespace) -> int:
    import torch

    from exprgen.transfer.export import publish
    from exprgen.stages.pipeline import PipelineConfig, train_all

    if args.threads < 1:
        raise UserError(f"--threads must be at least 1, not {args.threads}")
    torch.set_num_threads(args.threads)
    runs = args.runs or (RUNS_DIR / "quick" if args.quick else RUNS_DIR)
    config = PipelineConfig.quick() if args.quick else PipelineConfig()
    command = shlex.join(["exprgen", "train", "all", *(["--quick"] if args.quick else []),
                          "--threads", str(args.threads)])
    trained = train_all(config, runs, command)
    for entry in publish(trained, args.models_dir, command):
        if "file" in entry:
            print(f"wrote {args.models_dir / entry['file']} ({entry['bytes']} bytes, onnxruntime agrees with torch)")
    for stage, history in trained.history.items():
        last = {key: value for key, value in history[-1].items() if key != "epoch"}
        print(f"{stage}: {json.dumps(last)}")
    return 0
