"""A study's tables, from its exported response rows (`routes.exports.response_rows`).

Only the answers of raters who were not screened out count. The class of a stimulus is, grouped `by="known"`,
its human image's known label (stimuli without one, unlabelled photos, count for confusion and agreement
only), or, grouped `by="majority"`, the expression most raters saw in that person (the human_label answers
to every stimulus of the human image; a tie gives no class), which reads an unlabelled study as the paper's
Fig. 8 does.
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


GROUPINGS = ("known", "majority")
NO_ANSWERS = "No answers yet: share the study's link with raters (`exprgen study show` prints it)."
NO_CLASS = {
    "known": "No answered stimulus has a known label, so there is no intended expression to score against: add "
             "--label when uploading (`exprgen study add-stimuli`), or group by the raters' majority label of the "
             "person.",
    "majority": "No person's expression has a majority yet: each needs a human_label answer, and a tie has none.",
}
NO_PAIRS = "No assignment has both the person's and the character's expression answered yet."
NO_ALPHA = "Agreement needs two raters' answers to one stimulus, with more than one value given in all."


def majority_labels(answers: list[dict]) -> dict[int, str | None]:
    """Each human image's most common human_label answer; None where two labels tie for the most."""
    votes: dict[int, Counter] = defaultdict(Counter)
    for a in answers:
        if "human_label" in a:
            votes[a["stimulus"]["human_image_id"]][a["human_label"]] += 1
    majority = {}
    for image, counter in votes.items():
        (top, n), *others = counter.most_common()
        majority[image] = top if not others or others[0][1] < n else None
    return majority


def analyse(rows: list[dict], by: str = "known") -> dict:
    """The study's tables from its response rows, each stimulus classed `by` one of GROUPINGS. `notes` says, for
    each table that has nothing to show, why (a sentence for the researcher)."""
    if by not in GROUPINGS:
        raise ValueError(f"analyse: by must be one of {', '.join(GROUPINGS)}, not {by!r}")
    rows = [row for row in rows if not row["excluded"]]
    by_assignment: dict[tuple, dict] = defaultdict(dict)
    for row in rows:
        key = (row["rater_id"], row["stimulus_id"])
        by_assignment[key]["stimulus"] = row
        by_assignment[key][row["question"]] = row["closeness"] if row["question"] == "closeness" else row["label"]
    answers = list(by_assignment.values())
    majority = majority_labels(answers) if by == "majority" else {}
    for a in answers:
        stimulus = a["stimulus"]
        a["class"] = stimulus["known_label"] if by == "known" else majority.get(stimulus["human_image_id"])
    classed = [a for a in answers if a["class"] is not None]

    human_pairs = [(a["class"], a["human_label"]) for a in classed if "human_label" in a]
    character = {
        method: accuracy([(a["class"], a["character_label"]) for a in classed
                          if a["stimulus"]["method"] == method and "character_label" in a])
        for method in METHODS
    }
    confusion = {method: [[0] * len(EXPRESSIONS) for _ in EXPRESSIONS] for method in METHODS}
    index = {label: i for i, label in enumerate(EXPRESSIONS)}
    pairs = 0
    for a in answers:
        if "human_label" in a and "character_label" in a:
            confusion[a["stimulus"]["method"]][index[a["human_label"]]][index[a["character_label"]]] += 1
            pairs += 1
    scores: dict[tuple[str, str], list[int]] = defaultdict(list)
    for a in classed:
        if "closeness" in a:
            scores[a["stimulus"]["method"], a["class"]].append(a["closeness"])
    closeness = {method: {c: mean_with_interval(scores[method, c]) for c in EXPRESSIONS if scores[method, c]}
                 for method in METHODS}

    def units(question: str) -> list[list]:
        per_stimulus = defaultdict(list)
        for a in answers:
            if question in a:
                per_stimulus[a["stimulus"]["stimulus_id"]].append(a[question])
        return list(per_stimulus.values())

    alpha = {
        "human_label": krippendorff_alpha(units("human_label"), "nominal"),
        "character_label": krippendorff_alpha(units("character_label"), "nominal"),
        "closeness": krippendorff_alpha(units("closeness"), "ordinal"),
    }
    stimuli = {a["stimulus"]["stimulus_id"] for a in answers}
    notes = {}
    if not answers:
        notes = dict.fromkeys(("accuracy", "confusion", "closeness", "alpha"), NO_ANSWERS)
    else:
        if not human_pairs:
            notes["accuracy"] = NO_CLASS[by]
        if not any(closeness.values()):
            notes["closeness"] = NO_CLASS[by] if not classed else "No closeness answer yet."
        if not pairs:
            notes["confusion"] = NO_PAIRS
        if all(value is None for value in alpha.values()):
            notes["alpha"] = NO_ALPHA
    return {
        "raters": len({row["rater_id"] for row in rows}),
        "responses": len(rows),
        "classes": list(EXPRESSIONS),
        "grouping": {"by": by, "stimuli": len(stimuli),
                     "classed": len({a["stimulus"]["stimulus_id"] for a in classed}),
                     "ties": sum(label is None for label in majority.values())},
        "accuracy": {"human": accuracy(human_pairs), "character": character},
        "confusion": {"rows": "human expression as perceived", "columns": "character expression as perceived",
                      "counts": confusion},
        "closeness": closeness,
        "alpha": alpha,
        "notes": notes,
    }
