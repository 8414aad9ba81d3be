"""A whole rating study through `exprgen study` against a real server on loopback: a settings file from the
template, create, add stimuli, raters answering (one through the API, one on the rater page in Chromium),
pause, results, export, copy, close; and the refusals of each action. The results page is checked in
tests/e2e/rating.test.mjs."""

import csv
import io
import json
import re
import subprocess

import httpx
import pytest

from exprgen_core.paths import WEB_DIST_DIR
from exprgen_server.models import Assignment, Response, Study

from study_client import RENDER_SIZE, answer_for, clean_env, make_settings, stored, study_server


def study(exprgen_command, *args, env=None):
    return subprocess.run([*exprgen_command, "study", *map(str, args)], capture_output=True, text=True, timeout=600,
                          env=env or clean_env())


def start(url: str, study_id: int, participant: str) -> httpx.Response:
    return httpx.post(f"{url}/api/studies/{study_id}/sessions", json={"consent": True, "participant": participant})


def answer_everything(url: str, token: str, human: str, character_label, closeness: int) -> None:
    """Answer every question of a session: the person as `human`, each character as
    `character_label(assignment_id)`, every closeness as `closeness`, every attention check right."""
    headers = {"X-Rater-Token": token}
    step = httpx.post(f"{url}/api/tasks/next", headers=headers).json()
    while step["task"] is not None:
        task = step["task"]
        label = {"human_label": human, "attention": "surprise"}.get(task["kind"])
        if task["kind"] == "character_label":
            label = character_label(task["assignment_id"])
        reply = httpx.post(f"{url}/api/answers", json=answer_for(task, label=label, closeness=closeness),
                           headers=headers)
        assert reply.status_code == 200, reply.text
        step = reply.json()["next"]
    assert step["finish"]["status"] == "completed", step


def answer_on_the_rater_page(link: str, human: str, character: str, closeness: int) -> None:
    """A rater in Chromium on the rater page: consent, instructions, every question with its buttons (the person
    as `human`, every character as `character`, closeness by its number key), to the completion code."""
    from playwright.sync_api import sync_playwright

    from exprgen.render.renderer import CHROMIUM, CHROMIUM_ARGS

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            errors = []
            page.on("pageerror", lambda error: errors.append(str(error)))
            page.goto(link)
            page.click('[data-action="agree"]')
            page.click('[data-action="begin"]')
            while True:
                page.wait_for_selector(".rating-task[data-kind] button, .rating-code strong")
                if page.locator(".rating-code strong").count():
                    break
                task = page.locator(".rating-task[data-kind]")
                kind, done = task.get_attribute("data-kind"), page.locator(".rating-progress").get_attribute("data-done")
                if kind == "closeness":
                    page.keyboard.press(str(closeness))
                else:
                    label = {"human_label": human, "character_label": character, "attention": "surprise"}[kind]
                    task.locator(f'button[data-value="{label}"]').click()
                page.wait_for_function("done => document.querySelector('.rating-code') || "
                                       "document.querySelector('.rating-progress')?.dataset.done !== done", arg=done)
            assert errors == []
        finally:
            browser.close()


@pytest.fixture
def running(tmp_path, free_port):
    """A server (the built pages too) over a fresh SQLite database, and the token file: (URL, app, token file)."""
    token = tmp_path / "admin.token"
    settings = make_settings(f"sqlite:///{tmp_path / 'studies.sqlite3'}", tmp_path, web_dist_dir=WEB_DIST_DIR)
    token.write_text(settings.admin_token.get_secret_value())
    with study_server(settings, free_port) as (url, app):
        yield url, app, token


def settings_file(exprgen_command, tmp_path, **changes) -> str:
    template = study(exprgen_command, "template")
    assert template.returncode == 0, template.stderr
    text = template.stdout
    for name, value in changes.items():
        text, found = re.subn(rf"^{name} = .*$", f"{name} = {json.dumps(value)}", text, flags=re.M)
        assert found == 1, name
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


def test_a_whole_study_from_the_template_to_its_figures(running, photos, tmp_path, exprgen_command):
    url, app, token = running
    common = ("--server", url, "--token-file", token)
    path = settings_file(exprgen_command, tmp_path, title="Life", ratings_per_stimulus=1, stimuli_per_rater=4,
                         attention_check_every=4)
    created = study(exprgen_command, "create", path, *common)
    assert created.returncode == 0, created.stderr
    study_id = int(re.match(r"study (\d+) created \(open\): 'Life'", created.stdout).group(1))
    page = f"{url}/rate.html?study={study_id}"
    assert f"Prolific: {page}&PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}&STUDY_ID={{{{%STUDY_ID%}}}}" in created.stdout
    assert f"results:  {url}/results.html?study={study_id}" in created.stdout

    added = study(exprgen_command, "add-stimuli", "--study", study_id, *common, "--consent-file",
                  photos / "consent.json", "--label", "joy", "--size", RENDER_SIZE, photos / "face.jpg")
    assert added.returncode == 0, added.stderr
    monitor = httpx.get(f"{url}/api/studies/{study_id}", headers={"Authorization": f"Bearer {token.read_text()}"})
    stimuli = monitor.json()["stimuli"]
    assert len(stimuli) == 8  # four characters by two methods

    # Two raters cover the eight stimuli, answering as the export is checked below.
    method_of_stimulus = {s["id"]: s["method"] for s in stimuli}

    def method_of(assignment_id: int) -> str:
        with app.state.session_factory() as session:
            return method_of_stimulus[session.get(Assignment, assignment_id).stimulus_id]

    seen_by_a = {"exprgen": "joy", "geometric": "neutral"}
    started = start(url, study_id, "a")
    assert started.status_code == 201, started.text
    answer_everything(url, started.json()["token"], "joy", lambda assignment: seen_by_a[method_of(assignment)], 5)
    answer_on_the_rater_page(f"{page}&participant=b", human="joy", character="joy", closeness=2)

    # Paused: no new rater, the figures still there.
    paused = study(exprgen_command, "pause", study_id, *common)
    assert paused.returncode == 0 and f"study {study_id}: paused (no new sessions" in paused.stdout
    assert start(url, study_id, "late").status_code == 409

    listed = study(exprgen_command, "list", *common)
    assert re.search(rf"^\s+{study_id}\s+paused\s+8\s+2\s+8/8 \(100%\).*Life$", listed.stdout, re.M), listed.stdout
    shown = study(exprgen_command, "show", study_id, *common)
    assert "2 completed" in shown.stdout and "8, 8 with a known label" in shown.stdout

    # The export holds every answer as given: rater a saw ExprGen's characters as joy and the geometric ones as
    # neutral (closeness 5), rater b, on the page, every character as joy (closeness 2), both the person as joy.
    out = tmp_path / "responses.csv"
    exported = study(exprgen_command, "export", study_id, *common, "--out", out)
    assert exported.returncode == 0, exported.stderr
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert len(rows) == 8 * 3 == stored(app, Response)
    seen = {"a": {"exprgen": "joy", "geometric": "neutral"}, "b": {"exprgen": "joy", "geometric": "joy"}}
    closeness = {"a": "5", "b": "2"}
    for row in rows:
        rater, method = row["platform_rater_id"], row["method"]
        given = {"character_label": seen[rater][method], "human_label": "joy", "closeness": closeness[rater]}
        assert (row["label"] or row["closeness"]) == given[row["question"]], row
        assert row["answered_at"].endswith("+00:00")
    shown_by = {(rater, method): sum(row["platform_rater_id"] == rater and row["method"] == method
                                     and row["question"] == "closeness" for row in rows)
                for rater in "ab" for method in ("exprgen", "geometric")}

    # Table 2 and Fig. 8 from those answers, by hand.
    figures = tmp_path / "results.json"
    results = study(exprgen_command, "results", study_id, *common, "--json", figures)
    assert results.returncode == 0, results.stderr
    geometric = (shown_by["b", "geometric"], shown_by["a", "geometric"] + shown_by["b", "geometric"])
    exprgen = shown_by["a", "exprgen"] + shown_by["b", "exprgen"]
    row = rf"^  joy\s+100% \(8/8\)\s+100% \({exprgen}/{exprgen}\)\s+\d+% \({geometric[0]}/{geometric[1]}\)$"
    assert re.search(row, results.stdout, re.M), results.stdout
    table = json.loads(figures.read_text())
    assert table["accuracy"]["character"]["geometric"]["joy"] == {
        "correct": geometric[0], "total": geometric[1], "accuracy": geometric[0] / geometric[1]}
    for method in ("exprgen", "geometric"):
        n = shown_by["a", method] + shown_by["b", method]
        assert table["closeness"][method]["joy"]["mean"] == pytest.approx(
            (5 * shown_by["a", method] + 2 * shown_by["b", method]) / n)
    by_majority = study(exprgen_command, "results", study_id, *common, "--by", "majority")
    assert "the raters' majority label of the person (8 of 8" in by_majority.stdout

    before = out.read_bytes()
    again = study(exprgen_command, "export", study_id, *common, "--out", out, "--format", "json")
    assert again.returncode == 2 and "exists; give --force" in again.stderr and out.read_bytes() == before

    # A copy from its settings: the same settings, a new study, open.
    copy_path = tmp_path / "copy.toml"
    copy_path.write_text(study(exprgen_command, "show", study_id, "--settings", *common).stdout)
    copy = study(exprgen_command, "create", copy_path, *common)
    assert copy.returncode == 0, copy.stderr
    with app.state.session_factory() as session:
        original, copied = session.query(Study).order_by(Study.id).all()
        fields = ("title", "instructions", "consent_text", "ratings_per_stimulus", "stimuli_per_rater",
                  "attention_check_every", "attention_checks", "completion_code", "session_timeout_minutes")
        assert [getattr(copied, f) for f in fields] == [getattr(original, f) for f in fields]
        assert (original.status, copied.status) == ("paused", "open")

    closed = study(exprgen_command, "close", study_id, *common)
    assert closed.returncode == 0 and "no more answers" in closed.stdout
    assert start(url, study_id, "later").status_code == 409
    assert stored(app, Response) == 24


@pytest.mark.parametrize("content, message", [
    ('title = "x"\nratings_per_stimulus = ', "is not valid TOML"),
    ('title = "x"', "instructions: Field required"),
])
def test_a_bad_settings_file_is_refused_naming_what_is_wrong_and_creates_nothing(running, tmp_path, exprgen_command,
                                                                                 content, message):
    url, app, token = running
    path = tmp_path / "bad.toml"
    path.write_text(content)
    result = study(exprgen_command, "create", path, "--server", url, "--token-file", token)
    assert result.returncode == 2 and message in result.stderr and str(path) in result.stderr
    assert stored(app, Study) == 0


def test_a_bad_value_names_its_field(running, tmp_path, exprgen_command):
    url, app, token = running
    path = settings_file(exprgen_command, tmp_path, ratings_per_stimulus=0)
    result = study(exprgen_command, "create", path, "--server", url, "--token-file", token)
    assert result.returncode == 2 and "ratings_per_stimulus: Input should be greater than or equal to 1" in result.stderr
    assert stored(app, Study) == 0


def test_actions_on_a_missing_study_say_how_to_find_one(running, exprgen_command):
    url, _app, token = running
    for action in ("show", "pause", "results", "export"):
        result = study(exprgen_command, action, 7, "--server", url, "--token-file", token)
        assert result.returncode == 2 and "refused (404): No study 7." in result.stderr, action
        assert "exprgen study list" in result.stderr


def test_an_empty_study_says_why_each_figure_is_missing(running, tmp_path, exprgen_command):
    url, _app, token = running
    created = study(exprgen_command, "create", settings_file(exprgen_command, tmp_path), "--server", url,
                    "--token-file", token)
    study_id = int(created.stdout.split()[1])
    results = study(exprgen_command, "results", study_id, "--server", url, "--token-file", token)
    assert results.returncode == 0 and results.stdout.count("No answers yet") == 4, results.stdout
