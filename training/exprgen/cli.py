"""The training package's commands of the `exprgen` command line (exprgen_core.cli assembles them): one
subcommand per module, each registered by that module; `train`, `export` and `evaluate` are groups whose
subcommands come from the modules of what they train, export or evaluate. Their modules import only what the
thin install has (numpy, Pillow); torch and the rest are imported when a command runs."""

import argparse

from exprgen.characters.cli import add_characters_command
from exprgen.face.cli import add_face_command
from exprgen.networks.cli import add_evaluate_hcnn, add_export_commands
from exprgen.render.cli import add_render_command
from exprgen.stages.cli import add_train_commands
from exprgen.study.cli import add_study_command
from exprgen.transfer.cli import add_evaluate_transfer, add_transfer_commands


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Register `characters`, `face`, `render`, `study`, `train`, `export`, `evaluate`, `transfer`, `perceive`."""
    add_characters_command(commands)
    add_face_command(commands)
    add_render_command(commands)
    add_study_command(commands)
    add_train_commands(_group(commands, "train", "train a network (resumable; progress bars; checkpoints in var/runs)"))
    add_export_commands(_group(commands, "export", "export a trained network to ONNX in models/ and the manifest"))
    evaluate = _group(commands, "evaluate", "evaluate an exported network; writes a report under reports/")
    add_evaluate_hcnn(evaluate)
    add_evaluate_transfer(evaluate)
    add_transfer_commands(commands)


def _group(commands: argparse._SubParsersAction, name: str, help_text: str) -> argparse._SubParsersAction:
    parser = commands.add_parser(name, help=help_text)
    return parser.add_subparsers(dest=f"{name}_stage", required=True, metavar="NETWORK")
