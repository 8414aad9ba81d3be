"""A study's tables, from its exported response rows (`routes.exports.response_rows`).

Only the answers of raters who were not screened out count. The class of a stimulus is its human image's
known label; stimuli without one (unlabelled photos) count for agreement only.
- Recognition accuracy per class (the paper's Table 2): for humans, the share of human_label answers equal
  to the known label; for characters, per method, the share of character_label answers equal to it.
- Confusion (Fig. 6), per method: how often a rater who saw the human as h saw the character as c, pairing
  the two answers of one assignment.
- Closeness (Fig. 8), per method and class: mean, standard deviation, n and a 95% confidence interval
  (Student's t).
- Krippendorff's alpha with stimuli as units: nominal for each label question, ordinal for closeness.
"""

import math
from collections import Counter, defaultdict
from collections.abc import Hashable, Iterable

from scipy.stats import t as student_t

from exprgen_server.models import EXPRESSIONS, METHODS

CONFIDENCE = 0.95


def krippendorff_alpha(units: Iterable[Iterable[Hashable]], level: str) -> float | None:
    """Krippendorff's alpha of the values each unit got (one list per unit, one value per rater).

    `level` is "nominal" (any two different values disagree equally) or "ordinal" (values are ranks: the
    disagreement of c and k grows with how many values lie between them). Units with fewer than two values
    are not pairable and are left out. None when there is no expected disagreement (fewer than two values
    in all, or every value the same), where alpha is undefined.
    """
    if level not in ("nominal", "ordinal"):
        raise ValueError(f"krippendorff_alpha: level must be nominal or ordinal, not {level!r}")
    coincidences: Counter = Counter()
    for unit in units:
        values = list(unit)
        m = len(values)
        if m < 2:
            continue
        for i, c in enumerate(values):
            for j, k in enumerate(values):
                if i != j:
                    coincidences[c, k] += 1 / (m - 1)
    totals: Counter = Counter()
    for (c, _k), weight in coincidences.items():
        totals[c] += weight
    n = sum(totals.values())
    values = sorted(totals)
    if n <= 1 or len(values) < 2:
        return None

    if level == "nominal":
        def delta(c, k):
            return 0.0 if c == k else 1.0
    else:
        rank = {value: index for index, value in enumerate(values)}

        def delta(c, k):
            low, high = sorted((rank[c], rank[k]))
            between = sum(totals[values[g]] for g in range(low, high + 1))
            return (between - (totals[c] + totals[k]) / 2) ** 2

    observed = sum(weight * delta(c, k) for (c, k), weight in coincidences.items()) / n
    expected = sum(totals[c] * totals[k] * delta(c, k) for c in values for k in values) / (n * (n - 1))
    return 1.0 - observed / expected


def mean_with_interval(scores: list[int]) -> dict:
    n = len(scores)
    mean = sum(scores) / n
    if n < 2:
        return {"n": n, "mean": mean, "sd": None, "ci_low": None, "ci_high": None}
    sd = math.sqrt(sum((s - mean) ** 2 for s in scores) / (n - 1))
    half = student_t.ppf(0.5 + CONFIDENCE / 2, n - 1) * sd / math.sqrt(n)
    return {"n": n, "mean": mean, "sd": sd, "ci_low": mean - half, "ci_high": mean + half}


def accuracy(pairs: list[tuple[str, str]]) -> dict:
    """{class: {correct, total, accuracy}} from (known label, answer) pairs; accuracy None without answers."""
    correct, total = Counter(), Counter()
    for known, answer in pairs:
        total[known] += 1
        correct[known] += answer == known
    return {c: {"correct": correct[c], "total": total[c],
                "accuracy": correct[c] / total[c] if total[c] else None} for c in EXPRESSIONS}


def analyse(rows: list[dict]) -> dict:
    rows = [row for row in rows if not row["excluded"]]
    by_assignment: dict[tuple, dict] = defaultdict(dict)
    for row in rows:
        key = (row["rater_id"], row["stimulus_id"])
        by_assignment[key]["stimulus"] = row
        by_assignment[key][row["question"]] = row["closeness"] if row["question"] == "closeness" else row["label"]
    answers = list(by_assignment.values())
    labelled = [a for a in answers if a["stimulus"]["known_label"] is not None]

    human_pairs = [(a["stimulus"]["known_label"], a["human_label"]) for a in labelled if "human_label" in a]
    character = {
        method: accuracy([(a["stimulus"]["known_label"], a["character_label"]) for a in labelled
                          if a["stimulus"]["method"] == method and "character_label" in a])
        for method in METHODS
    }
    confusion = {method: [[0] * len(EXPRESSIONS) for _ in EXPRESSIONS] for method in METHODS}
    index = {label: i for i, label in enumerate(EXPRESSIONS)}
    for a in answers:
        if "human_label" in a and "character_label" in a:
            confusion[a["stimulus"]["method"]][index[a["human_label"]]][index[a["character_label"]]] += 1
    scores: dict[tuple[str, str], list[int]] = defaultdict(list)
    for a in labelled:
        if "closeness" in a:
            scores[a["stimulus"]["method"], a["stimulus"]["known_label"]].append(a["closeness"])
    closeness = {method: {c: mean_with_interval(scores[method, c]) for c in EXPRESSIONS if scores[method, c]}
                 for method in METHODS}

    def units(question: str) -> list[list]:
        per_stimulus = defaultdict(list)
        for a in answers:
            if question in a:
                per_stimulus[a["stimulus"]["stimulus_id"]].append(a[question])
        return list(per_stimulus.values())

    return {
        "raters": len({row["rater_id"] for row in rows}),
        "responses": len(rows),
        "classes": list(EXPRESSIONS),
        "accuracy": {"human": accuracy(human_pairs), "character": character},
        "confusion": {"rows": "human expression as perceived", "columns": "character expression as perceived",
                      "counts": confusion},
        "closeness": closeness,
        "alpha": {
            "human_label": krippendorff_alpha(units("human_label"), "nominal"),
            "character_label": krippendorff_alpha(units("character_label"), "nominal"),
            "closeness": krippendorff_alpha(units("closeness"), "ordinal"),
        },
    }
