"""Rating studies through the API, each test on SQLite and on a real PostgreSQL server: studies, stimuli
uploads, rater sessions, tasks, answers, exports, deleting a rater; every refusal, and nothing stored by one."""

import csv
import io
import json
import secrets
import struct
import threading
import zlib

import pytest
from pydantic import ValidationError
from sqlalchemy import inspect, select

from exprgen_server.cli import newest_revision
from exprgen_server.config import Settings
from exprgen_server.db import WRITE, create_db_engine, upgrade
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen_server.models import Assignment, Image, Rater, Response, Stimulus, Study
from exprgen_server.ratings import begin_rater_request, next_step, save
from exprgen_server.routes import stimuli

from study_client import ADMIN, CONSENT, answer_for, app_client, count, image_bytes, join, make_settings, \
    new_study, noisy_png, study_body, upload


def run_session(client, rater, labels=("joy",), attention="surprise"):
    """Answer every question until the end; returns (the finish, every task seen)."""
    tasks = []
    step = client.post("/api/tasks/next", headers=rater.headers).json()
    while step["task"] is not None:
        task = step["task"]
        tasks.append(task)
        body = answer_for(task, label=attention if task["kind"] == "attention" else labels[len(tasks) % len(labels)])
        reply = client.post("/api/answers", json=body, headers=rater.headers)
        assert reply.status_code == 200, reply.text
        step = reply.json()["next"]
    return step["finish"], tasks


# ---- the schema

def test_migrations_create_every_table_once(client, settings):
    assert client.get("/api/health").json() == {"status": "ok", "database": "ok"}
    engine = client.app.state.engine
    tables = set(inspect(engine).get_table_names())
    assert {"studies", "images", "human_images", "stimuli", "raters", "assignments", "responses",
            "attention_check_outcomes", "rate_buckets", "alembic_version"} <= tables
    with app_client(settings) as again:  # a second start finds the schema current
        assert again.get("/api/health").status_code == 200


def test_expressions_are_the_manifests_classes():
    manifest = json.loads((Settings().models_dir / "manifest.json").read_text())
    assert list(EXPRESSIONS) == manifest["classes"]


# ---- the admin token

def test_production_refuses_to_start_without_a_real_admin_token(monkeypatch):
    monkeypatch.delenv("EXPRGEN_ADMIN_TOKEN", raising=False)
    for token in ("", "short"):
        with pytest.raises(ValidationError, match="EXPRGEN_ADMIN_TOKEN"):
            Settings(environment="production", admin_token=token)
    assert Settings(environment="production", admin_token="x" * 24).environment == "production"


@pytest.mark.parametrize("headers", [{}, {"Authorization": "Bearer wrong"}, {"Authorization": "Basic abc"}])
def test_admin_endpoints_need_the_token(client, headers):
    study_id = new_study(client, n_humans=1)
    calls = [
        ("POST", "/api/studies", {"json": study_body()}),
        ("GET", f"/api/studies/{study_id}", {}),
        ("GET", "/api/studies", {}),
        ("PATCH", f"/api/studies/{study_id}", {"json": {"status": "closed"}}),
        ("GET", f"/api/studies/{study_id}/responses.csv", {}),
        ("GET", f"/api/studies/{study_id}/responses.json", {}),
        ("DELETE", f"/api/studies/{study_id}/raters/prolific/someone", {}),
    ]
    for method, path, kwargs in calls:
        response = client.request(method, path, headers=headers, **kwargs)
        assert response.status_code == 401, (method, path)
        assert "Admin token" in response.json()["detail"]
    assert upload(client, study_id, headers=headers).status_code == 401
    assert count(client, Study) == 1 and count(client, Stimulus) == 1
    with client.app.state.session_factory() as session:
        assert session.scalars(select(Study.status)).one() == "open"


def test_admin_api_is_off_without_a_token(database_url, tmp_path):
    with app_client(make_settings(database_url, tmp_path, admin_token="")) as client:
        response = client.post("/api/studies", json=study_body(), headers={"Authorization": "Bearer "})
    assert response.status_code == 403
    assert "EXPRGEN_ADMIN_TOKEN" in response.json()["detail"]


# ---- studies

def test_create_monitor_and_public_study(client):
    response = client.post("/api/studies", json=study_body(), headers=ADMIN)
    assert response.status_code == 201
    study = response.json()
    assert study["ratings_per_stimulus"] == 2 and study["attention_checks"][0]["answer"] == "surprise"
    monitor = client.get(f"/api/studies/{study['id']}", headers=ADMIN).json()
    assert monitor["stimuli"] == [] and monitor["raters"] == {"active": 0, "completed": 0, "screened_out": 0, "expired": 0}
    public = client.get(f"/api/studies/{study['id']}/public").json()
    assert public == {"id": study["id"], "title": "Pilot", "instructions": "Pick the expression you see.",
                      "consent_text": "I agree to take part.", "status": "open", "notice": None,
                      "expressions": list(EXPRESSIONS)}
    assert "completion_code" not in public
    for path in ("/api/studies/999", "/api/studies/999/public"):
        assert client.get(path, headers=ADMIN).status_code == 404


def test_created_study_names_its_platform_links_and_times_carry_their_zone(client):
    study = client.post("/api/studies", json=study_body(), headers=ADMIN).json()
    page = f"http://testserver/rate.html?study={study['id']}"
    assert study["status"] == "open" and study["links"] == {
        "prolific": f"{page}&PROLIFIC_PID={{{{%PROLIFIC_PID%}}}}&STUDY_ID={{{{%STUDY_ID%}}}}"
                    f"&SESSION_ID={{{{%SESSION_ID%}}}}",
        "mturk": page, "direct": f"{page}&participant=PARTICIPANT",
        "results": f"http://testserver/results.html?study={study['id']}"}
    monitor = client.get(f"/api/studies/{study['id']}", headers=ADMIN).json()
    for created in (study["created_at"], monitor["study"]["created_at"]):
        assert created.endswith(("Z", "+00:00")), created  # SQLite stores none; the reply says UTC


def test_list_studies_newest_first_with_their_progress(client):
    first = new_study(client, n_humans=2)
    second = new_study(client, n_humans=0, title="Second")
    run_session(client, join(client, first))
    listed = client.get("/api/studies", headers=ADMIN).json()
    assert [(s["id"], s["title"], s["status"]) for s in listed] == [(second, "Second", "open"), (first, "Pilot", "open")]
    assert {k: listed[1][k] for k in ("stimuli", "raters", "ratings_needed", "ratings_completed")} == {
        "stimuli": 2, "raters": 1, "ratings_needed": 4, "ratings_completed": 2}


def test_a_paused_study_takes_no_new_raters_and_lets_running_sessions_finish(client):
    study_id = new_study(client, n_humans=2)
    running = client.post(f"/api/studies/{study_id}/sessions", json={
        "consent": True, "participant": "early", "session_key": "k" * 43})
    assert running.status_code == 201
    paused = client.patch(f"/api/studies/{study_id}", json={"status": "paused"}, headers=ADMIN)
    assert paused.status_code == 200 and paused.json()["status"] == "paused"
    public = client.get(f"/api/studies/{study_id}/public").json()
    assert public["status"] == "paused" and "try again later" in public["notice"]
    late = client.post(f"/api/studies/{study_id}/sessions", json={"consent": True, "participant": "late"})
    assert late.status_code == 409 and late.json()["detail"] == public["notice"]
    assert count(client, Rater) == 1
    # The running session resumes (a reloaded page) and answers to its end.
    resumed = client.post(f"/api/studies/{study_id}/sessions", json={
        "consent": True, "participant": "early", "session_key": "k" * 43})
    assert resumed.status_code == 200 and resumed.json()["resumed"] is True
    finish, tasks = run_session(client, type("R", (), {"headers": {"X-Rater-Token": "k" * 43}}))
    assert finish["status"] == "completed" and len(tasks) == 2 * 3 + 1  # two stimuli, one attention check
    assert client.patch(f"/api/studies/{study_id}", json={"status": "open"}, headers=ADMIN).json()["status"] == "open"
    assert client.post(f"/api/studies/{study_id}/sessions",
                       json={"consent": True, "participant": "late"}).status_code == 201


def test_a_closed_study_takes_no_raters_answers_or_stimuli_and_keeps_what_it_has(client):
    study_id = new_study(client, n_humans=2)
    rater = join(client, study_id)
    task = client.post("/api/tasks/next", headers=rater.headers).json()["task"]
    assert client.post("/api/answers", json=answer_for(task), headers=rater.headers).status_code == 200
    assert client.patch(f"/api/studies/{study_id}", json={"status": "closed"}, headers=ADMIN).status_code == 200
    task = client.post("/api/tasks/next", headers=rater.headers)
    assert task.status_code == 409 and "closed" in task.json()["detail"]
    refused = client.post("/api/answers", json=answer_for({"kind": "human_label", "assignment_id": 1}),
                          headers=rater.headers)
    assert refused.status_code == 409 and "answers you gave are kept" in refused.json()["detail"]
    started = client.post(f"/api/studies/{study_id}/sessions", json={"consent": True, "participant": "late"})
    assert started.status_code == 409 and "closed" in started.json()["detail"]
    added = upload(client, study_id)
    assert added.status_code == 409 and f"exprgen study open {study_id}" in added.json()["detail"]
    assert (count(client, Response), count(client, Rater), count(client, Stimulus)) == (1, 1, 2)
    assert len(client.get(f"/api/studies/{study_id}/responses.json", headers=ADMIN).json()["responses"]) == 1


@pytest.mark.parametrize("body", [{"status": "finished"}, {}, {"status": "open", "title": "x"}])
def test_bad_status_change_is_422_and_changes_nothing(client, body):
    study_id = new_study(client, n_humans=0)
    reply = client.patch(f"/api/studies/{study_id}", json=body, headers=ADMIN)
    assert reply.status_code == 422
    assert client.get(f"/api/studies/{study_id}", headers=ADMIN).json()["study"]["status"] == "open"
    assert client.patch("/api/studies/999", json={"status": "paused"}, headers=ADMIN).status_code == 404


@pytest.mark.parametrize("change, field", [
    ({"ratings_per_stimulus": 0}, "ratings_per_stimulus"),
    ({"stimuli_per_rater": "many"}, "stimuli_per_rater"),
    ({"stimuli_per_rater": "5"}, "stimuli_per_rater"),  # JSON's types only, as the API's document says
    ({"attention_failures_allowed": False}, "attention_failures_allowed"),
    ({"completion_code": "has space"}, "completion_code"),
    ({"title": "   "}, "title"),
    ({"attention_checks": [{"prompt": "Pick joy", "answer": "happy"}]}, "attention_checks"),
    ({"unexpected": 1}, "unexpected"),
    ({"attention_check_every": 0}, "attention_check_every"),
])
def test_bad_study_is_422_and_stores_nothing(client, change, field):
    response = client.post("/api/studies", json=study_body(**change), headers=ADMIN)
    assert response.status_code == 422
    assert field in json.dumps(response.json()["detail"])
    assert count(client, Study) == 0


# ---- stimuli

def test_upload_stimuli(client):
    study_id = new_study(client, n_humans=0)
    response = upload(client, study_id, characters=[("mira", "exprgen"), ("mira", "geometric"), ("finn", "exprgen")])
    assert response.status_code == 201, response.text
    body = response.json()
    assert [(s["character"], s["method"], s["known_label"]) for s in body["stimuli"]] == [
        ("mira", "exprgen", "joy"), ("mira", "geometric", "joy"), ("finn", "exprgen", "joy")]
    assert count(client, Image) == 4
    with client.app.state.session_factory() as session:
        human = session.scalars(select(Stimulus)).first().human_image
        assert human.consent["subject"] == "p-017" and human.source == "CK+ S010_006"
    monitor = client.get(f"/api/studies/{study_id}", headers=ADMIN).json()
    assert len(monitor["stimuli"]) == 3 and monitor["ratings_needed"] == 6
    assert upload(client, study_id, label=None).status_code == 201  # an unlabelled image (a selfie)


def png_claiming(width: int, height: int) -> bytes:
    """A PNG whose header claims width x height pixels, with one tiny compressed row (a decompression bomb)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    header = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = chunk(b"IDAT", zlib.compress(b"\0" * 64))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + idat + chunk(b"IEND", b"")


def gif() -> bytes:
    return image_bytes("GIF")


@pytest.mark.parametrize("kwargs, field, message", [
    ({"human": b"just some text, not a picture"}, "human_image", "not an image"),
    ({"human": b""}, "human_image", "empty"),
    ({"human": gif()}, "human_image", "only PNG, JPEG and WebP"),
    ({"human": noisy_png()[:5000]}, "human_image", "truncated or corrupt"),
    ({"human": image_bytes()[:-12]}, "human_image", "truncated or corrupt"),  # every pixel, but no IEND chunk
    ({"human": png_claiming(100_000, 100_000)}, "human_image", "pixels"),
    ({"renders": [b"\x89PNG\r\n\x1a\nnope"]}, "renders[0]", "not an image"),
    ({"renders": [image_bytes(), image_bytes()]}, "render_info", "1 entries for 2 renders"),
    ({"info": [{"character": "nobody", "method": "exprgen", "rig": {}}]}, "render_info", "no character 'nobody'"),
    ({"info": [{"character": "mira", "method": "exprgen", "rig": {"notAControl": 0.2}}]}, "render_info",
     "no rig parameter notAControl"),
    ({"info": [{"character": "mira", "method": "exprgen", "rig": {"browDown_L": 1.5}}]}, "render_info", "less than"),
    ({"info": [{"character": "mira", "method": "exprgen", "rig": {"browDown_L": True}}]}, "render_info",
     "valid number"),
    ({"info": [{"character": "mira", "method": "handmade", "rig": {}}]}, "render_info", "exprgen"),
    ({"characters": [("mira", "exprgen"), ("mira", "exprgen")]}, "render_info", "appears twice"),
    ({"label": "happy"}, "known_label", "not one of"),
    ({"consent": {"subject": "p-1"}}, "consent", "Field required"),
    ({"consent": "a string"}, "consent", "valid dictionary"),
    ({"raw_consent": "{not json"}, "consent", "not JSON"),
    ({"consent": CONSENT | {"given_at": "yesterday"}}, "given_at", "datetime"),
    ({"consent": CONSENT | {"given_at": 1_790_000_000}}, "given_at", "ISO 8601"),
])
def test_bad_upload_is_422_and_stores_nothing(client, kwargs, field, message):
    study_id = new_study(client, n_humans=0)
    response = upload(client, study_id, **kwargs)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"]
    assert any(field in map(str, d["loc"]) and message in d["msg"] for d in detail), detail
    assert count(client, Image) == 0 and count(client, Stimulus) == 0


def test_upload_against_a_manifest_that_breaks_its_schema_is_503_and_stores_nothing(database_url, tmp_path):
    models = tmp_path / "models"
    models.mkdir()
    manifest = json.loads((Settings().models_dir / "manifest.json").read_text())
    del manifest["characters"][0]["parameters"]
    (models / "manifest.json").write_text(json.dumps(manifest))
    with app_client(make_settings(database_url, tmp_path, models_dir=models)) as client:
        study_id = new_study(client, n_humans=0)
        response = upload(client, study_id)
        assert response.status_code == 503
        assert "characters[0]: 'parameters' is a required property" in response.json()["detail"]
        assert count(client, Image) == 0


def test_upload_caps_bytes_and_pixels(database_url, tmp_path):
    settings = make_settings(database_url, tmp_path, upload_max_bytes=2000, upload_max_pixels=10_000)
    with app_client(settings) as client:
        study_id = new_study(client, n_humans=0)
        big = image_bytes(size=(300, 300), color=(1, 2, 3))
        too_many_bytes = upload(client, study_id, human=noisy_png())
        assert too_many_bytes.status_code == 422 and "2000 bytes" in too_many_bytes.text
        too_many_pixels = upload(client, study_id, human=big)
        assert too_many_pixels.status_code == 422 and "300x300 pixels" in too_many_pixels.text
        assert upload(client, study_id, human=image_bytes(size=(10, 10)),
                      renders=[image_bytes(size=(10, 10))]).status_code == 201


def test_an_upload_being_checked_holds_no_thread_of_the_raters_requests(database_url, tmp_path, monkeypatch):
    """With one thread for requests (the default), a rater is answered while an upload's images are still
    being decoded: the checks run on threads of their own. The upload is then stored as usual."""
    released, checking = threading.Event(), threading.Event()
    check_image = stimuli.check_image

    def held_check(*args, **kwargs):
        checking.set()
        assert released.wait(20), "the test never let the check go on"
        return check_image(*args, **kwargs)

    with app_client(make_settings(database_url, tmp_path)) as client:
        study_id = new_study(client)
        rater = join(client, study_id)
        monkeypatch.setattr(stimuli, "check_image", held_check)
        uploads, raters = [], []
        uploading = threading.Thread(target=lambda: uploads.append(upload(client, study_id)))
        asking = threading.Thread(target=lambda: raters.append(client.post("/api/tasks/next", headers=rater.headers)))
        uploading.start()
        try:
            assert checking.wait(20)
            asking.start()
            asking.join(timeout=10)
            answered_meanwhile = not asking.is_alive()
        finally:
            released.set()
            uploading.join()
            asking.join()
    assert answered_meanwhile, "the rater waited for the upload's checks"
    assert raters[0].status_code == 200 and raters[0].json()["task"] is not None
    assert uploads[0].status_code == 201


def test_upload_to_a_missing_study_is_404(client):
    assert upload(client, 12345).status_code == 404


# ---- sessions

def test_start_prolific_session_records_the_platform(client):
    study_id = new_study(client)
    rater = join(client, study_id, pid="abc123")
    with client.app.state.session_factory() as session:
        row = session.scalars(select(Rater)).one()
    assert (row.platform, row.platform_rater_id) == ("prolific", "abc123")
    assert row.platform_params == {"PROLIFIC_PID": "abc123", "STUDY_ID": "s1", "SESSION_ID": "xabc123"}
    assert 1 <= row.order_seed < 1 << 61 and (row.status, row.stimuli_done, row.open_assignment_id) == (
        "active", 0, None)
    assert rater.headers["X-Rater-Token"] not in row.token_hash  # only a hash is stored
    again = client.post(f"/api/studies/{study_id}/sessions", json={
        "consent": True, "PROLIFIC_PID": "abc123", "STUDY_ID": "s1", "SESSION_ID": "other"})
    assert again.status_code == 409 and "already started" in again.json()["detail"]


def test_mturk_session_and_preview(client):
    study_id = new_study(client)
    preview = client.post(f"/api/studies/{study_id}/sessions", json={
        "consent": True, "assignmentId": "ASSIGNMENT_ID_NOT_AVAILABLE", "hitId": "H1"})
    assert preview.status_code == 200 and preview.json()["preview"] is True and preview.json()["token"] is None
    assert count(client, Rater) == 0
    params = {"consent": True, "workerId": "W1", "assignmentId": "A1", "hitId": "H1",
              "turkSubmitTo": "https://workersandbox.mturk.com"}
    started = client.post(f"/api/studies/{study_id}/sessions", json=params)
    assert started.status_code == 201
    finish, _ = run_session(client, type("R", (), {"headers": {"X-Rater-Token": started.json()["token"]}}))
    assert finish["redirect"] == {"url": "https://workersandbox.mturk.com/mturk/externalSubmit", "method": "POST",
                                  "fields": {"assignmentId": "A1", "completionCode": "C0DE1234"}}


@pytest.mark.parametrize("body, message", [
    ({"PROLIFIC_PID": "p1", "STUDY_ID": "s1", "SESSION_ID": "x"}, "consent"),
    ({"consent": False, "PROLIFIC_PID": "p1", "STUDY_ID": "s1", "SESSION_ID": "x"}, "consent"),
    ({"consent": 1, "PROLIFIC_PID": "p1", "STUDY_ID": "s1", "SESSION_ID": "x"}, "consent"),
    ({"consent": True, "PROLIFIC_PID": "p1", "STUDY_ID": "s1"}, "all of PROLIFIC_PID, STUDY_ID and SESSION_ID"),
    ({"consent": True}, "exactly one platform"),
    ({"consent": True, "PROLIFIC_PID": "p1", "STUDY_ID": "s1", "SESSION_ID": "x", "workerId": "w"},
     "exactly one platform"),
    ({"consent": True, "workerId": "W1", "assignmentId": "A1", "hitId": "H1",
      "turkSubmitTo": "https://evil.example"}, "turkSubmitTo"),
    ({"consent": True, "PROLIFIC_PID": "p 1<script>", "STUDY_ID": "s1", "SESSION_ID": "x"}, "PROLIFIC_PID"),
])
def test_bad_session_start_is_422_and_stores_nothing(client, body, message):
    study_id = new_study(client, n_humans=1)
    response = client.post(f"/api/studies/{study_id}/sessions", json=body)
    assert response.status_code == 422
    assert message in json.dumps(response.json()["detail"])
    assert count(client, Rater) == 0


# ---- a whole rater session

def test_whole_session_from_first_task_to_completion_code(client):
    study_id = new_study(client)
    rater = join(client, study_id)
    step = client.post("/api/tasks/next", headers=rater.headers).json()
    task = step["task"]
    assert task["kind"] == "character_label" and list(task["images"]) == ["character"]
    assert task["options"] == list(EXPRESSIONS)
    assert step["progress"] == {"done": 0, "total": 2 * 3 + 1}
    assert client.post("/api/tasks/next", headers=rater.headers).json()["task"] == task  # asking again: same
    character = client.get(task["images"]["character"], headers=rater.headers)
    assert character.status_code == 200 and character.headers["content-type"] == "image/png"
    human_url = f"/api/tasks/{task['assignment_id']}/images/human"
    early = client.get(human_url, headers=rater.headers)
    assert early.status_code == 409 and "primed" in early.json()["detail"]

    step = client.post("/api/answers", json=answer_for(task, "anger"), headers=rater.headers).json()["next"]
    assert step["task"]["kind"] == "human_label" and list(step["task"]["images"]) == ["human"]
    human = client.get(human_url, headers=rater.headers)
    assert human.status_code == 200
    with client.app.state.session_factory() as session:  # each role is its own picture of the assignment's stimulus
        stimulus = session.get(Assignment, task["assignment_id"]).stimulus
        assert character.content == stimulus.render_image.data
        assert human.content == stimulus.human_image.image.data != character.content
    step = client.post("/api/answers", json=answer_for(step["task"]), headers=rater.headers).json()["next"]
    assert step["task"]["kind"] == "closeness" and set(step["task"]["images"]) == {"human", "character"}
    assert step["task"]["options"] == [1, 2, 3, 4, 5]
    step = client.post("/api/answers", json=answer_for(step["task"]), headers=rater.headers).json()["next"]
    assert step["task"]["kind"] == "attention" and step["task"]["prompt"] == "Please select Surprise."
    assert step["progress"] == {"done": 3, "total": 7}
    step = client.post("/api/answers", json=answer_for(step["task"], "surprise"), headers=rater.headers).json()["next"]
    assert step["task"]["kind"] == "character_label" and step["task"]["assignment_id"] != task["assignment_id"]
    for _ in range(3):
        step = client.post("/api/answers", json=answer_for(step["task"]), headers=rater.headers).json()["next"]
    assert step["task"] is None and step["progress"] == {"done": 7, "total": 7}
    assert step["finish"] == {
        "status": "completed", "message": "Thank you! You have finished this study.", "completion_code": "C0DE1234",
        "redirect": {"url": "https://app.prolific.com/submissions/complete?cc=C0DE1234", "method": "GET",
                     "fields": {}}}
    assert client.post("/api/tasks/next", headers=rater.headers).json()["finish"]["completion_code"] == "C0DE1234"
    assert count(client, Response) == 6


def test_retried_answer_counts_once(client):
    study_id = new_study(client)
    rater = join(client, study_id)
    task = client.post("/api/tasks/next", headers=rater.headers).json()["task"]
    body = answer_for(task, "joy")
    first = client.post("/api/answers", json=body, headers=rater.headers)
    retry = client.post("/api/answers", json=body, headers=rater.headers)
    assert first.status_code == retry.status_code == 200
    assert first.json()["accepted"] is True and retry.json()["accepted"] is False
    assert retry.json()["next"] == first.json()["next"]
    assert count(client, Response) == 1
    changed = client.post("/api/answers", json=body | {"label": "fear"}, headers=rater.headers)
    assert changed.status_code == 422 and "different answer" in changed.text
    again_new_key = client.post("/api/answers", json=answer_for(task, "joy"), headers=rater.headers)
    assert again_new_key.status_code == 409 and "not the question being asked" in again_new_key.json()["detail"]
    assert count(client, Response) == 1


@pytest.mark.parametrize("change, message", [
    ({"label": "happy"}, "label"),
    ({"label": None, "closeness": 3}, "has label"),
    ({"idempotency_key": "short"}, "idempotency_key"),
    ({"idempotency_key": "has spaces in it"}, "idempotency_key"),
    ({"assignment_id": None, "check_index": 0}, "has assignment_id"),
    ({"kind": "closeness", "closeness": 6, "label": None}, "closeness"),
    ({"kind": "closeness", "closeness": "4", "label": None}, "valid integer"),
    ({"assignment_id": True}, "valid integer"),
    ({"kind": "closeness"}, "no label"),
    ({"extra": True}, "extra"),
])
def test_bad_answer_is_422_and_stores_nothing(client, change, message):
    study_id = new_study(client)
    rater = join(client, study_id)
    task = client.post("/api/tasks/next", headers=rater.headers).json()["task"]
    response = client.post("/api/answers", json=answer_for(task) | change, headers=rater.headers)
    assert response.status_code == 422
    assert message in json.dumps(response.json()["detail"])
    assert count(client, Response) == 0


def test_rater_endpoints_need_a_rater_token(client):
    study_id = new_study(client)
    for headers in ({}, {"X-Rater-Token": "made-up"}):
        assert client.post("/api/tasks/next", headers=headers).status_code == 401
        assert client.post("/api/answers", json={}, headers=headers).status_code in (401, 422)
        assert client.get("/api/tasks/1/images/character", headers=headers).status_code == 401
    rater = join(client, study_id)
    assert client.get(f"/api/studies/{study_id}/responses.json", headers=rater.headers).status_code == 401


def test_no_rater_sees_or_answers_for_another(client):
    study_id = new_study(client)
    one, two = join(client, study_id), join(client, study_id)
    task = client.post("/api/tasks/next", headers=one.headers).json()["task"]
    client.post("/api/tasks/next", headers=two.headers)
    assert client.get(task["images"]["character"], headers=two.headers).status_code == 404
    stolen = client.post("/api/answers", json=answer_for(task), headers=two.headers)
    assert stolen.status_code == 409
    assert count(client, Response) == 0


def test_failed_attention_check_ends_politely_and_keeps_answers_apart(client):
    study_id = new_study(client)
    rater = join(client, study_id)
    finish, tasks = run_session(client, rater, attention="joy")
    assert [t["kind"] for t in tasks] == ["character_label", "human_label", "closeness", "attention"]
    assert finish["status"] == "screened_out" and finish["completion_code"] is None
    assert "Thank you for your time" in finish["message"]
    late = client.post("/api/answers", json=answer_for(tasks[0]), headers=rater.headers)
    assert late.status_code == 409 and "ended" in late.json()["detail"]
    monitor = client.get(f"/api/studies/{study_id}", headers=ADMIN).json()
    assert monitor["raters"]["screened_out"] == 1
    assert all(s["assigned_count"] == 0 for s in monitor["stimuli"])  # the stimulus is free for others
    exported = client.get(f"/api/studies/{study_id}/responses.json", headers=ADMIN).json()
    assert len(exported["responses"]) == 3 and all(r["excluded"] for r in exported["responses"])
    assert exported["attention_checks"][0]["passed"] is False


def test_attention_failures_allowed(client):
    study_id = new_study(client, attention_failures_allowed=1, attention_checks=[
        {"prompt": "Please select Surprise.", "answer": "surprise"}, {"prompt": "Select Fear.", "answer": "fear"}])
    finish, tasks = run_session(client, join(client, study_id), attention="surprise")  # fails one of two
    assert finish["status"] == "completed"
    assert [t["kind"] for t in tasks].count("attention") == 2


def test_assignment_is_balanced_and_never_repeats(client):
    study_id = new_study(client, n_humans=3, ratings_per_stimulus=2, stimuli_per_rater=3, attention_checks=[])
    seen = []
    for _ in range(2):
        _, tasks = run_session(client, join(client, study_id))
        assignment_ids = {t["assignment_id"] for t in tasks}
        assert len(assignment_ids) == 3
        seen.append(tasks)
    monitor = client.get(f"/api/studies/{study_id}", headers=ADMIN).json()
    assert [s["completed_count"] for s in monitor["stimuli"]] == [2, 2, 2]
    assert monitor["ratings_completed"] == monitor["ratings_needed"] == 6
    late = run_session(client, join(client, study_id))  # nothing left: finishes at once, with the code
    assert late[1] == [] and late[0]["status"] == "completed"


def test_concurrent_raters_get_balanced_stimuli(client):
    study_id = new_study(client, n_humans=3, ratings_per_stimulus=2, stimuli_per_rater=1, attention_checks=[])
    raters = [join(client, study_id) for _ in range(8)]
    factory = client.app.state.session_factory
    with factory() as session:
        token_hashes = [r.token_hash for r in session.scalars(select(Rater).order_by(Rater.id))]
    barrier = threading.Barrier(len(token_hashes))
    results, errors = {}, []

    def claim(token_hash):
        try:
            barrier.wait()
            with factory() as session:
                rater, study = begin_rater_request(session, token_hash, client.app.state.rate_limits, "testclient")
                step = next_step(session, rater, study)
                save(session, rater)
                session.commit()
                results[token_hash] = step.task
        except Exception as error:  # noqa: BLE001 - reported below
            errors.append(error)

    threads = [threading.Thread(target=claim, args=(token_hash,)) for token_hash in token_hashes]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    assert len(raters) == 8 and sum(task is not None for task in results.values()) == 6
    monitor = client.get(f"/api/studies/{study_id}", headers=ADMIN).json()
    assert [s["assigned_count"] for s in monitor["stimuli"]] == [2, 2, 2]


def test_a_claim_in_progress_does_not_hold_up_another_raters_claim(postgres_server, tmp_path):
    """PostgreSQL: while one rater's claim of the least-assigned stimulus is not yet committed (its row locked),
    another rater's claim takes the next stimulus at once instead of waiting for that commit."""
    with app_client(make_settings(postgres_server(), tmp_path)) as client:
        study_id = new_study(client, n_humans=2, stimuli_per_rater=1, attention_checks=[])
        join(client, study_id), join(client, study_id)
        factory, limits = client.app.state.session_factory, client.app.state.rate_limits
        with factory() as session:
            first, second = session.scalars(select(Rater.token_hash).order_by(Rater.id)).all()

        def claim(session, token_hash):
            rater, study = begin_rater_request(session, token_hash, limits, "testclient")
            task = next_step(session, rater, study).task
            save(session, rater)
            return task

        claimed = []

        def claim_and_commit():
            with factory() as session:
                claimed.append(claim(session, second))
                session.commit()

        with factory() as holding:
            held = claim(holding, first)  # not committed: its stimulus's row stays locked
            other = threading.Thread(target=claim_and_commit)
            other.start()
            other.join(timeout=10)
            waited = other.is_alive()
            holding.commit()
        other.join()
        assert not waited, "the second claim waited for the first one's commit"
        assert held is not None and claimed[0] is not None and claimed[0].assignment_id != held.assignment_id
        monitor = client.get(f"/api/studies/{study_id}", headers=ADMIN).json()
        assert [s["assigned_count"] for s in monitor["stimuli"]] == [1, 1]


def test_a_raters_images_leave_the_connections_prepared_statements_in_place(postgres_server, tmp_path):
    """PostgreSQL: a rater's image is read outside a transaction, so no ROLLBACK makes psycopg forget the
    statements it has prepared on the connection: after the sixth read of an image its query is prepared, and
    so is the rater query of the requests between them. Each pooled connection is asked (checked out at once)."""
    with app_client(make_settings(postgres_server(), tmp_path)) as client:
        study_id = new_study(client, stimuli_per_rater=1, attention_checks=[])
        rater = join(client, study_id)
        for _ in range(6):
            task = client.post("/api/tasks/next", headers=rater.headers).json()["task"]
            image = client.get(f"/api/tasks/{task['assignment_id']}/images/character", headers=rater.headers)
            assert image.status_code == 200
        engine = client.app.state.engine
        connections = [engine.connect() for _ in range(engine.pool.checkedin())]
        try:
            prepared = [statement for connection in connections for (statement,) in
                        connection.exec_driver_sql("SELECT statement FROM pg_prepared_statements").all()]
        finally:
            for connection in connections:
                connection.close()
    assert any("images.data" in statement for statement in prepared), prepared
    assert any("FOR UPDATE" in statement and "raters.token_hash" in statement for statement in prepared), prepared


def test_a_raters_limit_holds_across_servers_and_a_request_over_it_changes_nothing(database_url, tmp_path):
    """Two app instances over one database (two processes, or two machines) take from the rater's one bucket;
    a refused answer counts as well; the request over the limit is a 429 that stores and changes nothing."""
    settings = make_settings(database_url, tmp_path, rater_requests_per_minute=4)
    with app_client(settings) as one, app_client(settings) as two:
        study_id = new_study(one)
        rater, other = join(one, study_id), join(two, study_id)
        task = one.post("/api/tasks/next", headers=rater.headers).json()["task"]
        assert two.post("/api/answers", json=answer_for(task), headers=rater.headers).status_code == 200
        assert one.post("/api/answers", json=answer_for(task), headers=rater.headers).status_code == 409  # answered
        task = two.post("/api/tasks/next", headers=rater.headers).json()["task"]  # the fourth request

        def rater_row():
            with one.app.state.session_factory() as session:
                row = session.scalars(select(Rater).where(Rater.platform_rater_id == rater.pid)).one()
                return row.open_answered, row.last_seen_at, row.rate_tokens, row.rate_counted_at

        before = rater_row()
        over = one.post("/api/answers", json=answer_for(task), headers=rater.headers)
        assert over.status_code == 429 and "slow down" in over.json()["detail"]
        assert 1 <= int(over.headers["retry-after"]) <= 15  # four a minute: one more within 15 s
        assert two.post("/api/tasks/next", headers=rater.headers).status_code == 429
        image = f"/api/tasks/{task['assignment_id']}/images/character"
        assert two.get(image, headers=rater.headers).status_code == 429
        assert rater_row() == before and count(one, Response) == 1
        assert one.post("/api/tasks/next", headers=other.headers).status_code == 200  # per rater


def test_concurrent_requests_never_take_more_than_a_bucket_holds(database_url, tmp_path):
    """Requests racing for a bucket's last tokens from two app instances: a rater's (their row's bucket) and
    unknown tokens from one address (the address's row): exactly as many pass as the bucket holds."""
    settings = make_settings(database_url, tmp_path, rater_requests_per_minute=5, unknown_tokens_per_ip_per_minute=5)
    with app_client(settings) as one, app_client(settings) as two:
        rater = join(one, new_study(one, n_humans=1))
        for headers, passed in ((lambda: rater.headers, 200),
                                (lambda: {"X-Rater-Token": secrets.token_urlsafe(32)}, 401)):
            barrier = threading.Barrier(12)
            statuses = []

            def send(client, headers=headers):
                barrier.wait()
                statuses.append(client.post("/api/tasks/next", headers=headers()).status_code)

            threads = [threading.Thread(target=send, args=((one, two)[index % 2],)) for index in range(12)]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            assert sorted(statuses) == [passed] * 5 + [429] * 7, statuses


# ---- exports and deletion

def test_exports(client):
    study_id = new_study(client)
    run_session(client, join(client, study_id, pid="rater1"))
    as_json = client.get(f"/api/studies/{study_id}/responses.json", headers=ADMIN).json()
    rows = as_json["responses"]
    assert len(rows) == 6 and {r["question"] for r in rows} == {"character_label", "human_label", "closeness"}
    assert all(r["platform_rater_id"] == "rater1" and not r["excluded"] for r in rows)
    assert [r["position"] for r in rows] == [0, 0, 0, 1, 1, 1]
    as_csv = client.get(f"/api/studies/{study_id}/responses.csv", headers=ADMIN)
    assert as_csv.headers["content-type"].startswith("text/csv")
    assert "attachment" in as_csv.headers["content-disposition"]
    parsed = list(csv.DictReader(io.StringIO(as_csv.text)))
    assert [int(r["response_id"]) for r in parsed] == [r["response_id"] for r in rows]
    assert parsed[2]["closeness"] == "4" and parsed[0]["label"] in EXPRESSIONS
    assert client.get("/api/studies/999/responses.csv", headers=ADMIN).status_code == 404


def test_delete_a_raters_data(client):
    study_id = new_study(client)
    rater = join(client, study_id, pid="leaving")
    stays = join(client, study_id, pid="stays")
    run_session(client, rater)
    client.post("/api/tasks/next", headers=stays.headers)
    deleted = client.delete(f"/api/studies/{study_id}/raters/prolific/leaving", headers=ADMIN)
    assert deleted.status_code == 200 and deleted.json() == {"deleted": True, "responses_deleted": 6}
    assert count(client, Rater) == 1 and count(client, Response) == 0
    assert client.post("/api/tasks/next", headers=rater.headers).status_code == 401
    monitor = client.get(f"/api/studies/{study_id}", headers=ADMIN).json()
    assert sum(s["assigned_count"] for s in monitor["stimuli"]) == 1  # only the remaining rater's
    assert client.delete(f"/api/studies/{study_id}/raters/prolific/leaving", headers=ADMIN).status_code == 404
    assert client.delete(f"/api/studies/{study_id}/raters/myspace/x", headers=ADMIN).status_code == 422


def test_request_bodies_over_the_cap_are_413_before_being_read(database_url, tmp_path):
    settings = make_settings(database_url, tmp_path, upload_max_bytes=1000)
    with app_client(settings) as client:
        study_id = new_study(client, n_humans=0)
        cap = (64 + 1) * 1000 + (1 << 20)
        huge = upload(client, study_id, human=b"\0" * (cap + 1))
        assert huge.status_code == 413 and f"limit of {cap} bytes" in huge.json()["detail"]

        def chunks():  # no Content-Length: the cap is counted as the body streams in
            yield (b'--x\r\nContent-Disposition: form-data; name="human_image"; filename="a.png"\r\n'
                   b"Content-Type: image/png\r\n\r\n")
            for _ in range(cap // 65536 + 2):
                yield b"\0" * 65536
        streamed = client.post(f"/api/studies/{study_id}/stimuli", content=chunks(), headers=ADMIN | {
            "Content-Type": "multipart/form-data; boundary=x"})
        assert streamed.status_code == 413
    assert count(client, Image) == 0


def test_json_bodies_over_their_small_cap_are_413_before_being_parsed(database_url, tmp_path):
    with app_client(make_settings(database_url, tmp_path)) as client:
        study_id = new_study(client, n_humans=1)
        big = json.dumps({"consent": True, "participant": "p1", "padding": "x" * 65536}).encode()
        declared = client.post(f"/api/studies/{study_id}/sessions", content=big,
                               headers={"Content-Type": "application/json"})
        assert declared.status_code == 413 and "limit of 65536 bytes" in declared.json()["detail"]
        # No Content-Length: counted as it streams in.
        streamed = client.post(f"/api/studies/{study_id}/sessions", content=iter([big[:40000], big[40000:]]),
                               headers={"Content-Type": "application/json"})
        assert streamed.status_code == 413
        # Refused for its size before its token is looked at, let alone the body parsed.
        answers = client.post("/api/answers", content=big, headers={"X-Rater-Token": "nobody",
                                                                    "Content-Type": "application/json"})
        assert answers.status_code == 413
        assert count(client, Rater) == 0
        # The same start, small: welcome.
        assert client.post(f"/api/studies/{study_id}/sessions",
                           json={"consent": True, "participant": "p1"}).status_code == 201


def test_validation_errors_say_where_without_echoing_the_input(client):
    study_id = new_study(client, n_humans=1)
    sent = "p" * 30000
    response = client.post(f"/api/studies/{study_id}/sessions", json={"consent": True, "participant": sent})
    assert response.status_code == 422
    assert sent[:100] not in response.text and len(response.content) < 2000
    (error,) = response.json()["detail"]
    assert error["loc"] == ["body", "participant"] and "input" not in error and error["msg"]
    assert count(client, Rater) == 0


def test_several_servers_start_at_once_on_one_database(database_url):
    # Worker processes starting together each run the migrations: on PostgreSQL an advisory lock queues
    # them, on SQLite BEGIN IMMEDIATE does.
    import subprocess
    import sys

    script = ("import sys; from exprgen_server.db import Schema, create_db_engine; "
              "Schema(create_db_engine(sys.argv[1])).ensure()")
    workers = [subprocess.Popen([sys.executable, "-c", script, database_url], stderr=subprocess.PIPE, text=True)
               for _ in range(4)]
    for worker in workers:
        _, stderr = worker.communicate(timeout=120)
        assert worker.returncode == 0, stderr
    engine = create_db_engine(database_url)
    with engine.connect() as connection:
        assert connection.exec_driver_sql("SELECT version_num FROM alembic_version").scalars().all() == [
            newest_revision()]
        assert "responses" in inspect(connection).get_table_names()
    engine.dispose()


def _open_at_the_barrier(database_url, barrier) -> str:
    engine = create_db_engine(database_url)
    barrier.wait()
    try:
        with engine.connect() as connection:
            return connection.exec_driver_sql("PRAGMA journal_mode").scalar_one()
    except Exception as error:  # the parent counts them
        return repr(error)
    finally:
        engine.dispose()


def test_processes_opening_a_new_sqlite_file_at_once_all_get_its_wal(tmp_path):
    # Switching a new file to WAL needs its exclusive lock, and SQLite refuses one of two processes asking at
    # once instead of letting it wait; without the retry, 17 of 1,200 such opens failed here (6 at a time).
    import multiprocessing

    context = multiprocessing.get_context("fork")
    with context.Manager() as manager, context.Pool(6) as pool:
        answers = []
        for round_ in range(60):
            barrier = manager.Barrier(6)
            url = f"sqlite:///{tmp_path / f'round{round_}.sqlite3'}"
            answers += pool.starmap(_open_at_the_barrier, [(url, barrier)] * 6)
    assert [a for a in answers if a != "wal"] == []


def test_a_server_starting_while_another_migrates_waits_for_its_commit(database_url):
    # The race the test above can only hit by chance: this process migrates and holds its transaction open
    # past the migrations, as a slow worker would; the worker started meanwhile must wait for the COMMIT and
    # then find the tables, not look earlier, find none and create them again.
    import subprocess
    import sys
    import time

    script = ("import sys; from exprgen_server.db import Schema, create_db_engine; print('migrating', flush=True); "
              "Schema(create_db_engine(sys.argv[1])).ensure()")
    engine = create_db_engine(database_url)
    with engine.connect().execution_options(**{WRITE: True}) as connection:
        with connection.begin():
            upgrade(connection)
            worker = subprocess.Popen([sys.executable, "-c", script, database_url], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
            assert worker.stdout.readline() == "migrating\n"
            time.sleep(1.0)  # ample for the worker to connect and reach the lock
            assert worker.poll() is None, worker.communicate()[1]
        _, stderr = worker.communicate(timeout=120)
    assert worker.returncode == 0, stderr
    with engine.connect() as connection:
        assert connection.exec_driver_sql("SELECT version_num FROM alembic_version").scalars().all() == [
            newest_revision()]
    engine.dispose()


def test_exprgen_serve_refuses_production_without_an_admin_token(exprgen_command, tmp_path):
    import os
    import subprocess

    env = {**os.environ, "EXPRGEN_ENV": "production", "EXPRGEN_ADMIN_TOKEN": "",
           "DATABASE_URL": f"sqlite:///{tmp_path / 'db.sqlite3'}"}
    result = subprocess.run([*exprgen_command, "serve", "--port", "0"], env=env, capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2
    assert "EXPRGEN_ENV=production needs EXPRGEN_ADMIN_TOKEN" in result.stderr
    assert not (tmp_path / "db.sqlite3").exists()


def test_exprgen_serve_refuses_no_workers(exprgen_command, tmp_path):
    import os
    import subprocess

    env = {**os.environ, "DATABASE_URL": f"sqlite:///{tmp_path / 'db.sqlite3'}"}
    result = subprocess.run([*exprgen_command, "serve", "--port", "0", "--workers", "0"], env=env,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "--workers 0: give 1 or more server processes" in result.stderr
    assert not (tmp_path / "db.sqlite3").exists()
