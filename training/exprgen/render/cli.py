"""`exprgen render`: images of characters at given rigs, with the viewer's look."""

from __future__ import annotations

import argparse
import io
from pathlib import Path
from typing import TYPE_CHECKING

from PIL import Image, ImageDraw, ImageFont

from exprgen_core.errors import UserError
from exprgen_core.files import write_atomically
from exprgen_core.manifest import read_manifest
from exprgen.render.rigs import character_entry, read_rig_file, read_rig_lines

if TYPE_CHECKING:
    from exprgen.render.renderer import CharacterRenderer

DEFAULT_SIZE = 256
MAX_SIZE = 4096

# Contact sheet: label strip under each image.
LABEL_HEIGHT = 18
SHEET_BACKGROUND = (255, 255, 255)
SHEET_INK = (30, 30, 30)


def add_render_command(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "render",
        help="render characters at given rigs as PNG images (headless Chromium, the viewer's look)",
        description=(
            "Render a character at one rig (--rig RIG.json --out OUT.png), at every rig of a JSON Lines file "
            "(--rigs FILE.jsonl --out-dir DIR: DIR/000000.png, ...), or every key pose of every character "
            "(--key-poses --out-dir DIR: DIR/NAME/POSE.png and a contact sheet DIR/key-poses.png). A rig is a "
            "JSON object of parameter name to a value in [0, 1]; missing parameters are 0."
        ),
    )
    parser.add_argument("--character", help="character name from models/manifest.json (with --key-poses: only this one)")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--rig", type=Path, metavar="RIG.json", help="one rig, a JSON object")
    what.add_argument("--rigs", type=Path, metavar="FILE.jsonl", help="one rig object per line")
    what.add_argument("--key-poses", action="store_true", help="every key pose of every character")
    parser.add_argument("--out", type=Path, metavar="OUT.png", help="output image (with --rig)")
    parser.add_argument("--out-dir", type=Path, metavar="DIR", help="output folder (with --rigs or --key-poses)")
    parser.add_argument("--size", type=int, default=DEFAULT_SIZE, help=f"image width and height in pixels (default {DEFAULT_SIZE})")
    parser.add_argument(
        "--no-antialias",
        dest="antialias",
        action="store_false",
        help="skip the viewer's edge smoothing (FXAA): jagged edges, somewhat faster",
    )
    parser.set_defaults(run=run_render)


def run_render(args: argparse.Namespace) -> int:
    # Imported here: Playwright and numpy take a third of a second, which every other command would pay.
    from tqdm import tqdm

    from exprgen.render.renderer import CharacterRenderer

    if not 1 <= args.size <= MAX_SIZE:
        raise UserError(f"--size must be between 1 and {MAX_SIZE} pixels, got {args.size}")
    manifest = read_manifest()
    if args.key_poses:
        _require(args.out_dir, "--key-poses needs --out-dir DIR")
        _refuse(args.out, "--out goes with --rig; --key-poses writes into --out-dir")
        entries = [character_entry(manifest, args.character)] if args.character else manifest["characters"]
        with CharacterRenderer(antialias=args.antialias) as renderer:
            render_key_poses(renderer, entries, manifest["classes"], args.out_dir, args.size)
        return 0

    _require(args.character, "--character NAME is required with --rig and --rigs")
    entry = character_entry(manifest, args.character)
    parameters = [parameter["name"] for parameter in entry["parameters"]]
    if args.rig is not None:
        _require(args.out, "--rig needs --out OUT.png")
        if args.out.suffix.lower() != ".png":
            raise UserError(f"--out must name a .png file, got {args.out}")
        _refuse(args.out_dir, "--out-dir goes with --rigs or --key-poses; --rig writes one --out file")
        rig = read_rig_file(args.rig, parameters)
        with CharacterRenderer(antialias=args.antialias) as renderer:
            [png] = renderer.render(entry["name"], [rig], args.size)
        write_atomically(args.out, png)
        print(args.out)
        return 0

    _require(args.out_dir, "--rigs needs --out-dir DIR")
    _refuse(args.out, "--out goes with --rig; --rigs writes numbered files into --out-dir")
    rigs = read_rig_lines(args.rigs, parameters)
    digits = max(6, len(str(len(rigs) - 1)))
    with CharacterRenderer(antialias=args.antialias) as renderer, tqdm(total=len(rigs), unit="image", desc=entry["name"]) as progress:
        for index, png in enumerate(renderer.iter_render(entry["name"], rigs, args.size)):
            write_atomically(args.out_dir / f"{index:0{digits}d}.png", png)
            progress.update()
    print(f"{len(rigs)} images in {args.out_dir}")
    return 0


def render_key_poses(renderer: CharacterRenderer, entries: list[dict], classes: list[str], out_dir: Path, size: int) -> None:
    """DIR/NAME/POSE.png for every key pose of `entries`, and DIR/key-poses.png showing them all."""
    sheet_rows: list[tuple[str, list[list[tuple[str, bytes] | None]]]] = []
    for entry in entries:
        poses = entry["keyPoses"]
        pngs = renderer.render(entry["name"], [pose["rig"] for pose in poses], size)
        for pose, png in zip(poses, pngs):
            write_atomically(out_dir / entry["name"] / f"{pose['name']}.png", png)
        sheet_rows.append((entry["title"], _grid_by_class(poses, pngs, classes)))
    sheet = out_dir / "key-poses.png"
    write_atomically(sheet, contact_sheet(sheet_rows, classes, size))
    print(f"{sum(len(entry['keyPoses']) for entry in entries)} key poses in {out_dir}; all at once: {sheet}")


def _grid_by_class(poses: list[dict], pngs: list[bytes], classes: list[str]) -> list[list[tuple[str, bytes] | None]]:
    """Columns are classes (manifest order), rows go up in intensity; None where a class has fewer poses."""
    columns = [
        sorted(((pose, png) for pose, png in zip(poses, pngs) if pose["class"] == name), key=lambda item: item[0]["intensity"])
        for name in classes
    ]
    depth = max((len(column) for column in columns), default=0)
    return [
        [(column[row][0]["name"], column[row][1]) if row < len(column) else None for column in columns]
        for row in range(depth)
    ]


def contact_sheet(characters: list[tuple[str, list[list[tuple[str, bytes] | None]]]], classes: list[str], size: int) -> bytes:
    """One PNG: a header row of class names, then per character a title and its grid of labelled images."""
    font = ImageFont.load_default(size=13)
    cell_height = size + LABEL_HEIGHT
    height = LABEL_HEIGHT + sum(LABEL_HEIGHT + len(rows) * cell_height for _, rows in characters)
    sheet = Image.new("RGB", (len(classes) * size, height), SHEET_BACKGROUND)
    draw = ImageDraw.Draw(sheet)
    for column, name in enumerate(classes):
        draw.text((column * size + 4, 3), name, fill=SHEET_INK, font=font)
    y = LABEL_HEIGHT
    for title, rows in characters:
        draw.text((4, y + 3), title, fill=SHEET_INK, font=font)
        y += LABEL_HEIGHT
        for row in rows:
            for column, cell in enumerate(row):
                if cell is None:
                    continue
                label, png = cell
                sheet.paste(Image.open(io.BytesIO(png)), (column * size, y))
                draw.text((column * size + 4, y + size + 3), label, fill=SHEET_INK, font=font)
            y += cell_height
    out = io.BytesIO()
    sheet.save(out, format="PNG")
    return out.getvalue()


def _require(value: object, message: str) -> None:
    if value is None:
        raise UserError(message)


def _refuse(value: object, message: str) -> None:
    if value is not None:
        raise UserError(message)
