"""The analysis (`exprgen_server.analysis`) against a small study whose tables were computed by hand, and the
results endpoint over a study run through the API, on SQLite and PostgreSQL."""

import pytest
from sqlalchemy import select

from exprgen_server.analysis import NO_ANSWERS, NO_CLASS, analyse, krippendorff_alpha, student_t_quantile
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen_server.models import Assignment

from study_client import ADMIN, answer_for, app_client, join, make_settings, study_body, upload

# The study: two human images (joy, anger), each with Mira by both methods; two raters answer every stimulus
# (human label, character label, closeness); a third was screened out and must not count. The raters' majority
# label of each person is their known label (joy 4 of 4, anger 3 of 4).
STIMULI = {1: ("joy", "exprgen"), 2: ("joy", "geometric"), 3: ("anger", "exprgen"), 4: ("anger", "geometric")}
HUMAN_IMAGE = {1: 1, 2: 1, 3: 2, 4: 2}
ANSWERS = {
    "r1": {1: ("joy", "joy", 5), 2: ("joy", "neutral", 2), 3: ("anger", "anger", 4), 4: ("anger", "disgust", 3)},
    "r2": {1: ("joy", "joy", 4), 2: ("joy", "joy", 3), 3: ("disgust", "anger", 5), 4: ("anger", "anger", 1)},
    "r3": {1: ("sadness", "sadness", 1), 2: ("sadness", "sadness", 1), 3: ("sadness", "sadness", 1),
           4: ("sadness", "sadness", 1)},
}
SCREENED_OUT = {"r3"}


def rows(labelled: bool = True) -> list[dict]:
    out = []
    for rater, answers in ANSWERS.items():
        for stimulus_id, (human, character, closeness) in answers.items():
            known, method = STIMULI[stimulus_id]
            base = {"rater_id": rater, "stimulus_id": stimulus_id, "human_image_id": HUMAN_IMAGE[stimulus_id],
                    "known_label": known if labelled else None, "method": method, "excluded": rater in SCREENED_OUT}
            out.append(base | {"question": "human_label", "label": human, "closeness": None})
            out.append(base | {"question": "character_label", "label": character, "closeness": None})
            out.append(base | {"question": "closeness", "label": None, "closeness": closeness})
    return out


def cell(correct, total):
    return {"correct": correct, "total": total, "accuracy": correct / total if total else None}


def expected_accuracy(known: dict) -> dict:
    return {c: cell(*known.get(c, (0, 0))) for c in EXPRESSIONS}


T_975_1 = 12.706204736174704  # Student's t, 97.5th percentile, one degree of freedom


def check_tables(result: dict) -> None:
    assert result["raters"] == 2 and result["responses"] == 24
    # Table 2, by hand: humans 4/4 joy, 3/4 anger (r2 saw disgust on stimulus 3); ExprGen's Mira 2/2 both;
    # the geometric Mira 1/2 both (neutral for joy, disgust for anger).
    assert result["accuracy"]["human"] == expected_accuracy({"joy": (4, 4), "anger": (3, 4)})
    assert result["accuracy"]["character"] == {
        "exprgen": expected_accuracy({"joy": (2, 2), "anger": (2, 2)}),
        "geometric": expected_accuracy({"joy": (1, 2), "anger": (1, 2)}),
    }
    # Fig. 6: human-perceived (rows) by character-perceived (columns).
    i = {label: n for n, label in enumerate(EXPRESSIONS)}
    exprgen = [[0] * 7 for _ in range(7)]
    exprgen[i["joy"]][i["joy"]] = 2
    exprgen[i["anger"]][i["anger"]] = 1
    exprgen[i["disgust"]][i["anger"]] = 1
    geometric = [[0] * 7 for _ in range(7)]
    geometric[i["joy"]][i["neutral"]] = 1
    geometric[i["joy"]][i["joy"]] = 1
    geometric[i["anger"]][i["disgust"]] = 1
    geometric[i["anger"]][i["anger"]] = 1
    assert result["confusion"]["counts"] == {"exprgen": exprgen, "geometric": geometric}
    # Fig. 8: two scores each; the 95% interval is mean -+ t(0.975, 1) * sd / sqrt(2).
    closeness = result["closeness"]
    assert set(closeness["exprgen"]) == set(closeness["geometric"]) == {"joy", "anger"}
    for method, label, mean, sd in (("exprgen", "joy", 4.5, 2 ** -0.5), ("exprgen", "anger", 4.5, 2 ** -0.5),
                                    ("geometric", "joy", 2.5, 2 ** -0.5), ("geometric", "anger", 2.0, 2 ** 0.5)):
        got = closeness[method][label]
        half = T_975_1 * sd / 2 ** 0.5
        assert got["n"] == 2 and got["mean"] == pytest.approx(mean) and got["sd"] == pytest.approx(sd)
        assert (got["ci_low"], got["ci_high"]) == pytest.approx((mean - half, mean + half))
    # Krippendorff's alpha, by hand from the coincidence matrices (see test_alpha_by_hand for the method):
    # human labels 12/19, character labels 4/11, closeness (ordinal) 139/216.
    assert result["alpha"]["human_label"] == pytest.approx(12 / 19)
    assert result["alpha"]["character_label"] == pytest.approx(4 / 11)
    assert result["alpha"]["closeness"] == pytest.approx(139 / 216)


def test_tables_of_the_known_study():
    result = analyse(rows())
    check_tables(result)
    assert result["notes"] == {} and result["grouping"] == {"by": "known", "stimuli": 4, "classed": 4, "ties": 0}


def test_an_unlabelled_study_says_why_its_class_tables_are_empty_and_reads_by_the_raters_majority():
    by_known = analyse(rows(labelled=False))
    assert all(cell["total"] == 0 for cell in by_known["accuracy"]["human"].values())
    assert by_known["closeness"] == {"exprgen": {}, "geometric": {}}
    assert by_known["notes"] == {"accuracy": NO_CLASS["known"], "closeness": NO_CLASS["known"]}
    assert "--label" in NO_CLASS["known"] and "majority" in NO_CLASS["known"]
    # Confusion and alpha need no class: the same as the labelled study's.
    assert by_known["confusion"] == analyse(rows())["confusion"] and by_known["alpha"] == analyse(rows())["alpha"]
    by_majority = analyse(rows(labelled=False), by="majority")
    check_tables(by_majority)
    assert by_majority["notes"] == {} and by_majority["grouping"]["classed"] == 4


def test_a_tie_gives_a_person_no_majority():
    tied = [row | {"label": "fear"} if (row["rater_id"], row["stimulus_id"], row["question"]) in
            {("r1", 3, "human_label"), ("r1", 4, "human_label")} else row for row in rows(labelled=False)]
    result = analyse(tied, by="majority")  # person 2: anger 1, disgust 1, fear 2 of 4 answers -> fear
    assert result["accuracy"]["human"]["fear"] == cell(2, 4) and result["grouping"]["ties"] == 0
    tied = [row | {"label": "joy"} if (row["rater_id"], row["question"]) == ("r2", "human_label")
            and row["stimulus_id"] in (3, 4) else row for row in tied]
    result = analyse(tied, by="majority")  # person 2: fear 2, joy 2: no class
    assert result["grouping"] == {"by": "majority", "stimuli": 4, "classed": 2, "ties": 1}
    assert {c for c, v in result["accuracy"]["human"].items() if v["total"]} == {"joy"}


def test_a_study_without_answers_says_so_for_every_table():
    result = analyse([])
    assert result["notes"] == dict.fromkeys(("accuracy", "confusion", "closeness", "alpha"), NO_ANSWERS)
    with pytest.raises(ValueError, match="known, majority"):
        analyse([], by="label")


def test_student_t_quantile_agrees_with_scipy():
    from scipy.stats import t  # the full install has SciPy; the server's thin one does not

    for df in [*range(1, 120), 999, 1000, 20_000]:
        for p in (0.5, 0.9, 0.975, 0.995):
            assert student_t_quantile(p, df) == pytest.approx(t.ppf(p, df), rel=1e-10, abs=1e-12), (p, df)
    for p, df in ((0.975, 0), (0.975, 2.5), (1.0, 3), (0.4, 3)):
        with pytest.raises(ValueError, match="positive integer df"):
            student_t_quantile(p, df)


def test_alpha_by_hand():
    # The `krippendorff` package's alpha, against the definition worked through by hand.
    # Nominal: o_aa = 2, o_ab = o_ba = 1, o_bb = 2; n_a = n_b = 3, n = 6.
    # D_o = 2/6, D_e = 2*3*3/(6*5) = 0.6, alpha = 1 - (1/3)/0.6 = 4/9.
    assert krippendorff_alpha([["a", "a"], ["a", "b"], ["b", "b"]], "nominal") == pytest.approx(4 / 9)
    # Ordinal: n_1 = 3, n_2 = 1, n_3 = 2; delta^2(1,2) = (4 - 2)^2 = 4, (1,3) = (6 - 2.5)^2, (2,3) = (3 - 1.5)^2.
    # D_o = 2*4/6, D_e = 2*(3*1*4 + 3*2*12.25 + 1*2*2.25)/30 = 6, alpha = 1 - (8/6)/6 = 7/9.
    assert krippendorff_alpha([[1, 1], [1, 2], [3, 3]], "ordinal") == pytest.approx(7 / 9)
    # The same data as nominal: 3 kinds of value, o_12 = o_21 = 1: D_o = 2/6, D_e = 2*(3+6+2)/30.
    assert krippendorff_alpha([[1, 1], [1, 2], [3, 3]], "nominal") == pytest.approx(1 - (2 / 6) / (22 / 30))
    # Perfect agreement is 1; a unit with one value is not pairable; no variation at all is undefined.
    assert krippendorff_alpha([["a", "a", "a"], ["b", "b"], ["c"]], "nominal") == 1.0
    assert krippendorff_alpha([["a", "a"], ["a", "a"]], "nominal") is None
    assert krippendorff_alpha([], "ordinal") is None
    with pytest.raises(ValueError, match="nominal or ordinal"):
        krippendorff_alpha([[1, 2]], "interval")


def test_results_endpoint_over_a_study_run_through_the_api(database_url, tmp_path):
    with app_client(make_settings(database_url, tmp_path)) as client:
        body = study_body(ratings_per_stimulus=3, stimuli_per_rater=4, attention_check_every=4,
                          attention_checks=[{"prompt": "Select Fear.", "answer": "fear"}])
        study_id = client.post("/api/studies", json=body, headers=ADMIN).json()["id"]
        for label in ("joy", "anger"):
            assert upload(client, study_id, label=label,
                          characters=[("mira", "exprgen"), ("mira", "geometric")]).status_code == 201
        factory = client.app.state.session_factory
        for name in ("r3", "r1", "r2"):
            rater = join(client, study_id, pid=name)
            step = client.post("/api/tasks/next", headers=rater.headers).json()
            while step["task"] is not None:
                task = step["task"]
                if task["kind"] == "attention":
                    body = answer_for(task, "surprise" if name in SCREENED_OUT else "fear")
                else:
                    with factory() as session:
                        stimulus_id = session.scalar(
                            select(Assignment.stimulus_id).where(Assignment.id == task["assignment_id"]))
                    human, character, closeness = ANSWERS[name][stimulus_id]
                    label = {"human_label": human, "character_label": character}.get(task["kind"])
                    body = answer_for(task, label, closeness)
                step = client.post("/api/answers", json=body, headers=rater.headers).json()["next"]
            assert step["finish"]["status"] == ("screened_out" if name in SCREENED_OUT else "completed")
        response = client.get(f"/api/studies/{study_id}/results", headers=ADMIN)
        assert response.status_code == 200
        check_tables(response.json())
        by_majority = client.get(f"/api/studies/{study_id}/results?by=majority", headers=ADMIN).json()
        check_tables(by_majority)
        assert by_majority["grouping"]["by"] == "majority"
        assert client.get(f"/api/studies/{study_id}/results?by=vote", headers=ADMIN).status_code == 422
        assert client.get(f"/api/studies/{study_id}/results").status_code == 401
        assert client.get("/api/studies/999/results", headers=ADMIN).status_code == 404
