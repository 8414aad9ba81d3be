"""Fixtures shared by the Python tests."""

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

# NumPy's BLAS on one thread in the test processes: their matrices are small, and `npm test` runs two pytest
# processes beside training runs, where BLAS threads that spin for work only take the cores from them (a morph
# of two faces, hundreds of small solves, took twice as long beside a training run with two BLAS threads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def pytest_configure(config):
    # Starlette's TestClient still works with httpx; its nudge toward httpx2 is not ours to act on.
    config.addinivalue_line("filterwarnings", "ignore:Using `httpx` with `starlette.testclient`")


@pytest.fixture
def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="session")
def exprgen_command() -> list[str]:
    """How to run the `exprgen` command line of this environment (the console script when installed)."""
    script = Path(sys.executable).parent / "exprgen"
    if script.exists():
        return [str(script)]
    found = shutil.which("exprgen")
    return [found] if found else [sys.executable, "-m", "exprgen_core.cli"]


@pytest.fixture(scope="session")
def quick_hcnn_run(tmp_path_factory, exprgen_command) -> Path:
    """One `exprgen train hcnn --quick` run's checkpoint, shared by the HCNN's tests and the quick pipeline's."""
    out = tmp_path_factory.mktemp("hcnn-quick")
    # One thread: this runs first, while `npm test`'s other pytest process starts its own heavy tests, and two
    # torch threads beside them wait on each other (on a fresh clone: 231 s on two threads where one thread
    # alone takes 90 s and two 69 s).
    result = subprocess.run([*exprgen_command, "train", "hcnn", "--quick", "--threads", "1", "--out", str(out)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    return out / "last.pt"


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """A folder with a phone-like photo of one face (face.jpg, with EXIF), a photo without one (empty.png), a
    consent record (consent.json) and the test admin token (admin.token)."""
    from PIL import Image as PILImage

    from face_photos import faces, photo
    from study_client import ADMIN_TOKEN, ARTIST, CONSENT

    folder = tmp_path_factory.mktemp("study-photos")
    [face] = faces(1)
    metadata = PILImage.Exif()
    metadata[ARTIST] = "the phone's owner"
    photo([(face, 330, 110, 240, 0.0)]).save(folder / "face.jpg", exif=metadata.tobytes())
    photo([]).save(folder / "empty.png")
    (folder / "consent.json").write_text(json.dumps(CONSENT))
    (folder / "admin.token").write_text(ADMIN_TOKEN + "\n")
    return folder


@pytest.fixture(scope="session")
def postgres_server():
    """A throwaway PostgreSQL server (see postgres_cluster.py); yields a function that creates a fresh, empty
    database and returns its SQLAlchemy URL. Fails, never skips, when PostgreSQL is missing."""
    from postgres_cluster import PostgresUnavailable, TemporaryPostgres

    try:
        server = TemporaryPostgres()
    except PostgresUnavailable as error:
        pytest.fail(str(error))
    try:
        server.start()
    except PostgresUnavailable as error:
        server.stop()
        pytest.fail(str(error))
    try:
        yield server.new_database
    finally:
        server.stop()


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request, tmp_path) -> str:
    """An empty database: a SQLite file, then (the same test again) a PostgreSQL database."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'var' / 'studies.sqlite3'}"
    return request.getfixturevalue("postgres_server")()


@pytest.fixture
def settings(database_url, tmp_path):
    """The server's settings over `database_url`, with the test admin token (study_client.py)."""
    from study_client import make_settings

    return make_settings(database_url, tmp_path)


@pytest.fixture
def client(settings):
    """The app under FastAPI's TestClient, on SQLite and then on PostgreSQL."""
    from study_client import app_client

    with app_client(settings) as test_client:
        yield test_client


@pytest.fixture(scope="module")
def face_data():
    """The face tests' research data (face_photos.py): a failure naming what is missing, not a skip."""
    from face_photos import MissingDataError, require_data

    try:
        require_data()
    except MissingDataError as error:
        pytest.fail(str(error))


@pytest.fixture(scope="module")
def pipeline():
    """The face pipeline with dense landmarks, one per test module."""
    from exprgen.face.pipeline import FacePipeline, FacePipelineOptions

    with FacePipeline(FacePipelineOptions(landmarks=True)) as face_pipeline:
        yield face_pipeline
