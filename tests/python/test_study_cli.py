"""`exprgen study add-stimuli` against a real study server on loopback (on SQLite and on PostgreSQL), its
refusals, and `exprgen db upgrade`."""

import io
import json
import subprocess

import httpx
import pytest
from PIL import Image as PILImage
from sqlalchemy import inspect, select

from exprgen_core.manifest import read_manifest
from exprgen_core.paths import MODELS_DIR
from exprgen_core.vocabulary import METHODS
from exprgen_server.cli import newest_revision
from exprgen_server.db import create_db_engine
from exprgen_server.models import HumanImage, Image, Stimulus
from exprgen_server.schemas import Consent

from study_client import ADMIN, ARTIST, CONSENT, RENDER_SIZE, clean_env, make_settings, stored, study_body, \
    study_server

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def transfer_rigs(photos, exprgen_command):
    """What `exprgen transfer --json` gives for face.jpg: method -> character -> rig."""
    rigs = {}
    for method in METHODS:
        result = subprocess.run([*exprgen_command, "transfer", str(photos / "face.jpg"), "--json", "--method", method],
                                capture_output=True, text=True, timeout=300)
        assert result.returncode == 0, result.stderr
        rigs[method] = json.loads(result.stdout)["rigs"]
    return rigs


@pytest.fixture
def server(database_url, tmp_path, free_port):
    """A running server with one empty study: (URL, app, study id)."""
    with study_server(make_settings(database_url, tmp_path), free_port) as (url, app):
        reply = httpx.post(f"{url}/api/studies", json=study_body(), headers=ADMIN)
        assert reply.status_code == 201, reply.text
        yield url, app, reply.json()["id"]


def add_stimuli(exprgen_command, *args, env=None):
    return subprocess.run([*exprgen_command, "study", "add-stimuli", *map(str, args)], capture_output=True,
                          text=True, timeout=600, env=env or clean_env())


# ---- add-stimuli

def test_add_stimuli_uploads_both_methods_for_every_character(server, photos, transfer_rigs, exprgen_command):
    url, app, study_id = server
    result = add_stimuli(exprgen_command, "--study", study_id, "--server", url, "--token-file", photos / "admin.token",
                         "--consent-file", photos / "consent.json", "--label", "joy", "--source", "test photos",
                         "--size", RENDER_SIZE, photos / "face.jpg", photos / "empty.png")
    # The photo without a face is skipped and reported, and makes the command fail; the other went in.
    assert result.returncode == 1, result.stderr
    assert f"{photos / 'empty.png'}: no face found; skipped" in result.stderr
    assert "1 of 2 photos skipped" in result.stderr
    assert f"{photos / 'face.jpg'}: human image" in result.stdout

    characters = [entry["name"] for entry in read_manifest(MODELS_DIR / "manifest.json")["characters"]]
    with app.state.session_factory() as session:
        [human] = session.scalars(select(HumanImage)).all()
        assert human.consent == Consent.model_validate(CONSENT).model_dump(mode="json")
        assert (human.known_label, human.source) == ("joy", "test photos")
        photo = session.get(Image, human.image_id)
        assert (photo.media_type, photo.width, photo.height) == ("image/jpeg", 640, 480)
        assert ARTIST in PILImage.open(photos / "face.jpg").getexif()
        assert not PILImage.open(io.BytesIO(photo.data)).getexif()  # the metadata stayed on this machine
        stimuli = session.scalars(select(Stimulus).where(Stimulus.study_id == study_id)).all()
        assert sorted((s.character, s.method) for s in stimuli) == sorted(
            (character, method) for character in characters for method in METHODS)
        renders = {}
        for stimulus in stimuli:
            assert stimulus.human_image_id == human.id
            assert stimulus.rig == transfer_rigs[stimulus.method][stimulus.character]
            render = session.get(Image, stimulus.render_image_id)
            assert render.data.startswith(PNG_SIGNATURE) and render.media_type == "image/png"
            renders[stimulus.character, stimulus.method] = PILImage.open(io.BytesIO(render.data))
            assert renders[stimulus.character, stimulus.method].size == (RENDER_SIZE, RENDER_SIZE)
    # Each render shows its own rig: the two methods' rigs differ, and so do their pictures.
    for character in characters:
        exprgen, geometric = (renders[character, method].tobytes() for method in METHODS)
        assert exprgen != geometric


def test_wrong_token_or_study_is_refused_before_any_work_and_stores_nothing(server, photos, exprgen_command):
    url, app, study_id = server
    common = ("--consent-file", photos / "consent.json", photos / "face.jpg")
    wrong = add_stimuli(exprgen_command, "--study", study_id, "--server", url, *common,
                        env=clean_env(EXPRGEN_ADMIN_TOKEN="not-the-admin-token-at-all"))
    assert wrong.returncode == 2
    assert "refused (401): Admin token missing or wrong" in wrong.stderr
    assert "--token-file or EXPRGEN_ADMIN_TOKEN" in wrong.stderr

    missing = add_stimuli(exprgen_command, "--study", study_id + 1, "--server", url,
                          "--token-file", photos / "admin.token", *common)
    assert missing.returncode == 2
    assert f"refused (404): No study {study_id + 1}." in missing.stderr

    assert (stored(app, HumanImage), stored(app, Image), stored(app, Stimulus)) == (0, 0, 0)


def test_a_photo_the_server_refuses_is_skipped_with_its_message(photos, tmp_path, free_port, exprgen_command):
    settings = make_settings(f"sqlite:///{tmp_path / 'studies.sqlite3'}", tmp_path, upload_max_bytes=4000)
    with study_server(settings, free_port) as (url, app):
        study_id = httpx.post(f"{url}/api/studies", json=study_body(), headers=ADMIN).json()["id"]
        result = add_stimuli(exprgen_command, "--study", study_id, "--server", url, "--token-file",
                             photos / "admin.token", "--consent-file", photos / "consent.json", "--size", RENDER_SIZE,
                             photos / "face.jpg")
        assert result.returncode == 1
        assert (f"{photos / 'face.jpg'}: POST /api/studies/{study_id}/stimuli refused (422): human_image: the file "
                "is larger than the limit of 4000 bytes; skipped") in result.stderr
        assert (stored(app, HumanImage), stored(app, Image), stored(app, Stimulus)) == (0, 0, 0)


def test_a_server_without_admin_api_is_a_clear_error(photos, tmp_path, free_port, exprgen_command):
    settings = make_settings(f"sqlite:///{tmp_path / 'studies.sqlite3'}", tmp_path, admin_token="")
    with study_server(settings, free_port) as (url, _app):
        result = add_stimuli(exprgen_command, "--study", 1, "--server", url, "--token-file", photos / "admin.token",
                             "--consent-file", photos / "consent.json", photos / "face.jpg")
    assert result.returncode == 2
    assert "refused (403): The admin API is disabled: set EXPRGEN_ADMIN_TOKEN on the server." in result.stderr


def test_unreachable_server_and_missing_token_are_clear_errors(photos, free_port, exprgen_command):
    common = ("--study", 1, "--consent-file", photos / "consent.json", photos / "face.jpg")
    unreachable = add_stimuli(exprgen_command, "--server", f"http://127.0.0.1:{free_port}",
                              "--token-file", photos / "admin.token", *common)
    assert unreachable.returncode == 2
    assert f"cannot reach the study server at http://127.0.0.1:{free_port}" in unreachable.stderr

    no_token = add_stimuli(exprgen_command, "--server", f"http://127.0.0.1:{free_port}", *common)
    assert no_token.returncode == 2
    assert "no admin token (EXPRGEN_ADMIN_TOKEN is not set)" in no_token.stderr


def test_bad_consent_file_is_refused_naming_the_field(photos, tmp_path, free_port, exprgen_command):
    consent = tmp_path / "consent.json"
    consent.write_text(json.dumps({key: value for key, value in CONSENT.items() if key != "document"}))
    result = add_stimuli(exprgen_command, "--study", 1, "--server", f"http://127.0.0.1:{free_port}",
                         "--token-file", photos / "admin.token", "--consent-file", consent, photos / "face.jpg")
    assert result.returncode == 2
    assert f"{consent} is not a consent record (document: Field required)" in result.stderr


# ---- db upgrade

def test_db_upgrade_creates_the_schema_then_says_it_is_current(tmp_path, exprgen_command):
    database = tmp_path / "empty.sqlite3"
    database.touch()
    url = f"sqlite:///{database}"

    def upgrade():
        return subprocess.run([*exprgen_command, "db", "upgrade"], capture_output=True, text=True, timeout=120,
                              env=clean_env(DATABASE_URL=url))

    first = upgrade()
    assert first.returncode == 0, first.stderr
    head = newest_revision()
    assert first.stdout.splitlines() == [f"{url}: at revision none (no tables yet)",
                                         f"{url}: upgraded to revision {head}"]
    engine = create_db_engine(url)
    try:
        assert {"studies", "images", "human_images", "stimuli", "raters", "responses"} <= set(
            inspect(engine).get_table_names())
    finally:
        engine.dispose()

    second = upgrade()
    assert second.returncode == 0, second.stderr
    assert second.stdout.splitlines() == [f"{url}: already at the newest revision, {head}"]


def test_db_upgrade_names_an_unreachable_database(exprgen_command, free_port):
    result = subprocess.run([*exprgen_command, "db", "upgrade"], capture_output=True, text=True, timeout=120,
                            env=clean_env(DATABASE_URL=f"postgresql://exprgen@127.0.0.1:{free_port}/studies"))
    assert result.returncode == 2
    assert f"cannot upgrade postgresql://exprgen@127.0.0.1:{free_port}/studies" in result.stderr
    assert "check DATABASE_URL" in result.stderr


def test_add_stimuli_again_with_the_same_photo_says_it_is_in_the_study(photos, tmp_path, free_port,
                                                                         exprgen_command):
    # SQLite only: each run renders every character, which dominates (the upload path is the same on both).
    settings = make_settings(f"sqlite:///{tmp_path / 'studies.sqlite3'}", tmp_path)
    with study_server(settings, free_port) as (url, app):
        study_id = httpx.post(f"{url}/api/studies", json=study_body(), headers=ADMIN).json()["id"]
        args = ("--study", study_id, "--server", url, "--token-file", photos / "admin.token", "--consent-file",
                photos / "consent.json", "--size", 64, photos / "face.jpg")
        first = add_stimuli(exprgen_command, *args)
        assert first.returncode == 0, first.stderr
        with app.state.session_factory() as session:
            [human_id] = session.scalars(select(HumanImage.id)).all()
            stored = session.scalars(select(Stimulus.id)).all()
        again = add_stimuli(exprgen_command, *args)
        assert again.returncode == 0, again.stderr
        assert f"in study {study_id} already, as human image {human_id}" in again.stdout
        with app.state.session_factory() as session:
            assert session.scalars(select(Stimulus.id)).all() == stored
            assert session.scalars(select(HumanImage.id)).all() == [human_id]
