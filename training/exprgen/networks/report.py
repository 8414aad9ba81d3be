"""The evaluation report: markdown with Table 2-style per-class accuracy, a JSON of every number, and PNG
plots (a confusion matrix per test set, per-class accuracy across sets) drawn with Pillow. It holds numbers
and plots only, never an image from the data sets, so it can be committed.
"""

import json
from pathlib import Path

from PIL import Image, ImageDraw, ImageFont

from exprgen.networks.evaluate import Evaluation

# Short class names, the paper's notation (A, D, F, J, N, Sa, Su).
SHORT_NAMES = {"anger": "A", "disgust": "D", "fear": "F", "joy": "J", "neutral": "N", "sadness": "Sa",
               "surprise": "Su"}
INK = (30, 30, 30)
GRID = (200, 200, 200)
HIGH = (31, 78, 160)  # the colour of a confusion cell at 100%
SET_COLOURS = [(31, 78, 160), (90, 150, 220), (160, 200, 240), (220, 120, 40), (60, 160, 90), (150, 90, 170)]


def write_report(evaluations: list[Evaluation], classes: tuple[str, ...], model: Path, model_bytes: bytes,
                 training: dict, out_dir: Path) -> list[Path]:
    """Write README.md, results.json, confusion-<set>.png and per-class.png into out_dir; return the paths."""
    import hashlib

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for evaluation in evaluations:
        path = out_dir / f"confusion-{evaluation.set.key}.png"
        draw_confusion(evaluation, classes).save(path, optimize=True)
        written.append(path)
    bars = out_dir / "per-class.png"
    draw_per_class(evaluations, classes).save(bars, optimize=True)
    results = {
        "model": model.name,
        "sha256": hashlib.sha256(model_bytes).hexdigest(),
        "classes": list(classes),
        "training": training,
        "sets": [e.as_dict(classes) for e in evaluations],
    }
    results_path = out_dir / "results.json"
    results_path.write_text(json.dumps(results, indent=2) + "\n")
    readme = out_dir / "README.md"
    readme.write_text(markdown(evaluations, classes, results, written))
    return [*written, bars, results_path, readme]


def markdown(evaluations: list[Evaluation], classes: tuple[str, ...], results: dict, confusions: list[Path]) -> str:
    short = [SHORT_NAMES.get(c, c) for c in classes]
    training = results["training"]
    lines = [
        "# HCNN evaluation",
        "",
        f"Model `models/{results['model']}` (sha256 `{results['sha256'][:16]}…`), trained by "
        f"`{training['command']}` on {', '.join(training['data'])}: {training['epochs']} epochs, "
        f"{training['seconds'] / 60:.1f} minutes. Written by `exprgen evaluate hcnn`; every number is also in "
        "`results.json`.",
        "",
        "Accuracy (%) overall and per class (the share of each class's images given that class), as the paper's "
        "Table 2. Classes: " + ", ".join(f"{s}: {c}" for s, c in zip(short, classes)) + ".",
        "",
        "| test set | images | accuracy | " + " | ".join(short) + " |",
        "|---|---:|---:|" + "---:|" * len(classes),
    ]
    for e in evaluations:
        cells = ["–" if a is None else f"{100 * a:.1f}" for a in e.per_class]
        lines.append(f"| {e.set.key} | {e.images} | **{100 * e.accuracy:.1f}** | " + " | ".join(cells) + " |")
    lines += ["", "Test sets:", ""]
    lines += [f"- `{e.set.key}`: {e.set.description}." for e in evaluations]
    lines += ["", "![per-class accuracy](per-class.png)", "", "## Confusion matrices", "",
              "Rows: true class; columns: predicted class; each cell the share of its row (and the count).", ""]
    for e, path in zip(evaluations, confusions):
        lines += [f"### {e.set.key}", "", f"![confusion matrix, {e.set.key}]({path.name})", ""]
    return "\n".join(lines)


def _font(size: int) -> ImageFont.FreeTypeFont:
    return ImageFont.load_default(size=size)


def draw_confusion(evaluation: Evaluation, classes: tuple[str, ...], cell: int = 64) -> Image.Image:
    """The HCNN's row-normalised confusion matrix of one test set."""
    return draw_matrix(evaluation.confusion, classes,
                       f"{evaluation.set.key}: accuracy {100 * evaluation.accuracy:.1f}% of {evaluation.images}",
                       "predicted", "rows: true class", cell)


def draw_matrix(confusion, classes: tuple[str, ...], title: str, columns: str, rows: str,
                cell: int = 64) -> Image.Image:
    """A row-normalised (classes x classes) count matrix as a heat map, each cell labelled with its share and
    count; `columns` and `rows` say what the axes are."""
    n = len(classes)
    left, top = 110, 70
    image = Image.new("RGB", (max(left + n * cell + 20, 12 + 8 * len(title)), top + n * cell + 60), "white")
    draw = ImageDraw.Draw(image)
    heading, small, label = _font(16), _font(12), _font(13)
    draw.text((10, 10), title, fill=INK, font=heading)
    draw.text((left, 40), columns, fill=INK, font=label)
    totals = confusion.sum(axis=1)
    for i in range(n):
        y = top + i * cell
        draw.text((10, y + cell // 2 - 8), classes[i], fill=INK, font=label)
        draw.text((left + i * cell + 6, top + n * cell + 8), SHORT_NAMES.get(classes[i], classes[i]), fill=INK,
                  font=label)
        for j in range(n):
            x = left + j * cell
            count = int(confusion[i, j])
            share = count / totals[i] if totals[i] else 0.0
            fill = tuple(round(255 + (h - 255) * share) for h in HIGH)
            draw.rectangle([x, y, x + cell - 1, y + cell - 1], fill=fill, outline=GRID)
            text = (255, 255, 255) if share > 0.5 else INK
            if totals[i]:
                draw.text((x + 6, y + 14), f"{100 * share:.0f}%", fill=text, font=label)
                draw.text((x + 6, y + 34), str(count), fill=text, font=small)
    draw.text((10, top + n * cell + 30), rows, fill=INK, font=small)
    return image


def draw_per_class(evaluations: list[Evaluation], classes: tuple[str, ...]) -> Image.Image:
    """Grouped bars: the HCNN's per-class accuracy, one bar per test set."""
    series = [(f"{e.set.key} ({100 * e.accuracy:.1f}%)", e.per_class) for e in evaluations]
    return draw_bars(series, classes, "HCNN accuracy per class (%)")


def draw_bars(series: list[tuple[str, list[float | None]]], classes: tuple[str, ...], title: str) -> Image.Image:
    """Grouped bars of shares in [0, 1] per class, one bar per (legend label, values) series; None leaves a
    gap."""
    n, sets = len(classes), len(series)
    bar, gap, height = 12, 18, 260
    left, top = 50, 40
    group = sets * bar + gap
    legend_top = top + height + 40
    image = Image.new("RGB", (max(left + n * group + 20, 420), legend_top + 20 * sets + 10), "white")
    draw = ImageDraw.Draw(image)
    font, small = _font(13), _font(11)
    draw.text((10, 10), title, fill=INK, font=_font(16))
    for percent in range(0, 101, 20):
        y = top + height - height * percent / 100
        draw.line([left, y, left + n * group, y], fill=GRID)
        draw.text((10, y - 7), f"{percent}", fill=INK, font=small)
    for c, name in enumerate(classes):
        x0 = left + c * group + gap // 2
        for s, (_, values) in enumerate(series):
            value = values[c]
            if value is None:
                continue
            x = x0 + s * bar
            draw.rectangle([x, top + height - height * value, x + bar - 2, top + height],
                           fill=SET_COLOURS[s % len(SET_COLOURS)])
        draw.text((x0, top + height + 8), SHORT_NAMES.get(name, name), fill=INK, font=font)
    for s, (label, _) in enumerate(series):
        y = legend_top + 20 * s
        draw.rectangle([left, y + 2, left + 12, y + 14], fill=SET_COLOURS[s % len(SET_COLOURS)])
        draw.text((left + 20, y), label, fill=INK, font=font)
    return image
