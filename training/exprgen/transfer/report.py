"""The transfer evaluation's report: README.md (tables, targets met or not), results.json (every number) and
PNG plots (confusion matrices like Fig. 6, agreement per class). Numbers and plots only, never a data-set
image, so it can be committed."""

import json
from pathlib import Path

import numpy as np

from exprgen_core.vocabulary import METHODS
from exprgen.geometry.features import FEATURES, correlation_mean, geometric_correlation
from exprgen.networks.report import SHORT_NAMES, draw_bars, draw_matrix
from exprgen.transfer.evaluate import (READERS, TransferEvaluation, agreement, class_mean, consistency,
                                       rig_strength)

TARGETS = {"primary": 0.90, "secondary": 0.85, "true_label_gap": 0.05, "over_baseline": 0.10,
           "geometric_correlation": 0.6, "strength_median": 0.9, "strength_share": 0.8}


def summarise(evaluation: TransferEvaluation) -> dict:
    """Every figure of the report, over all test sets pooled and per set."""
    k = len(evaluation.classes)
    pooled = {"labels": np.concatenate([s.labels for s in evaluation.sets]),
              "human": np.concatenate([s.human for s in evaluation.sets]),
              "human_features": np.concatenate([s.human_features for s in evaluation.sets]),
              "mirror_features": np.concatenate([s.mirror_features for s in evaluation.sets])}
    hcnn_class = pooled["human"].argmax(1)
    out = {"classes": list(evaluation.classes), "primary": evaluation.primary, "held_out": evaluation.held_out,
           "images": {s.test_set.key: int(len(s.labels)) for s in evaluation.sets},
           "hcnn_accuracy": float((hcnn_class == pooled["labels"]).mean()),
           "hcnn_accuracy_class_mean": class_mean(agreement(pooled["labels"], pooled["human"], k)[1]),
           "characters": {}}
    for name in evaluation.characters:
        out["characters"][name] = {}
        for method in METHODS:
            rigs = np.concatenate([s.methods[method][name].rigs for s in evaluation.sets])
            features = np.concatenate([s.methods[method][name].features for s in evaluation.sets])
            figures = {}
            for reader in READERS:
                readings = np.concatenate([s.methods[method][name].readings[reader] for s in evaluation.sets])
                overall, per_class, confusion = agreement(hcnn_class, readings, k)
                true_overall, true_per_class, _ = agreement(pooled["labels"], readings, k)
                per_set = {}
                for s in evaluation.sets:
                    r = s.methods[method][name].readings[reader]
                    per_set[s.test_set.key] = class_mean(agreement(s.human.argmax(1), r, k)[1])
                figures[reader] = {
                    "agreement": class_mean(per_class), "agreement_overall": overall, "per_class": per_class,
                    "confusion": confusion.tolist(), "true_label": class_mean(true_per_class),
                    "true_label_overall": true_overall, "per_set": per_set,
                }
            correlation = geometric_correlation(pooled["human_features"], features)
            mirror_correlation = geometric_correlation(pooled["mirror_features"], features)
            out["characters"][name][method] = {
                "readers": figures,
                "geometric_correlation": correlation,
                "geometric_correlation_mean": correlation_mean(correlation),
                "geometric_correlation_mirror": mirror_correlation,
                "geometric_correlation_mirror_mean": correlation_mean(mirror_correlation),
                "consistency": consistency(rigs, hcnn_class, k),
                "strength": rig_strength(rigs, pooled["human"], evaluation.middle_strengths[name],
                                         evaluation.classes.index("neutral")),
            }
    return out


def write_report(evaluation: TransferEvaluation, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarise(evaluation)
    classes = evaluation.classes
    written = []
    for name in evaluation.characters:
        for method in METHODS:
            figures = summary["characters"][name][method]["readers"]["scnn"]
            path = out_dir / f"confusion-{name}-{method}.png"
            draw_matrix(np.array(figures["confusion"]), classes,
                        f"{name}, {method}: agreement {100 * figures['agreement']:.1f}% (class mean)",
                        "character (SCNN)", "rows: human (HCNN)").save(path, optimize=True)
            written.append(path)
    series = [(f"{name}, {method} ({100 * summary['characters'][name][method]['readers']['scnn']['agreement']:.1f}%)",
               summary["characters"][name][method]["readers"]["scnn"]["per_class"])
              for name in evaluation.characters for method in METHODS if method == "exprgen" or name == evaluation.primary]
    bars = out_dir / "agreement-per-class.png"
    draw_bars(series, classes, "Perceptual agreement per class (%): SCNN on the character vs HCNN on the human") \
        .save(bars, optimize=True)
    results = out_dir / "results.json"
    results.write_text(json.dumps(summary, indent=2) + "\n")
    readme = out_dir / "README.md"
    readme.write_text(markdown(evaluation, summary))
    return [*written, bars, results, readme]


def _pct(value: float | None) -> str:
    return "–" if value is None or value != value else f"{100 * value:.1f}"


def markdown(evaluation: TransferEvaluation, summary: dict) -> str:
    classes, primary = evaluation.classes, evaluation.primary
    short = [SHORT_NAMES.get(c, c) for c in classes]
    sets = ", ".join(f"{s.test_set.key} ({len(s.labels)}: {s.test_set.description})" for s in evaluation.sets)
    c = summary["characters"]
    lines = [
        "# Transfer evaluation",
        "",
        "Written by `exprgen evaluate transfer`; every number is also in `results.json`. Human test images, "
        f"drawn at random: {sets}. Each method's rig for each character is rendered by the viewer's stage at "
        "128 px and read by the SCNN, and again by the judge (an SCNN trained from random weights on every "
        f"character). The SCNN never trained on {summary['held_out']}.",
        "",
        "Agreement is the paper's protocol with the HCNN standing in for the raters who perceived the human: "
        "the share of faces whose character reads as the class the HCNN gives the human, per HCNN class, "
        "averaged over the classes.",
        "",
        "## Summary (all test sets pooled)",
        "",
        "| character | method | agreement (SCNN) | agreement (judge) | vs true label (SCNN) | geometric correlation |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for name in evaluation.characters:
        for method in METHODS:
            m = c[name][method]
            lines.append(f"| {name} | {method} | {_pct(m['readers']['scnn']['agreement'])} | "
                         f"{_pct(m['readers']['judge']['agreement'])} | {_pct(m['readers']['scnn']['true_label'])} | "
                         f"{m['geometric_correlation_mean']:.2f} |" if m['geometric_correlation_mean'] is not None
                         else f"| {name} | {method} | {_pct(m['readers']['scnn']['agreement'])} | "
                         f"{_pct(m['readers']['judge']['agreement'])} | {_pct(m['readers']['scnn']['true_label'])} | – |")
    lines += ["", f"The HCNN's own accuracy on these images against the true label: "
              f"{_pct(summary['hcnn_accuracy_class_mean'])}% (class mean; {_pct(summary['hcnn_accuracy'])}% overall).",
              "", "## Targets", ""]
    checks = []
    exprgen = {name: c[name]["exprgen"] for name in evaluation.characters}
    for name, m in exprgen.items():
        goal = TARGETS["primary"] if name == primary else TARGETS["secondary"]
        value = m["readers"]["scnn"]["agreement"]
        checks.append((f"{name}: agreement at least {100 * goal:.0f}%", value >= goal, f"{_pct(value)}%"))
    for name, m in exprgen.items():
        gap = summary["hcnn_accuracy_class_mean"] - m["readers"]["scnn"]["true_label"]
        checks.append((f"{name}: vs true label within 5 points of the HCNN", gap <= TARGETS["true_label_gap"],
                       f"{100 * gap:+.1f} points below"))
    for name, m in exprgen.items():
        margin = m["readers"]["scnn"]["agreement"] - c[name]["geometric"]["readers"]["scnn"]["agreement"]
        checks.append((f"{name}: agreement 10 points above the geometric baseline", margin >= TARGETS["over_baseline"],
                       f"{100 * margin:+.1f} points"))
    value = exprgen[primary]["geometric_correlation_mean"]
    checks.append((f"{primary}: mean geometric correlation at least 0.6",
                   value is not None and value >= TARGETS["geometric_correlation"], f"{value:.2f}" if value else "–"))
    for name, m in exprgen.items():
        strength = [v for v in m["strength"]["per_class"] if v is not None]
        lowest_median = min(v["median"] for v in strength)
        lowest_share = min(v["at_least_0_8"] for v in strength)
        checks.append((f"{name}: rig strength, every class: median at least 0.9 of its middle key pose",
                       lowest_median >= TARGETS["strength_median"], f"lowest {lowest_median:.2f}"))
        checks.append((f"{name}: rig strength, every class: at least 80% of faces at 0.8 of it",
                       lowest_share >= TARGETS["strength_share"], f"lowest {_pct(lowest_share)}%"))
    lines += ["| target | met | measured |", "|---|---|---:|"]
    lines += [f"| {text} | {'yes' if met else '**no**'} | {measured} |" for text, met, measured in checks]
    lines += ["", "## Agreement per class (SCNN)", "", "| character | method | " + " | ".join(short) + " |",
              "|---|---|" + "---:|" * len(classes)]
    for name in evaluation.characters:
        for method in METHODS:
            per_class = c[name][method]["readers"]["scnn"]["per_class"]
            lines.append(f"| {name} | {method} | " + " | ".join(_pct(v) for v in per_class) + " |")
    lines += ["", "![agreement per class](agreement-per-class.png)", "", "## Agreement per test set (SCNN, class mean)",
              "", "| character | method | " + " | ".join(s.test_set.key for s in evaluation.sets) + " |",
              "|---|---|" + "---:|" * len(evaluation.sets)]
    for name in evaluation.characters:
        for method in METHODS:
            per_set = c[name][method]["readers"]["scnn"]["per_set"]
            lines.append(f"| {name} | {method} | " + " | ".join(_pct(per_set[s.test_set.key]) for s in evaluation.sets)
                         + " |")
    lines += ["", f"## Geometric consistency ({primary})", "",
              "Per feature, the correlation over the test images between the human's feature and the character's "
              "under the rig. Both methods follow the face mesh's measurement of the human, the one the first two "
              "columns compare with, so its noise counts in their favour; the last two compare with the face mesh "
              "run again on the mirrored crop (the features are left-right symmetric), a second measurement of the "
              "same faces whose noise no rig followed.", "",
              "| feature | exprgen | geometric | exprgen (mirror measurement) | geometric (mirror measurement) |",
              "|---|---:|---:|---:|---:|"]
    for feature in [*FEATURES, None]:
        keys = ("geometric_correlation", "geometric_correlation_mirror")
        values = [c[primary][method][key][feature] if feature else c[primary][method][f"{key}_mean"]
                  for key in keys for method in METHODS]
        label = feature or "**mean**"
        lines.append(f"| {label} | " + " | ".join("–" if v is None else f"{v:.2f}" for v in values) + " |")
    confidence = c[primary]["exprgen"]["strength"]["confidence"]
    lines += ["", "## Rig strength", "",
              f"For the faces the HCNN reads as an expression with probability at least {confidence}: each rig's "
              "strength (the sum of its parameters) over that of the class's middle key pose (`<class>-2`), median "
              "and share of faces at 0.8 or more (neutral left out: its middle pose is a slight blink a neutral "
              "face need not show). Faces per class in brackets.", "",
              "| character | method | " + " | ".join(s for s, cl in zip(short, classes) if cl != "neutral") + " |",
              "|---|---|" + "---:|" * (len(classes) - 1)]
    for name in evaluation.characters:
        for method in METHODS:
            cells = [f"{v['median']:.2f} / {_pct(v['at_least_0_8'])}% ({v['faces']})" if v else "–"
                     for v, cl in zip(c[name][method]["strength"]["per_class"], classes) if cl != "neutral"]
            lines.append(f"| {name} | {method} | " + " | ".join(cells) + " |")
    lines += ["", f"## Consistency across people (Fig. 7, {primary})", "",
              "Mean distance between the rigs of two people the HCNN gives the same class, beside the mean distance "
              "between rigs of different classes: the lower the first against the second, the more alike one "
              "expression's rigs are.", "", "| method | " + " | ".join(short) + " | different classes |",
              "|---|" + "---:|" * (len(classes) + 1)]
    for method in METHODS:
        k = c[primary][method]["consistency"]
        lines.append(f"| {method} | " + " | ".join("–" if v is None else f"{v:.2f}" for v in k["within"])
                     + f" | {k['between']:.2f} |")
    lines += ["", "## Confusion matrices (Fig. 6)", "", "Rows: the HCNN's class for the human; columns: the SCNN's "
              "class for the character.", ""]
    for name in evaluation.characters:
        for method in METHODS:
            lines += [f"![{name}, {method}](confusion-{name}-{method}.png)"]
    return "\n".join(lines) + "\n"
