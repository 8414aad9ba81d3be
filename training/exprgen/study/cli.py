"""`exprgen study add-stimuli`: turn face photos into a study's stimuli on a running study server.

    exprgen study add-stimuli --study 3 --server http://127.0.0.1:8000 --token-file admin.token \\
        --consent-file consent.json [--label joy] [--source "CK+ S010"] photo.jpg ...

The admin token comes from --token-file or the server setting EXPRGEN_ADMIN_TOKEN, never the command line,
where other users of the machine could read it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from exprgen_core.errors import UserError
from exprgen_core.paths import MODELS_DIR, WEB_DIST_DIR
from exprgen.study.stimuli import DEFAULT_SIZE

if TYPE_CHECKING:
    from exprgen.study.client import StudyServer
    from exprgen.study.stimuli import StimulusMaker

MAX_SIZE = 1024


def add_study_command(commands: argparse._SubParsersAction) -> None:
    """Register `exprgen study` and its subcommands."""
    study = commands.add_parser("study", help="rating studies on a study server (admin)",
                                description="Work on a rating study of a running `exprgen serve`.")
    actions = study.add_subparsers(dest="action", required=True, metavar="ACTION")
    add = actions.add_parser(
        "add-stimuli", help="face photos to stimuli: both methods, every character, rendered and uploaded",
        description="For each photo: the largest face, every character's rig by ExprGen and by the geometric "
        "baseline (as `exprgen transfer` gives them), a render of each, all uploaded with the photo and its "
        "consent record as one stimulus per (character, method). A photo without a face, or one the server "
        "refuses, is skipped and reported, and the command then exits non-zero.")
    add.add_argument("images", nargs="+", type=Path, metavar="IMAGE", help="photos of human faces")
    add.add_argument("--study", type=int, required=True, metavar="ID", help="the study's id")
    add.add_argument("--server", required=True, metavar="URL", help="the study server, e.g. http://127.0.0.1:8000")
    add.add_argument("--token-file", type=Path, metavar="PATH",
                     help="a file holding the admin token (default: the EXPRGEN_ADMIN_TOKEN setting)")
    add.add_argument("--consent-file", type=Path, required=True, metavar="JSON",
                     help="the consent of the people shown, for every photo given: "
                     '{"subject", "given_at", "scope", "document"}')
    add.add_argument("--label", metavar="CLASS", help="the expression the photos show, when known (a labelled set)")
    add.add_argument("--source", metavar="TEXT", help="where the photos come from (default: each file's name)")
    add.add_argument("--size", type=int, default=DEFAULT_SIZE, help="render width and height (default: %(default)s)")
    add.add_argument("--models-dir", type=Path, default=MODELS_DIR, help="default: %(default)s")
    add.add_argument("--web-dist", type=Path, default=WEB_DIST_DIR, help="the built web app (default: %(default)s)")
    add.set_defaults(run=_add_stimuli)


def admin_token(token_file: Path | None) -> str:
    """The token from `token_file`, else from the server settings; UserError naming both when neither has one."""
    from exprgen_server.cli import load_settings

    token = token_file.read_text(encoding="utf-8").strip() if token_file else \
        load_settings().admin_token.get_secret_value()
    if not token:
        where = f"{token_file} is empty" if token_file else "EXPRGEN_ADMIN_TOKEN is not set"
        raise UserError(f"no admin token ({where}): give --token-file PATH, a file holding the server's "
                        "EXPRGEN_ADMIN_TOKEN, or set EXPRGEN_ADMIN_TOKEN")
    return token


def consent_record(consent_file: Path) -> dict:
    """The consent file, checked as the server checks it, so a bad one fails before any work is done."""
    from pydantic import ValidationError

    from exprgen_server.schemas import Consent

    try:
        return Consent.model_validate_json(consent_file.read_bytes()).model_dump(mode="json")
    except ValidationError as error:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'the record'}: {e['msg']}" for e in error.errors())
        raise UserError(f"{consent_file} is not a consent record ({problems}); it must be a JSON object "
                        '{"subject", "given_at", "scope", "document"}') from None


def _add_stimuli(args: argparse.Namespace) -> int:
    from exprgen_core.manifest import read_manifest
    from exprgen.study.client import StudyServer
    from exprgen.study.stimuli import StimulusMaker

    if not 1 <= args.size <= MAX_SIZE:
        raise UserError(f"--size must be between 1 and {MAX_SIZE} pixels, not {args.size}")
    classes = read_manifest(args.models_dir / "manifest.json")["classes"]
    if args.label is not None and args.label not in classes:
        raise UserError(f"--label {args.label!r} is not one of {', '.join(classes)}")
    if args.source is not None and not args.source.strip():
        raise UserError("--source is empty; name where the photos come from, or leave it out for their file names")
    consent = consent_record(args.consent_file)
    server = StudyServer(args.server, admin_token(args.token_file))
    # Unreachable server, wrong token, missing study: found out before minutes of transfer and rendering.
    server.study(args.study)

    skipped = 0
    with StimulusMaker(args.models_dir, args.web_dist, args.size) as maker:
        for path in args.images:
            problem = _add_photo(maker, server, args, consent, path)
            if problem:
                skipped += 1
                print(f"{path}: {problem}; skipped", file=sys.stderr)
    if skipped:
        print(f"exprgen study add-stimuli: {skipped} of {len(args.images)} photos skipped (see above)",
              file=sys.stderr)
        return 1
    return 0


def _add_photo(maker: StimulusMaker, server: StudyServer, args: argparse.Namespace, consent: dict,
               path: Path) -> str | None:
    """Make one photo's stimuli and upload them; what is wrong with this photo, or None when it went in."""
    from exprgen.face.images import ImageError
    from exprgen.study.client import StudyServerError

    try:
        stimuli = maker.make(path)
    except ImageError as error:
        return str(error)
    if stimuli is None:
        return "no face found"
    try:
        reply = server.upload_stimuli(args.study, stimuli, consent, args.source or path.name, args.label)
    except StudyServerError as error:
        if error.status == 409:  # in the study already (a rerun after a partial one, say): nothing to do
            print(f"{path}: {error}")
            return None
        if error.status != 422:  # about the server or the study, not this photo: the others would fail too
            raise
        return str(error)
    ids = ", ".join(str(stimulus["id"]) for stimulus in reply["stimuli"])
    print(f"{path}: human image {reply['human_image_id']}, {len(reply['stimuli'])} stimuli (ids {ids})")
    return None
