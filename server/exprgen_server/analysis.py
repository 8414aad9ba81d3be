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

import krippendorff
import numpy as np
from statistics import NormalDist

from exprgen_core.vocabulary import EXPRESSIONS, METHODS

CONFIDENCE = 0.95


def krippendorff_alpha(units: Iterable[Iterable[Hashable]], level: str) -> float | None:
    """Krippendorff's alpha of the values each unit got (one list per unit, one value per rater), by the
    `krippendorff` package.

    `level` is "nominal" (any two different values disagree equally) or "ordinal" (values are ranks in their
    sorted order: the disagreement of c and k grows with how many values lie between them). Units with fewer
    than two values are not pairable and are left out. None when there is no expected disagreement (fewer than
    two values in all, or every value the same), where alpha is undefined.
    """
    if level not in ("nominal", "ordinal"):
        raise ValueError(f"krippendorff_alpha: level must be nominal or ordinal, not {level!r}")
    pairable = [values for values in map(list, units) if len(values) >= 2]
    domain = sorted({value for values in pairable for value in values})
    if len(domain) < 2:
        return None
    index = {value: position for position, value in enumerate(domain)}
    counts = np.zeros((len(pairable), len(domain)))  # (units, values): how many raters gave each value
    for row, values in enumerate(pairable):
        for value in values:
            counts[row, index[value]] += 1
    # The domain by rank: the ordinal metric reads only the order of the values and how often each was given.
    return float(krippendorff.alpha(value_counts=counts, value_domain=np.arange(len(domain)),
                                    level_of_measurement=level))


def student_t_quantile(p: float, df: int) -> float:
    """The `p` quantile (0.5 <= p < 1) of Student's t with `df` (a positive integer) degrees of freedom.

    Written here rather than taken from SciPy, which would be 140 MB of the thin install for this one number.
    Newton's method on `_t_within`, from the normal quantile: that function is concave for t > 0, so every step
    stays below the root and the steps shrink to it. tests/python/test_analysis.py checks it against
    scipy.stats.t.ppf.
    """
    if not (0.5 <= p < 1 and df >= 1 and df == int(df)):
        raise ValueError(f"student_t_quantile: needs 0.5 <= p < 1 and a positive integer df, not {p}, {df}")
    target = 2 * p - 1
    log_scale = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    t = NormalDist().inv_cdf(p)
    for _ in range(200):
        density = math.exp(log_scale - (df + 1) / 2 * math.log1p(t * t / df))
        step = (target - _t_within(t, df)) / (2 * density)
        t += step
        if abs(step) <= 1e-11 * max(t, 1.0):
            return t
    raise ArithmeticError(f"student_t_quantile({p}, {df}) did not converge")


def _t_within(t: float, df: int) -> float:
    """P(|T| <= t) for Student's t with an integer `df`: the finite series of Abramowitz and Stegun 26.7.3 (odd
    df) and 26.7.4 (even df), in theta = atan(t / sqrt(df))."""
    theta = math.atan(t / math.sqrt(df))
    cos2 = math.cos(theta) ** 2
    if df % 2:  # (2/pi) (theta + sin(theta) (cos + 2/3 cos^3 + 2*4/(3*5) cos^5 + ... up to cos^(df-2)))
        if df == 1:
            return 2 / math.pi * theta
        term = total = math.cos(theta)
        for j in range(1, (df - 3) // 2 + 1):
            term *= cos2 * (2 * j) / (2 * j + 1)
            total += term
        return 2 / math.pi * (theta + math.sin(theta) * total)
    term = total = 1.0  # sin(theta) (1 + 1/2 cos^2 + 1*3/(2*4) cos^4 + ... up to cos^(df-2))
    for j in range(1, (df - 2) // 2 + 1):
        term *= cos2 * (2 * j - 1) / (2 * j)
        total += term
    return math.sin(theta) * total


def mean_with_interval(scores: list[int]) -> dict:
    n = len(scores)
    mean = sum(scores) / n
    if n < 2:
        return {"n": n, "mean": mean, "sd": None, "ci_low": None, "ci_high": None}
    sd = math.sqrt(sum((s - mean) ** 2 for s in scores) / (n - 1))
    half = student_t_quantile(0.5 + CONFIDENCE / 2, n - 1) * sd / math.sqrt(n)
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
