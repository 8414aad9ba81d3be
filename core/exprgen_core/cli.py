"""The `exprgen` command line. Each package registers its commands under the `exprgen.commands` entry point
group (pyproject.toml), so this module imports neither the server nor the training code, and a command whose
packages the thin install (`npm start`) leaves out says in one line how to install them.

    exprgen serve --port 8000           # exprgen_server.cli
    exprgen train all --threads 2       # exprgen.cli (needs torch: `npm test` installs it)
"""

import argparse
import sys
from importlib.metadata import entry_points

from exprgen_core.errors import UserError

COMMAND_GROUP = "exprgen.commands"
# What installs the packages that only training, rendering and the tests need (torch, onnx, playwright, ...).
FULL_INSTALL = "`npm test` (or `.venv/bin/python -m pip install -r requirements.lock`)"


def build_parser() -> argparse.ArgumentParser:
    """Every command every installed package registers, in the order of the packages' entry point names."""
    parser = argparse.ArgumentParser(
        prog="exprgen",
        description="Turn human faces into stylized 3D character expressions.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    registrations = sorted(entry_points(group=COMMAND_GROUP), key=lambda entry: entry.name)
    if not registrations:
        raise UserError(f"no package registers {COMMAND_GROUP} entry points: reinstall the project "
                        "(`npm start`, or `.venv/bin/python -m pip install --no-deps -e .`)")
    for registration in registrations:
        registration.load()(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    try:
        parser = build_parser()
    except UserError as error:
        print(f"exprgen: {error}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except KeyboardInterrupt:
        return 130
    except UserError as error:
        print(f"exprgen {args.command}: {error}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as error:
        if error.name is None or "." in error.name:
            raise  # a module of this project that is missing is a bug, not an install to make
        print(f"exprgen {args.command}: needs the Python package {error.name!r}, which the thin install of "
              f"`npm start` leaves out; {FULL_INSTALL} installs everything", file=sys.stderr)
        return 2
    except OSError as error:
        # A file that cannot be read or written (a full disk, a folder without permission): say which.
        where = f"{error.filename}: " if error.filename else ""
        print(f"exprgen {args.command}: {where}{error.strerror or error}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
