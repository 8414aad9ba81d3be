"""Helpers for the rating-study tests: an app over a given database, images, a study with stimuli, raters."""

import io
import itertools
import os
import json
import threading
import time
import uuid
from contextlib import contextmanager
from types import SimpleNamespace

import uvicorn

from fastapi.testclient import TestClient
from PIL import Image
from sqlalchemy import func, select

from exprgen_core.paths import MODELS_DIR
from exprgen_server.config import Settings
from exprgen_server.main import create_app

ADMIN_TOKEN = "test-admin-token-0123456789abcdef"
ADMIN = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
ARTIST = 0x013B  # an EXIF tag, standing for everything a phone writes into its photos
RENDER_SIZE = 96  # small renders: the software WebGL shares the test machine's cores
CONSENT = {"subject": "p-017", "given_at": "2026-11-02T10:00:00Z", "scope": "shown to raters in perceptual studies",
           "document": "ExprGen consent form v2"}


def make_settings(database_url: str, tmp_path, **overrides) -> Settings:
    fields = {"models_dir": MODELS_DIR, "web_dist_dir": tmp_path / "no-dist", "database_url": database_url,
              "admin_token": ADMIN_TOKEN}
    return Settings(**(fields | overrides))


def image_bytes(kind: str = "PNG", size=(16, 12), color=(200, 120, 40)) -> bytes:
    buffer = io.BytesIO()
    Image.new("RGB", size, color).save(buffer, kind)
    return buffer.getvalue()


def noisy_png(size=(64, 64)) -> bytes:
    """A PNG that does not compress (random pixels): its byte size is about 3 bytes per pixel."""
    buffer = io.BytesIO()
    Image.frombytes("RGB", size, os.urandom(size[0] * size[1] * 3)).save(buffer, "PNG")
    return buffer.getvalue()


def study_body(**overrides) -> dict:
    body = {
        "title": "Pilot", "instructions": "Pick the expression you see.", "consent_text": "I agree to take part.",
        "ratings_per_stimulus": 2, "stimuli_per_rater": 2, "attention_check_every": 1,
        "attention_failures_allowed": 0,
        "attention_checks": [{"prompt": "Please select Surprise.", "answer": "surprise"}],
        "completion_code": "C0DE1234",
    }
    return body | overrides


_uploads = itertools.count()


def distinct_face() -> bytes:
    """A small picture unlike any other this process uploaded (a study refuses the same picture twice)."""
    index = next(_uploads)
    return image_bytes(color=(index % 256, index // 256 % 256, 77))


def upload(client: TestClient, study_id: int, *, characters=(("mira", "exprgen"),), label="joy", human=None,
           renders=None, info=None, consent=None, raw_consent=None, headers=ADMIN):
    info = info if info is not None else [
        {"character": c, "method": m, "rig": {"browDown_L": 0.5} if c == "mira" else {}} for c, m in characters
    ]
    renders = renders if renders is not None else [image_bytes(color=(i * 40, 10, 10)) for i in range(len(info))]
    files = [("human_image", ("face.png", human if human is not None else distinct_face(), "image/png"))]
    files += [("renders", (f"render{i}.png", data, "image/png")) for i, data in enumerate(renders)]
    consent_field = raw_consent if raw_consent is not None else json.dumps(consent if consent is not None else CONSENT)
    data = {"consent": consent_field, "source": "CK+ S010_006",
            "render_info": json.dumps(info)}
    if label is not None:
        data["known_label"] = label
    return client.post(f"/api/studies/{study_id}/stimuli", files=files, data=data, headers=headers)


def new_study(client: TestClient, n_humans: int = 3, **overrides) -> int:
    response = client.post("/api/studies", json=study_body(**overrides), headers=ADMIN)
    assert response.status_code == 201, response.text
    study_id = response.json()["id"]
    for index in range(n_humans):
        assert upload(client, study_id, label=("joy", "anger", "fear", "sadness")[index % 4]).status_code == 201
    return study_id


def start_session(client: TestClient, study_id: int, pid: str, **fields):
    """POST a Prolific participant's session start, with any other body `fields` (session_key, say)."""
    return client.post(f"/api/studies/{study_id}/sessions", json={
        "consent": True, "PROLIFIC_PID": pid, "STUDY_ID": "s1", "SESSION_ID": f"x{pid}"} | fields)


def join(client: TestClient, study_id: int, pid: str | None = None) -> SimpleNamespace:
    pid = pid or f"pid{uuid.uuid4().hex[:12]}"
    response = start_session(client, study_id, pid)
    assert response.status_code == 201, response.text
    return SimpleNamespace(pid=pid, headers={"X-Rater-Token": response.json()["token"]})


def answer_for(task: dict, label: str = "joy", closeness: int = 4) -> dict:
    body = {"idempotency_key": uuid.uuid4().hex, "kind": task["kind"]}
    if task["kind"] == "attention":
        return body | {"check_index": task["check_index"], "label": label}
    body["assignment_id"] = task["assignment_id"]
    return body | ({"closeness": closeness} if task["kind"] == "closeness" else {"label": label})


def app_client(settings: Settings) -> TestClient:
    return TestClient(create_app(settings))


def count(client: TestClient, model) -> int:
    """How many rows of `model` the app's database holds."""
    return stored(client.app, model)


def clean_env(**extra) -> dict:
    """This environment without the server settings a developer may have set, plus `extra`."""
    env = {key: value for key, value in os.environ.items() if key not in ("EXPRGEN_ADMIN_TOKEN", "DATABASE_URL")}
    return env | extra


@contextmanager
def study_server(settings, port):
    """The real app under uvicorn on 127.0.0.1:port, in a thread; yields (its URL, the app)."""
    app = create_app(settings)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "the study server did not start"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}", app
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def stored(app, model) -> int:
    """How many rows of `model` the database of `app` (a running server's, say) holds."""
    with app.state.session_factory() as session:
        return session.scalar(select(func.count()).select_from(model))
