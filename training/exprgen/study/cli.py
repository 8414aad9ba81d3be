"""`exprgen study`: a rating study's life on a running study server, from the terminal.

    exprgen study template > study.toml                  # every setting, commented
    exprgen study create study.toml                      # prints the id and the links for Prolific, MTurk, ...
    exprgen study add-stimuli --study 3 --consent-file consent.json [--label joy] photo.jpg ...
    exprgen study list | show 3 | pause 3 | open 3 | close 3
    exprgen study results 3 [--by majority] [--json results.json]
    exprgen study export 3 --format csv [--out responses.csv]

Every action takes --server (default http://127.0.0.1:8000, `npm start`'s address) and the admin token from
--token-file or the server setting EXPRGEN_ADMIN_TOKEN, never the command line, where other users of the
machine could read it. Only add-stimuli needs the full install (it renders the characters).
"""

from __future__ import annotations

import argparse
import json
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


DEFAULT_SERVER = "http://127.0.0.1:8000"
STATUS_MEANINGS = {
    "open": "raters may join and answer",
    "paused": "no new sessions; running ones go on to their end",
    "closed": "no new sessions and no more answers; everything stored stays for the results and exports",
}
STATUS_OF_ACTION = {"open": "open", "pause": "paused", "close": "closed"}


def add_study_command(commands: argparse._SubParsersAction) -> None:
    """Register `exprgen study` and its actions."""
    study = commands.add_parser("study", help="rating studies on a study server (admin)",
                                description="Create, fill, run and read a rating study of a running `exprgen serve`.")
    actions = study.add_subparsers(dest="action", required=True, metavar="ACTION")
    server = argparse.ArgumentParser(add_help=False)
    server.add_argument("--server", default=DEFAULT_SERVER, metavar="URL",
                        help="the study server (default: %(default)s)")
    server.add_argument("--token-file", type=Path, metavar="PATH",
                        help="a file holding the admin token (default: the EXPRGEN_ADMIN_TOKEN setting)")

    template = actions.add_parser("template", help="print a study's settings file to edit, every field commented",
                                  description="Print a TOML file of a study's settings (every field, what it "
                                  "means, its default) to edit and give to `exprgen study create`.")
    template.set_defaults(run=_template)

    create = actions.add_parser("create", parents=[server], help="create a study from a settings file",
                                description="Create a study from a TOML or JSON file (`exprgen study template` "
                                "writes one); prints its id and the rater links for Prolific, MTurk and "
                                "participants without a platform.")
    create.add_argument("file", type=Path, metavar="FILE", help="the settings, .toml or .json")
    create.set_defaults(run=_create)

    listing = actions.add_parser("list", parents=[server], help="every study, newest first, with its progress")
    listing.set_defaults(run=_list)

    show = actions.add_parser("show", parents=[server], help="a study's progress, raters and links",
                              description="The monitor: status, raters by status, ratings done and needed, "
                              "stimuli per character and method, and the links.")
    show.add_argument("study", type=int, metavar="ID")
    show.add_argument("--settings", action="store_true",
                      help="print the study's settings as a file for `exprgen study create` instead (to copy it)")
    show.set_defaults(run=_show)

    for action, status in STATUS_OF_ACTION.items():
        change = actions.add_parser(action, parents=[server], help=f"{action} a study: {STATUS_MEANINGS[status]}")
        change.add_argument("study", type=int, metavar="ID")
        change.set_defaults(run=_change_status, status=status)

    results = actions.add_parser("results", parents=[server], help="the figures of the results page, as text",
                                 description="Recognition accuracy per class (the paper's Table 2), closeness "
                                 "with 95%% intervals (Fig. 8), the confusion of person and character (Fig. 6) "
                                 "and Krippendorff's alpha; and, for each that cannot be computed, why.")
    results.add_argument("study", type=int, metavar="ID")
    results.add_argument("--by", choices=("known", "majority"), default="known",
                         help="each stimulus's class: the photo's known label, or the expression most raters saw "
                         "in the person (default: %(default)s)")
    results.add_argument("--json", type=Path, metavar="PATH", help="also write every figure to this JSON file")
    results.set_defaults(run=_results)

    export = actions.add_parser("export", parents=[server], help="every response, to a CSV or JSON file",
                                description="Every response of the study (a screened-out rater's marked "
                                "excluded), as the server's CSV or JSON export, written to a file.")
    export.add_argument("study", type=int, metavar="ID")
    export.add_argument("--format", choices=("csv", "json"), default="csv", help="default: %(default)s")
    export.add_argument("--out", type=Path, metavar="PATH",
                        help="the file to write (default: study-ID-responses.FORMAT here)")
    export.add_argument("--force", action="store_true", help="replace the file if it exists")
    export.set_defaults(run=_export)

    add = actions.add_parser(
        "add-stimuli", parents=[server],
        help="face photos to stimuli: both methods, every character, rendered and uploaded",
        description="For each photo: the largest face, every character's rig by ExprGen and by the geometric "
        "baseline (as `exprgen transfer` gives them), a render of each, all uploaded with the photo and its "
        "consent record as one stimulus per (character, method). A photo without a face, or one the server "
        "refuses, is skipped and reported, and the command then exits non-zero.")
    add.add_argument("images", nargs="+", type=Path, metavar="IMAGE", help="photos of human faces")
    add.add_argument("--study", type=int, required=True, metavar="ID", help="the study's id")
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


def _server(args: argparse.Namespace) -> StudyServer:
    from exprgen.study.client import StudyServer

    return StudyServer(args.server, admin_token(args.token_file))


def _print_links(study: dict) -> None:
    links = study["links"]
    print(f"  Prolific: {links['prolific']}")
    print(f"  MTurk:    {links['mturk']}  (ExternalQuestion: MTurk adds workerId, assignmentId, hitId, "
          "turkSubmitTo)")
    print(f"  direct:   {links['direct']}  (PARTICIPANT: each participant's id)")
    print(f"  results:  {links['results']}")


def _template(args: argparse.Namespace) -> int:
    from exprgen.study.settings import study_template

    sys.stdout.write(study_template())
    return 0


def _create(args: argparse.Namespace) -> int:
    from exprgen.study.settings import read_study_file

    settings = read_study_file(args.file)
    study = _server(args).create_study(settings)
    print(f"study {study['id']} created ({study['status']}): {study['title']!r}")
    _print_links(study)
    print(f"next: exprgen study add-stimuli --study {study['id']} --consent-file CONSENT.json PHOTO ...")
    return 0


def _progress(done: int, needed: int) -> str:
    return f"{done}/{needed}" + (f" ({100 * done / needed:.0f}%)" if needed else "")


def _list(args: argparse.Namespace) -> int:
    studies = _server(args).studies()
    if not studies:
        print("no studies yet: `exprgen study template > study.toml`, edit it, then `exprgen study create study.toml`")
        return 0
    print(f"{'id':>4}  {'status':<7} {'stimuli':>7} {'raters':>6}  {'ratings':<16} {'created':<20} title")
    for study in studies:
        print(f"{study['id']:>4}  {study['status']:<7} {study['stimuli']:>7} {study['raters']:>6}  "
              f"{_progress(study['ratings_completed'], study['ratings_needed']):<16} {study['created_at'][:19]:<20} "
              f"{study['title']}")
    return 0


def _show(args: argparse.Namespace) -> int:
    monitor = _server(args).study(args.study)
    study = monitor["study"]
    if args.settings:
        from exprgen.study.settings import settings_toml

        sys.stdout.write(settings_toml(study, f"The settings of study {study['id']} ({study['title']}), for "
                                              "`exprgen study create THIS_FILE` (a copy without its stimuli)."))
        return 0
    print(f"study {study['id']}: {study['title']!r}, {study['status']} ({STATUS_MEANINGS[study['status']]})")
    print(f"  ratings:   {_progress(monitor['ratings_completed'], monitor['ratings_needed'])} "
          f"({study['ratings_per_stimulus']} per stimulus), {monitor['responses']} answers")
    print("  raters:    " + ", ".join(f"{count} {status.replace('_', ' ')}"
                                      for status, count in monitor["raters"].items()))
    kinds: dict[tuple[str, str], int] = {}
    for stimulus in monitor["stimuli"]:
        key = (stimulus["character"], stimulus["method"])
        kinds[key] = kinds.get(key, 0) + 1
    labelled = sum(stimulus["known_label"] is not None for stimulus in monitor["stimuli"])
    print(f"  stimuli:   {len(monitor['stimuli'])}, {labelled} with a known label"
          + ("".join(f"; {character} by {method} {n}" for (character, method), n in sorted(kinds.items()))))
    _print_links(study)
    return 0


def _change_status(args: argparse.Namespace) -> int:
    study = _server(args).set_status(args.study, args.status)
    print(f"study {study['id']}: {study['status']} ({STATUS_MEANINGS[study['status']]})")
    return 0


def _percent(cell: dict) -> str:
    return "-" if cell["accuracy"] is None else f"{100 * cell['accuracy']:.0f}% ({cell['correct']}/{cell['total']})"


def _results(args: argparse.Namespace) -> int:
    from exprgen_core.files import write_atomically
    from exprgen_core.vocabulary import METHODS

    results = _server(args).results(args.study, args.by)
    if args.json:
        write_atomically(args.json, json.dumps(results, indent=1).encode())
    notes, grouping, classes = results["notes"], results["grouping"], results["classes"]
    by = "its known label" if grouping["by"] == "known" else "the raters' majority label of the person"
    print(f"study {args.study}: {results['raters']} raters, {results['responses']} answers; each stimulus classed by "
          f"{by} ({grouping['classed']} of {grouping['stimuli']} answered stimuli"
          + (f", {grouping['ties']} people tied" if grouping["ties"] else "") + ")")
    print("\nRecognition accuracy (Table 2): the share of answers naming the class")
    if "accuracy" in notes:
        print(f"  {notes['accuracy']}")
    else:
        series = {"human": results["accuracy"]["human"],
                  **{method: results["accuracy"]["character"][method] for method in METHODS}}
        print((f"  {'':<10}" + "".join(f"{name:<18}" for name in series)).rstrip())
        for name in classes:
            print((f"  {name:<10}" + "".join(f"{_percent(cells[name]):<18}" for cells in series.values())).rstrip())
    print("\nCloseness of character to person, 1 to 5 (Fig. 8): mean [95% interval] (n)")
    if "closeness" in notes:
        print(f"  {notes['closeness']}")
    else:
        for method in METHODS:
            cells = results["closeness"][method]
            print(f"  {method}: " + "; ".join(
                f"{name} {cell['mean']:.2f}" + (f" [{cell['ci_low']:.2f}, {cell['ci_high']:.2f}]"
                                                 if cell["ci_low"] is not None else "") + f" ({cell['n']})"
                for name, cell in cells.items()))
    print("\nPerson vs. character (Fig. 6): assignments where both were seen as the same expression")
    if "confusion" in notes:
        print(f"  {notes['confusion']}")
    else:
        for method, counts in results["confusion"]["counts"].items():
            total = sum(map(sum, counts))
            same = sum(counts[i][i] for i in range(len(counts)))
            print(f"  {method}: {_progress(same, total)}")
    alpha = results["alpha"]
    print("\nKrippendorff's alpha (stimuli as units): " + ", ".join(
        f"{name.replace('_', ' ')} {'undefined' if value is None else f'{value:.3f}'}" for name, value in alpha.items()))
    if "alpha" in notes:
        print(f"  {notes['alpha']}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from exprgen_core.files import write_atomically

    out = args.out or Path(f"study-{args.study}-responses.{args.format}")
    if out.exists() and not args.force:
        raise UserError(f"{out} exists; give --force to replace it, or --out another file")
    data = _server(args).export(args.study, args.format)
    write_atomically(out, data)
    print(f"{out}: study {args.study}'s responses ({args.format}, {len(data):,} bytes)")
    return 0
