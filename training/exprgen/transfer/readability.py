"""`exprgen evaluate readability`: what a person sees in the characters, where the networks' own agreement
cannot tell (the SCNN sees differences no person notices at a glance).

Two measures, on CK+'s sequences (`ckplus/peak_neutral.tar.gz`: each sequence's first, neutral frame and its
peak frame), of the subjects CK+'s split holds out (`exprgen.data.expressions.ckplus_held_out`; the HCNN
trains on the others):

- **Continuity.** A face's neutral frame turned into its peak, and one subject's peak of one class into
  their peak of another, in ten steps, cross-dissolved and again morphed along the faces' meshes, each step
  through `exprgen transfer --face-crop`'s networks: the largest change of any rig parameter from one step
  to the next, per character. A slow change of face should be a slow change of rig.
- **Blind sheets**, for a person to name. Faces drawn per true class (the sequences' peaks, the neutral
  frames), every character rendered at each face's rig, shuffled and numbered, one sheet per character; and
  each character's key poses the same way. The key (which face, the HCNN's class, the true class) is written
  to a folder of its own, `key/`, to be read only after the sheets are named. `--score` reads the names
  a person wrote (`names-<sheet>.txt`, one `NUMBER CLASS` a line) and scores them against the key.
"""

import io
import json
import tarfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw
from tqdm import tqdm

from exprgen.data.expressions import ckplus_held_out
from exprgen_core.errors import UserError
from exprgen.geometry.features import geometric_features
from exprgen.face.morph import morph
from exprgen.geometry.human import CropLandmarker, crop_points
from exprgen_core.paths import SHARED_DATA_DIR
from exprgen.transfer.runtime import TransferNetworks

SEQUENCES_TARBALL = "ckplus/peak_neutral.tar.gz"
PAIR_STEPS = 10
BLENDS = ("dissolve", "morph")
"""How the frames between two faces are made: cross-dissolved (a ghost of both), or morphed along their face
meshes (a face changing its expression; what a camera sees, as near as two photos give)."""
STEP_LIMIT = 0.15
"""The largest change of a rig parameter from one step to the next that counts as continuous."""
SHEET_SIZE = 256
"""Each render's side on a sheet: the size the viewer shows a character at."""
SHEET_COLUMNS = 7
KEY_DIR = "key"
NAMES_PREFIX = "names-"


@dataclass(frozen=True)
class Sequence:
    """One CK+ sequence: its subject, its peak's class, its neutral first frame and its peak frame."""

    subject: str
    name: str  # "S010_004"
    label: str
    neutral: np.ndarray  # (48, 48) uint8
    peak: np.ndarray  # (48, 48) uint8


def load_sequences(data_dir: Path = SHARED_DATA_DIR, held_out: bool = True) -> list[Sequence]:
    """Every sequence of `peak_neutral.tar.gz` of a held-out subject (or, with `held_out` False, of a training
    subject) with both a peak of one of the seven classes and its first frame, sorted by name."""
    tarball = data_dir / SEQUENCES_TARBALL
    if not tarball.is_file():
        raise UserError(f"{tarball} is missing; the data sets live in {data_dir} (see its README.md)")
    frames: dict[str, tuple[str, np.ndarray]] = {}
    with tarfile.open(tarball, "r:gz") as archive:
        for member in archive:
            if member.isfile() and member.name.endswith(".png") and ckplus_held_out(member.name) == held_out:
                label, file = member.name.split("/")
                image = Image.open(io.BytesIO(archive.extractfile(member).read())).convert("L")
                frames[file] = (label, np.asarray(image))
    sequences = []
    for file, (label, peak) in sorted(frames.items()):
        name = file[:8]
        first = frames.get(f"{name}_00000001.png")
        if label in ("neutral", "contempt") or first is None:
            continue
        sequences.append(Sequence(name[:4], name, label, first[1], peak))
    return sequences


def dissolve(start: np.ndarray, end: np.ndarray, steps: int = PAIR_STEPS) -> np.ndarray:
    """(steps + 1, H, W) uint8: `start` cross-dissolved into `end`, both ends included."""
    weights = np.linspace(0.0, 1.0, steps + 1)[:, None, None]
    return np.round((1 - weights) * start.astype(np.float64) + weights * end.astype(np.float64)).astype(np.uint8)


def face_pairs(sequences: list[Sequence]) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, start, end): every sequence's neutral frame to its peak, and for each subject with peaks of two
    or more classes, each peak to the next class's peak (in the classes' order)."""
    pairs = [(f"{s.name} neutral->{s.label}", s.neutral, s.peak) for s in sequences]
    by_subject: dict[str, dict[str, Sequence]] = {}
    for s in sequences:
        by_subject.setdefault(s.subject, {}).setdefault(s.label, s)
    for subject, peaks in sorted(by_subject.items()):
        labels = sorted(peaks)
        for a, b in zip(labels, labels[1:]):
            pairs.append((f"{subject} {a}->{b}", peaks[a].peak, peaks[b].peak))
    return pairs


def pair_frames(pairs: list[tuple[str, np.ndarray, np.ndarray]], blend: str, steps: int = PAIR_STEPS
                ) -> np.ndarray:
    """(len(pairs) * (steps + 1), 48, 48) uint8: each pair's frames, one after another, by `blend`: "dissolve"
    (the two images cross-dissolved) or "morph" (exprgen.face.morph, along the two faces' meshes)."""
    if blend == "dissolve":
        return np.concatenate([dissolve(start, end, steps) for _, start, end in pairs])
    if blend != "morph":
        raise ValueError(f"pair_frames: blend is one of {', '.join(BLENDS)}, not {blend!r}")
    with CropLandmarker(threads=1) as landmarker:
        return np.concatenate([morph(start, end, landmarker.landmarks(start)[:, :2], landmarker.landmarks(end)[:, :2],
                                     steps) for _, start, end in pairs])


def _steps(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pairs, steps + 1, D) -> per pair, the largest change of any of the D values from one step to the next,
    and that largest step of the value that changes most overall, as a share of its whole change."""
    step = np.abs(np.diff(values, axis=1))  # (pairs, steps, D)
    whole = np.abs(values[:, -1] - values[:, 0])  # (pairs, D)
    most = whole.argmax(1)
    rows = np.arange(len(values))
    return step.max(axis=(1, 2)), step.max(1)[rows, most] / np.maximum(whole[rows, most], 1e-9)


def measure_continuity(networks: TransferNetworks, pairs: list[tuple[str, np.ndarray, np.ndarray]], blend: str,
                       steps: int = PAIR_STEPS) -> dict:
    """Each pair's `blend` frames (pair_frames) through the networks. Per character, the largest parameter
    change from one step to the next of each pair: median, 90th percentile, largest (and which pair), the
    share of pairs within STEP_LIMIT, and the median share of the whole change that the largest step carries
    (ten even steps: 0.1); the same share for the HCNN's probabilities, where a jump would start."""
    frames = pair_frames(pairs, blend, steps)
    result = networks.transfer(frames, geometric_features(crop_points(frames)))
    _, expression_share = _steps(result.expression.reshape(len(pairs), steps + 1, -1))
    out = {"blend": blend, "pairs": len(pairs), "steps": steps, "limit": STEP_LIMIT,
           "hcnn_share": float(np.median(expression_share)), "characters": {}}
    for name, rigs in result.rigs.items():
        per_pair, share = _steps(rigs.reshape(len(pairs), steps + 1, -1))
        worst = int(per_pair.argmax())
        out["characters"][name] = {
            "median": float(np.median(per_pair)), "p90": float(np.percentile(per_pair, 90)),
            "max": float(per_pair[worst]), "worst": pairs[worst][0],
            "within_limit": float(np.mean(per_pair <= STEP_LIMIT)), "share": float(np.median(share)),
        }
    return out


def measure_faint_readings(networks: TransferNetworks, render_size: int = 128) -> dict:
    """Whether the SCNN still claims expressions nobody sees: every expressive key pose of every character,
    scaled to half the visibility threshold (exprgen.geometry.visibility), rendered and read; per character
    the share read as neutral, beside the share of the key poses themselves read as their class."""
    from exprgen.data.characters import character_crop, crop_renders
    from exprgen.geometry.visibility import VISIBLE_PIXELS, PoseVisibility
    from exprgen.render.renderer import CharacterRenderer

    out = {"scale_to_pixels": VISIBLE_PIXELS / 2, "characters": {}}
    with CharacterRenderer(models_dir=networks.models_dir) as renderer:
        for entry in networks.manifest["characters"]:
            name = entry["name"]
            parameters = [p["name"] for p in entry["parameters"]]
            poses = [pose for pose in entry["keyPoses"] if pose["class"] != "neutral"]
            rigs = np.array([[pose["rig"].get(p, 0.0) for p in parameters] for pose in poses])
            pixels = PoseVisibility.load(entry, networks.models_dir).pixels(rigs)
            faint = rigs * (VISIBLE_PIXELS / 2 / pixels)[:, None]
            crop = character_crop(entry, render_size)

            def read(batch: np.ndarray) -> np.ndarray:
                frames = renderer.render_frames(name, [dict(zip(parameters, map(float, r))) for r in batch],
                                                render_size)
                return networks.perceive(crop_renders(frames, crop), name).argmax(1)

            labels = np.array([networks.classes.index(pose["class"]) for pose in poses])
            out["characters"][name] = {
                "poses": len(poses),
                "key_poses_read_as_their_class": float(np.mean(read(rigs) == labels)),
                "faint_read_as_neutral": float(np.mean(read(faint) == networks.classes.index("neutral"))),
            }
    return out


def draw_sheet(renders: list[np.ndarray], title: str) -> Image.Image:
    """Renders in a grid, each numbered from 1 in its corner, under a title."""
    rows = -(-len(renders) // SHEET_COLUMNS)
    sheet = Image.new("RGB", (SHEET_COLUMNS * SHEET_SIZE, rows * SHEET_SIZE + 28), "white")
    draw = ImageDraw.Draw(sheet)
    draw.text((8, 8), title, fill="black")
    for i, render in enumerate(renders):
        x, y = (i % SHEET_COLUMNS) * SHEET_SIZE, (i // SHEET_COLUMNS) * SHEET_SIZE + 28
        sheet.paste(Image.fromarray(render[..., :3]).resize((SHEET_SIZE, SHEET_SIZE)), (x, y))
        draw.rectangle((x + 2, y + 2, x + 34, y + 22), fill="white")
        draw.text((x + 6, y + 6), str(i + 1), fill="black")
    return sheet


def write_sheets(networks: TransferNetworks, sequences: list[Sequence], out_dir: Path, per_class: int,
                 seed: int = 0) -> list[Path]:
    """Blind sheets of `per_class` faces per true class (peaks; neutral first frames) and of every key pose,
    per character, with their key in out_dir/key/ and an empty names file beside each sheet."""
    from exprgen.render.renderer import CharacterRenderer

    rng = np.random.default_rng(seed)
    faces = []
    for label in networks.classes:
        pool = ([(s.name + "_00000001", s.neutral) for s in sequences] if label == "neutral"
                else [(s.name, s.peak) for s in sequences if s.label == label])
        if len(pool) < per_class:
            raise UserError(f"{SEQUENCES_TARBALL} has {len(pool)} {label} faces, fewer than --per-class {per_class}")
        faces += [(label, *pool[i]) for i in sorted(rng.choice(len(pool), per_class, replace=False))]
    crops = np.stack([crop for _, _, crop in faces])
    result = networks.transfer(crops, geometric_features(crop_points(crops)))
    hcnn = result.expression.argmax(1)
    entries = {entry["name"]: entry for entry in networks.manifest["characters"]}
    out_dir.mkdir(parents=True, exist_ok=True)
    written, key = [], {}
    with CharacterRenderer(models_dir=networks.models_dir) as renderer:
        for name in tqdm(networks.rig_outputs, desc="sheets", leave=False):
            parameters = networks.parameters[name]
            sheets = {
                f"faces-{name}": [
                    ({"face": file, "true": label, "hcnn": networks.classes[hcnn[i]]},
                     dict(zip(parameters, map(float, result.rigs[name][i]))))
                    for i, (label, file, _) in enumerate(faces)],
                f"poses-{name}": [({"pose": pose["name"], "true": pose["class"], "intensity": pose["intensity"]},
                                   pose["rig"]) for pose in entries[name]["keyPoses"]],
            }
            for sheet, items in sheets.items():
                paths, key[sheet] = write_blind_sheet(
                    out_dir, sheet, items, lambda rigs: renderer.render_frames(name, rigs, SHEET_SIZE),
                    networks.classes, rng)
                written += paths
    return [*written, write_key(out_dir, key)]


def write_blind_sheet(out_dir: Path, sheet: str, items: list[tuple[dict, dict]],
                      render: Callable[[list[dict]], np.ndarray], classes: tuple[str, ...],
                      rng: np.random.Generator) -> tuple[list[Path], list[dict]]:
    """One blind sheet, out_dir/<sheet>.png: `items` (what the key says of a render, its rig) shuffled by `rng`,
    drawn by `render` (rigs to (N, H, W, 3) frames) and numbered, with an empty names file beside it (one a
    person filled in is kept). Returns the two paths and the sheet's key, in the sheet's order."""
    order = rng.permutation(len(items))
    renders = render([items[i][1] for i in order])
    path = out_dir / f"{sheet}.png"
    draw_sheet(list(renders), f"{sheet}: name each one's expression ({', '.join(classes)})").save(path, optimize=True)
    names = out_dir / f"{NAMES_PREFIX}{sheet}.txt"
    if not names.exists():  # never overwrite what a person wrote
        names.write_text("".join(f"{n + 1} \n" for n in range(len(items))))
    return [path, names], [{"number": n + 1, **items[i][0]} for n, i in enumerate(order)]


def write_key(out_dir: Path, key: dict[str, list[dict]]) -> Path:
    """Every sheet's key (sheet name to write_blind_sheet's key) in out_dir/key/key.json, apart from the
    sheets, where score_sheets reads it."""
    path = out_dir / KEY_DIR / "key.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(key, indent=1) + "\n")
    return path


def read_names(path: Path, count: int, classes: tuple[str, ...]) -> dict[int, str]:
    """A names file: one `NUMBER CLASS` a line for numbers 1..count; UserError naming the line at fault."""
    names = {}
    for line_number, line in enumerate(path.read_text().splitlines(), 1):
        words = line.split()
        if not words:
            continue
        if len(words) != 2 or not words[0].isdigit() or not 1 <= int(words[0]) <= count:
            raise UserError(f"{path}:{line_number}: write `NUMBER CLASS` with a number from 1 to {count}, not "
                            f"{line!r}")
        if words[1] not in classes:
            raise UserError(f"{path}:{line_number}: {words[1]!r} is not a class ({', '.join(classes)})")
        names[int(words[0])] = words[1]
    missing = sorted(set(range(1, count + 1)) - names.keys())
    if missing:
        raise UserError(f"{path}: no name for {', '.join(map(str, missing))}; name every render on the sheet")
    return names


def score_sheets(out_dir: Path, classes: tuple[str, ...]) -> dict:
    """Every named sheet scored against the key: faces against the HCNN's class (and the true class), per
    class; key poses per intensity. Each sheet's `names` are the names themselves, by number."""
    key_path = out_dir / KEY_DIR / "key.json"
    if not key_path.is_file():
        raise UserError(f"{key_path} is missing: run `exprgen evaluate readability` first to write the sheets")
    key = json.loads(key_path.read_text())
    scores = {}
    for sheet, items in key.items():
        path = out_dir / f"{NAMES_PREFIX}{sheet}.txt"
        if not path.is_file() or not any(len(line.split()) == 2 for line in path.read_text().splitlines()):
            continue
        names = read_names(path, len(items), classes)
        if sheet.startswith("faces-"):
            hcnn = [names[item["number"]] == item["hcnn"] for item in items]
            true = [names[item["number"]] == item["true"] for item in items]
            per_class = {c: [sum(h for h, item in zip(hcnn, items) if item["hcnn"] == c),
                             sum(1 for item in items if item["hcnn"] == c)] for c in classes}
            scores[sheet] = {"renders": len(items), "agree_hcnn": sum(hcnn), "agree_true": sum(true),
                             "per_hcnn_class": per_class}
        else:
            by_level: dict[str, list[int]] = {}  # the pose's number in its class: 1 faint, 2 clear, 3 full
            for item in items:
                tally = by_level.setdefault(item["pose"].rsplit("-", 1)[1], [0, 0])
                tally[0] += names[item["number"]] == item["true"]
                tally[1] += 1
            scores[sheet] = {"renders": len(items), "right": sum(v[0] for v in by_level.values()),
                             "per_level": dict(sorted(by_level.items()))}
        scores[sheet]["names"] = [names[item["number"]] for item in items]
    if not scores:
        raise UserError(f"no sheet in {out_dir} is named yet: write `NUMBER CLASS` lines in its "
                        f"{NAMES_PREFIX}<sheet>.txt")
    return scores


def namings_of(scores: list[dict] | dict | None) -> list[dict]:
    """A results.json's "scores" as its namings, one a namer ({"named_by", "sheets"}); a single naming (a dict)
    is what results.json held before there could be several."""
    return [] if scores is None else [scores] if isinstance(scores, dict) else scores


def add_naming(scores: list[dict] | dict | None, named_by: str | None, sheets: dict) -> list[dict]:
    """A results.json's "scores" with `sheets`, score_sheets' scores of what `named_by` wrote, in place of that
    namer's earlier naming. Every namer writes in the same names files, so the names already scored are kept
    here (each sheet's `names`), not there."""
    return [naming for naming in namings_of(scores) if naming["named_by"] != named_by] + [
        {"named_by": named_by, "sheets": sheets}]


def write_results(out_dir: Path, continuity: list[dict] | None = None, faint: dict | None = None,
                  scores: dict | None = None, named_by: str | None = None) -> list[Path]:
    """results.json (what is given, over what was there) and README.md from it; `continuity`: measure_continuity's
    results, one per blend."""
    path = out_dir / "results.json"
    results = json.loads(path.read_text()) if path.is_file() else {}
    if continuity is not None:
        results["continuity"] = {measured["blend"]: measured for measured in continuity}
    if faint is not None:
        results["faint"] = faint
    if scores is not None:
        results["scores"] = add_naming(results.get("scores"), named_by, scores)
    path.write_text(json.dumps(results, indent=2) + "\n")
    readme = out_dir / "README.md"
    readme.write_text(markdown(results))
    return [path, readme]


def markdown(results: dict) -> str:
    lines = ["# Readability: what a person sees", "",
             "Written by `exprgen evaluate readability` (sheets and continuity) and `exprgen evaluate readability "
             "--score` (a person's names); every number is also in `results.json`. Faces: the sequences of CK+'s "
             f"held-out subjects (`{SEQUENCES_TARBALL}`); no stage trains on them.", ""]
    for blend, measured in results.get("continuity", {}).items():
        made = ("cross-dissolved: a ghost of both faces" if blend == "dissolve"
                else "morphed along the two faces' meshes (`exprgen.face.morph`): one face changing its expression")
        lines += [f"## Continuity: {blend}s", "",
                  f"{measured['pairs']} pairs of {measured['steps']} steps, {made} (each sequence's neutral frame "
                  "into its peak, and each subject's peak of one class into their peak of the next): the largest "
                  "change of any rig parameter from one step to the next, per pair; and the share of its whole "
                  "change that the largest step carries (median; ten even steps: 10%). The HCNN's probabilities "
                  f"carry {100 * measured['hcnn_share']:.0f}% of theirs in one step.", "",
                  f"| character | median | 90th percentile | largest (pair) | within {measured['limit']} | "
                  "largest step's share |", "|---|---:|---:|---:|---:|---:|"]
        for name, m in measured["characters"].items():
            lines.append(f"| {name} | {m['median']:.3f} | {m['p90']:.3f} | {m['max']:.3f} ({m['worst']}) | "
                         f"{100 * m['within_limit']:.1f}% | {100 * m['share']:.0f}% |")
        lines.append("")
    faint = results.get("faint")
    if faint:
        lines += ["## What the SCNN claims of poses nobody sees", "",
                  "Every expressive key pose of each character rendered as it is, and again scaled so that it "
                  f"moves {faint['scale_to_pixels']:g} px in a 256 px render (half the visibility threshold), "
                  "read by the SCNN (what the viewer's \"Reads as\" shows).", "",
                  "| character | key poses read as their class | scaled below the threshold, read as neutral |",
                  "|---|---:|---:|"]
        for name, m in faint["characters"].items():
            lines.append(f"| {name} | {100 * m['key_poses_read_as_their_class']:.0f}% of {m['poses']} | "
                         f"{100 * m['faint_read_as_neutral']:.0f}% |")
        lines.append("")
    namings = namings_of(results.get("scores"))
    if namings:
        lines += ["## Blind sheets, named by a person", ""]
        for naming in namings:
            lines += face_scores_table(naming)
            poses = {sheet: s for sheet, s in naming["sheets"].items() if "per_level" in s}
            if poses:
                lines += ["", "| key poses | renders | named right | faint (1) | clear (2) | full (3) |",
                          "|---|---:|---:|---:|---:|---:|"]
            for sheet, s in poses.items():
                levels = [f"{a}/{n}" for a, n in (s["per_level"].get(k, [0, 0]) for k in ("1", "2", "3"))]
                lines.append(f"| {sheet} | {s['renders']} | {s['right']} | " + " | ".join(levels) + " |")
            lines.append("")
    return "\n".join(lines) + "\n"


def face_scores_table(naming: dict) -> list[str]:
    """Markdown lines: who named the sheets, and per face sheet of one naming ({"named_by", "sheets"}: score_sheets'
    scores) its agreement with the HCNN's class and the true class."""
    lines = [f"Named by: {naming['named_by'] or 'not said'}. Each sheet's renders were shuffled and numbered; "
             "the names were written before the key was read."]
    faces = {sheet: s for sheet, s in naming["sheets"].items() if "agree_hcnn" in s}
    if faces:
        lines += ["", "| sheet | renders | agree with the HCNN | agree with the true class | per HCNN class |",
                  "|---|---:|---:|---:|---|"]
    for sheet, s in faces.items():
        per_class = ", ".join(f"{c} {a}/{n}" for c, (a, n) in s["per_hcnn_class"].items() if n)
        lines.append(f"| {sheet} | {s['renders']} | {s['agree_hcnn']} ({100 * s['agree_hcnn'] / s['renders']:.0f}%) "
                     f"| {s['agree_true']} | {per_class} |")
    return lines
