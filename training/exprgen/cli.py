"""The `exprgen` command line: one subcommand per module, each registered by that module."""

import argparse
import sys

from exprgen.characters.cli import add_characters_command
from exprgen.errors import UserError
from exprgen.face.cli import add_face_command
from exprgen.networks.cli import add_network_commands
from exprgen.render.cli import add_render_command
from exprgen.study.cli import add_study_command
from exprgen.transfer.cli import add_transfer_commands
from exprgen_server.cli import add_db_command, add_serve_command


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="exprgen",
        description="Turn human faces into stylized 3D character expressions.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    add_characters_command(commands)
    add_face_command(commands)
    add_render_command(commands)
    add_serve_command(commands)
    add_db_command(commands)
    add_study_command(commands)
    add_network_commands(commands)
    add_transfer_commands(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except UserError as error:
        print(f"exprgen {args.command}: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        # A file that cannot be read or written (a full disk, a folder without permission): say which.
        where = f"{error.filename}: " if error.filename else ""
        print(f"exprgen {args.command}: {where}{error.strerror or error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
