"""`exprgen evaluate transfer`'s figures and report, on a made-up evaluation whose answers are known."""

import json

import numpy as np

from exprgen_core.vocabulary import EXPRESSIONS
from exprgen.geometry.features import FEATURES, geometric_correlation
from exprgen.transfer import evaluate  # its TestSet by module, or pytest would collect it as a test class
from exprgen.transfer.evaluate import (MethodResult, SetResult, TransferEvaluation, agreement, class_mean,
                                       rig_strength)
from exprgen.transfer.report import summarise, write_report



def one_hot(classes: np.ndarray) -> np.ndarray:
    return np.eye(len(EXPRESSIONS))[classes]


def made_up_evaluation() -> TransferEvaluation:
    rng = np.random.default_rng(0)
    n = 70
    hcnn = np.repeat(np.arange(7), 10)  # ten faces the HCNN gives each class
    human = rng.normal(size=(n, len(FEATURES)))
    mirror = human + rng.normal(scale=0.5, size=human.shape)  # a second, noisy measurement of the same faces
    exprgen_read = hcnn.copy()
    exprgen_read[hcnn == 6] = 2  # every surprise reads as fear
    methods = {
        "exprgen": {"mira": MethodResult(rng.uniform(size=(n, 3)), {"scnn": one_hot(exprgen_read),
                                                                    "judge": one_hot(hcnn)}, 2 * human + 1)},
        "geometric": {"mira": MethodResult(rng.uniform(size=(n, 3)), {"scnn": one_hot(np.full(n, 4)),
                                                                      "judge": one_hot(np.full(n, 4))},
                                           rng.normal(size=human.shape))},
    }
    test_set = evaluate.TestSet("made-up", "none", None, "made up")
    result = SetResult(test_set, hcnn, one_hot(hcnn), human, mirror, methods)
    return TransferEvaluation(EXPRESSIONS, "mira", None, ["mira"], [result], {"mira": np.full(len(EXPRESSIONS), 0.5)})


def test_agreement_is_per_class_then_averaged():
    reference = np.array([0, 0, 0, 1])
    readings = one_hot(np.array([0, 0, 2, 2]))
    overall, per_class, confusion = agreement(reference, readings, len(EXPRESSIONS))
    assert overall == 0.5
    assert per_class[:2] == [2 / 3, 0.0] and per_class[2] is None
    assert class_mean(per_class) == (2 / 3 + 0.0) / 2
    assert confusion[0, 2] == 1 and confusion[1, 2] == 1


def test_summary_counts_the_misread_class_and_both_measurements_of_geometry():
    summary = summarise(made_up_evaluation())
    exprgen = summary["characters"]["mira"]["exprgen"]
    scnn = exprgen["readers"]["scnn"]
    assert scnn["per_class"][6] == 0.0 and scnn["per_class"][0] == 1.0
    assert abs(scnn["agreement"] - 6 / 7) < 1e-12
    assert exprgen["readers"]["judge"]["agreement"] == 1.0
    # The character follows the measurement exactly (an affine copy): 1 against it, less against the other.
    assert abs(exprgen["geometric_correlation_mean"] - 1.0) < 1e-9
    assert 0.5 < exprgen["geometric_correlation_mirror_mean"] < 0.99
    baseline = summary["characters"]["mira"]["geometric"]
    assert abs(baseline["geometric_correlation_mean"]) < 0.4
    assert baseline["readers"]["scnn"]["agreement"] == 1 / 7  # only neutral faces read as neutral


def test_geometric_correlation_leaves_out_features_that_do_not_move():
    human = np.random.default_rng(1).normal(size=(20, len(FEATURES)))
    character = human.copy()
    character[:, 0] = 3.0
    correlation = geometric_correlation(human, character)
    assert correlation[FEATURES[0]] is None
    assert all(abs(correlation[name] - 1) < 1e-9 for name in FEATURES[1:])


def test_the_report_says_which_targets_are_met(tmp_path):
    written = write_report(made_up_evaluation(), tmp_path)
    assert {path.name for path in written} >= {"README.md", "results.json", "agreement-per-class.png",
                                               "confusion-mira-exprgen.png"}
    readme = (tmp_path / "README.md").read_text()
    assert "| mira: agreement at least 90% | **no** | 85.7% |" in readme
    assert "| mira: mean geometric correlation at least 0.6 | yes | 1.00 |" in readme
    assert "exprgen (mirror measurement)" in readme
    assert json.loads((tmp_path / "results.json").read_text())["characters"]["mira"]["exprgen"]["readers"]


def test_rig_strength_is_measured_on_clearly_read_faces_against_their_classes_middle_pose():
    human = one_hot(np.array([3, 3, 3, 3, 0, 4]))
    human[3] = 0.5 * human[3] + 0.5 / len(EXPRESSIONS)  # a face read as joy with 0.57 only: left out
    rigs = np.array([[0.5, 0.5], [0.2, 0.2], [1.0, 0.0], [0.0, 0.0], [0.3, 0.3], [0.0, 0.0]])
    middle = np.array([1.0, 1, 1, 1.0, 0.3, 1, 1])
    strength = rig_strength(rigs, human, middle, neutral=4)
    joy = strength["per_class"][3]
    assert joy == {"faces": 3, "median": 1.0, "at_least_0_8": 2 / 3}
    assert strength["per_class"][0] == {"faces": 1, "median": 0.6, "at_least_0_8": 0.0}
    assert strength["per_class"][4] is None and strength["per_class"][1] is None


def test_the_report_checks_every_characters_rig_strength(tmp_path):
    write_report(made_up_evaluation(), tmp_path)
    readme = (tmp_path / "README.md").read_text()
    summary = json.loads((tmp_path / "results.json").read_text())
    medians = [v["median"] for v in summary["characters"]["mira"]["exprgen"]["strength"]["per_class"] if v]
    met = "yes" if min(medians) >= 0.9 else "**no**"
    assert f"| mira: rig strength, every class: median at least 0.9 of its middle key pose | {met} | " \
           f"lowest {min(medians):.2f} |" in readme
    assert "## Rig strength" in readme
