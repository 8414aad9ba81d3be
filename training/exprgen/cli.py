"""The training package's commands of the `exprgen` command line (exprgen_core.cli assembles them): one
subcommand per module, each registered by that module. Their modules import only what the thin install has
(numpy, Pillow); torch and the rest are imported when a command runs."""

import argparse

from exprgen.characters.cli import add_characters_command
from exprgen.face.cli import add_face_command
from exprgen.networks.cli import add_network_commands
from exprgen.render.cli import add_render_command
from exprgen.study.cli import add_study_command
from exprgen.transfer.cli import add_transfer_commands


def add_commands(commands: argparse._SubParsersAction) -> None:
    """Register `characters`, `face`, `render`, `study`, `train`, `export`, `evaluate`, `transfer`, `perceive`."""
    add_characters_command(commands)
    add_face_command(commands)
    add_render_command(commands)
    add_study_command(commands)
    add_network_commands(commands)
    add_transfer_commands(commands)
