"""`exprgen characters build`: regenerate the characters and their manifest entries."""

import argparse

from exprgen_core.paths import MODELS_DIR


def add_characters_command(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("characters", help="build the stylized characters into models/")
    actions = parser.add_subparsers(dest="characters_command", required=True, metavar="ACTION")
    build = actions.add_parser("build", help="write models/characters/*.glb and their manifest entries")
    build.add_argument("--models-dir", default=str(MODELS_DIR), help="where models/ is (default: %(default)s)")
    build.set_defaults(run=_build)


def _build(args: argparse.Namespace) -> int:
    from pathlib import Path

    from exprgen.characters.build import write_characters

    for path in write_characters(Path(args.models_dir)):
        print(f"wrote {path} ({path.stat().st_size} bytes)")
    return 0
