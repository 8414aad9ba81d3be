"""The server: static serving (headers, caching, content types, 404s, traversal), health, settings, `exprgen serve`."""

import fcntl
import gc
import hashlib
import http.client
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import anyio
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import event, text

from exprgen_server.config import Settings
from exprgen_server.db import WRITE, create_db_engine
from exprgen_server.main import create_app
from study_client import ADMIN_TOKEN, study_body
from thin_install import thin_python

SECRET = "top secret, outside every served folder"
IMMUTABLE = "public, max-age=31536000, immutable"
INDEX = "<!doctype html><title>ExprGen</title>"


@pytest.fixture
def site(tmp_path: Path) -> SimpleNamespace:
    """A fake web/dist and models/ in tmp_path, with a secret beside them and symlinks pointing out."""
    (tmp_path / "secret.txt").write_text(SECRET)
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "secret.txt").write_text(SECRET)

    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text(INDEX)
    (dist / "render.html").write_text("<!doctype html><title>render</title>")
    (dist / "favicon.svg").write_text("<svg xmlns='http://www.w3.org/2000/svg'/>")
    (dist / "assets" / "app-abc123.js").write_text("export const app = 1;\n")
    (dist / "assets" / "worker-def456.mjs").write_text("export const worker = 1;\n")
    (dist / "assets" / "ort-wasm-simd-threaded-0a1b2c.wasm").write_bytes(b"\0asm\x01\0\0\0")
    (dist / "assets" / "style-9f8e7d.css").write_text("body{}")
    (dist / "embed").mkdir()
    (dist / "embed" / "exprgen-character.js").write_text("customElements.define('exprgen-character', class {});\n")
    (dist / ".stamp").write_text("hidden")
    (dist / "escape.html").symlink_to(tmp_path / "secret.txt")

    models = tmp_path / "models"
    (models / "characters").mkdir(parents=True)
    (models / "manifest.json").write_text('{"classes": []}')
    (models / "characters" / "mira.glb").write_bytes(b"glTF\x02\0\0\0" + bytes(range(256)) * 8)
    (models / "net.onnx").write_bytes(b"\x08\x07onnx")
    (models / "avatars").mkdir()
    (models / "avatars" / "mira.vrm").write_bytes(b"glTF\x02\0\0\0" + bytes(range(64)))
    (models / ".hidden.json").write_text("{}")
    (models / "escape.txt").symlink_to(tmp_path / "secret.txt")
    (models / "escape-dir").symlink_to(tmp_path / "outside", target_is_directory=True)
    (models / "alias.glb").symlink_to(models / "characters" / "mira.glb")

    settings = Settings(
        host="127.0.0.1",
        port=0,
        models_dir=models,
        web_dist_dir=dist,
        database_url=f"sqlite:///{tmp_path / 'var' / 'test.sqlite3'}",
        environment="development",
    )
    return SimpleNamespace(root=tmp_path, dist=dist, models=models, settings=settings)


@pytest.fixture
def client(site) -> TestClient:
    with TestClient(create_app(site.settings)) as test_client:
        yield test_client


def raw_request(app, path: str, method: str = "GET", headers: dict[str, str] | None = None):
    """Send `path` to the ASGI app exactly as given (HTTP clients normalise `..` away before sending)."""
    messages = []

    async def receive():
        return {"type": "http.request", "body": b"", "more_body": False}

    async def send(message):
        messages.append(message)

    scope = {
        "type": "http",
        "asgi": {"version": "3.0", "spec_version": "2.4"},
        "http_version": "1.1",
        "method": method,
        "scheme": "http",
        "path": path,
        "raw_path": path.encode("utf-8", "surrogateescape"),
        "root_path": "",
        "query_string": b"",
        "headers": [(k.lower().encode(), v.encode()) for k, v in (headers or {}).items()],
        "client": ("127.0.0.1", 50000),
        "server": ("testserver", 80),
    }
    anyio.run(app, scope, receive, send)
    start = messages[0]
    body = b"".join(m.get("body", b"") for m in messages[1:] if m["type"] == "http.response.body")
    for m in messages[1:]:
        if m["type"] == "http.response.pathsend":
            body += Path(m["path"]).read_bytes()
    return start["status"], {k.decode(): v.decode() for k, v in start["headers"]}, body


# ---- the web app

def test_index_is_html_revalidated_and_cross_origin_isolated(client):
    response = client.get("/")
    assert response.status_code == 200
    assert response.text == INDEX
    assert response.headers["content-type"] == "text/html; charset=utf-8"
    assert response.headers["cache-control"] == "no-cache"
    assert response.headers["cross-origin-opener-policy"] == "same-origin"
    assert response.headers["cross-origin-embedder-policy"] == "require-corp"
    etag = response.headers["etag"]
    assert etag.startswith('"') and etag.endswith('"') and not etag.startswith("W/")
    assert "last-modified" in response.headers


def test_other_pages_by_name_and_without_extension(client):
    for path in ("/render.html", "/render"):
        response = client.get(path)
        assert response.status_code == 200
        assert "<title>render</title>" in response.text
        assert response.headers["content-type"] == "text/html; charset=utf-8"
        assert response.headers["cross-origin-embedder-policy"] == "require-corp"
    assert client.get("/index.html").text == INDEX


def test_hashed_assets_are_immutable_and_isolated(client):
    response = client.get("/assets/app-abc123.js")
    assert response.status_code == 200
    assert response.headers["cache-control"] == IMMUTABLE
    assert response.headers["cross-origin-opener-policy"] == "same-origin"
    assert response.headers["cross-origin-embedder-policy"] == "require-corp"
    assert "etag" in response.headers


def test_unhashed_files_outside_assets_are_revalidated(client):
    response = client.get("/favicon.svg")
    assert response.status_code == 200
    assert response.headers["cache-control"] == "no-cache"
    assert response.headers["content-type"] == "image/svg+xml"


@pytest.mark.parametrize(
    ("path", "content_type"),
    [
        ("/assets/app-abc123.js", "text/javascript; charset=utf-8"),
        ("/assets/worker-def456.mjs", "text/javascript; charset=utf-8"),
        ("/assets/ort-wasm-simd-threaded-0a1b2c.wasm", "application/wasm"),
        ("/assets/style-9f8e7d.css", "text/css; charset=utf-8"),
        ("/models/characters/mira.glb", "model/gltf-binary"),
        ("/models/avatars/mira.vrm", "model/gltf-binary"),
        ("/models/net.onnx", "application/octet-stream"),
        ("/models/manifest.json", "application/json"),
    ],
)
def test_content_types(client, path, content_type):
    response = client.get(path)
    assert response.status_code == 200
    assert response.headers["content-type"] == content_type
    assert response.headers["x-content-type-options"] == "nosniff"


# ---- models/

def test_models_are_revalidated_and_loadable_from_other_origins(client, site):
    response = client.get("/models/characters/mira.glb", headers={"Origin": "https://widget.example"})
    assert response.status_code == 200
    assert response.content == (site.models / "characters" / "mira.glb").read_bytes()
    assert response.headers["cache-control"] == "no-cache"
    assert response.headers["access-control-allow-origin"] == "*"
    assert response.headers["cross-origin-resource-policy"] == "cross-origin"
    assert "etag" in response.headers["access-control-expose-headers"].lower()
    assert "cross-origin-embedder-policy" not in response.headers


def test_models_preflight(client):
    response = client.options(
        "/models/characters/mira.glb",
        headers={
            "Origin": "https://widget.example",
            "Access-Control-Request-Method": "GET",
            "Access-Control-Request-Headers": "range, if-none-match",
        },
    )
    assert response.status_code == 204
    assert response.content == b""
    assert response.headers["access-control-allow-origin"] == "*"
    assert "GET" in response.headers["access-control-allow-methods"]
    assert "HEAD" in response.headers["access-control-allow-methods"]
    assert response.headers["access-control-allow-headers"] == "range, if-none-match"
    assert int(response.headers["access-control-max-age"]) > 0


# ---- embed/

def test_the_widget_is_loadable_from_other_origins_and_revalidated(client, site):
    response = client.get("/embed/exprgen-character.js", headers={"Origin": "https://blog.example"})
    assert response.status_code == 200
    assert response.content == (site.dist / "embed" / "exprgen-character.js").read_bytes()
    assert response.headers["content-type"] == "text/javascript; charset=utf-8"
    # A stable URL other pages link to: revalidated, never cached as immutable.
    assert response.headers["cache-control"] == "no-cache"
    assert response.headers["access-control-allow-origin"] == "*"
    assert response.headers["cross-origin-resource-policy"] == "cross-origin"
    assert "cross-origin-embedder-policy" not in response.headers


def test_the_app_pages_stay_same_origin(client):
    response = client.get("/", headers={"Origin": "https://blog.example"})
    assert "access-control-allow-origin" not in response.headers
    assert response.headers["cross-origin-opener-policy"] == "same-origin"


def test_pages_say_what_they_may_load_and_that_only_they_may_frame_themselves(client):
    response = client.get("/")
    policy = dict(part.strip().split(" ", 1) for part in response.headers["content-security-policy"].split(";"))
    assert policy["script-src"] == "'self' 'wasm-unsafe-eval'"  # onnxruntime-web compiles its WebAssembly
    assert policy["frame-ancestors"] == "'self'" and policy["object-src"] == "'none'"
    assert policy["default-src"] == "'self'"
    assert response.headers["x-frame-options"] == "SAMEORIGIN"
    assert response.headers["referrer-policy"] == "same-origin"
    assert response.headers["x-content-type-options"] == "nosniff"


def test_the_widget_and_models_may_be_used_by_other_sites_pages(client):
    for path in ("/embed/exprgen-character.js", "/models/manifest.json"):
        response = client.get(path)
        assert response.status_code == 200, path
        assert "x-frame-options" not in response.headers and "content-security-policy" not in response.headers
        assert response.headers["x-content-type-options"] == "nosniff"


def test_api_replies_are_never_stored_by_a_cache(client):
    for response in (client.get("/api/health"), client.post("/api/answers", json={}),
                     client.post("/api/studies/1/sessions", content=b"x" * 70000)):
        assert response.headers["cache-control"] == "no-store", (response.status_code, response.text[:100])
        assert response.headers["x-content-type-options"] == "nosniff"


def test_models_404_still_carries_cors(client):
    response = client.get("/models/characters/nobody.glb")
    assert response.status_code == 404
    assert response.json() == {"detail": "Not Found"}
    assert response.headers["access-control-allow-origin"] == "*"


def test_symlink_inside_the_folder_is_served(client, site):
    response = client.get("/models/alias.glb")
    assert response.status_code == 200
    assert response.content == (site.models / "characters" / "mira.glb").read_bytes()
    assert response.headers["content-type"] == "model/gltf-binary"


# ---- ETag, 304, HEAD

@pytest.mark.parametrize("path", ["/", "/assets/app-abc123.js", "/models/characters/mira.glb"])
def test_etag_revalidation(client, path):
    first = client.get(path)
    etag = first.headers["etag"]
    for if_none_match in (etag, f"W/{etag}", f'"other", {etag}', "*"):
        again = client.get(path, headers={"If-None-Match": if_none_match})
        assert again.status_code == 304, if_none_match
        assert again.content == b""
        assert again.headers["etag"] == etag
        assert again.headers["cache-control"] == first.headers["cache-control"]
    assert client.get(path, headers={"If-None-Match": '"stale"'}).status_code == 200


def test_etag_is_the_content(site):
    # Two servers (or a restart) agree; a change of content changes the tag.
    one = TestClient(create_app(site.settings)).get("/models/net.onnx").headers["etag"]
    two = TestClient(create_app(site.settings)).get("/models/net.onnx").headers["etag"]
    assert one == two == f'"{hashlib.sha256((site.models / "net.onnx").read_bytes()).hexdigest()[:32]}"'
    (site.models / "net.onnx").write_bytes(b"changed")
    os.utime(site.models / "net.onnx", ns=(1, 1))
    three = TestClient(create_app(site.settings)).get("/models/net.onnx").headers["etag"]
    assert three != one


def test_if_modified_since(client):
    last_modified = client.get("/models/manifest.json").headers["last-modified"]
    assert client.get("/models/manifest.json", headers={"If-Modified-Since": last_modified}).status_code == 304
    old = "Mon, 01 Jan 2001 00:00:00 GMT"
    assert client.get("/models/manifest.json", headers={"If-Modified-Since": old}).status_code == 200


@pytest.mark.parametrize("path", ["/", "/assets/app-abc123.js", "/models/characters/mira.glb"])
def test_head(client, path):
    get = client.get(path)
    head = client.head(path)
    assert head.status_code == 200
    assert head.content == b""
    assert head.headers["content-length"] == str(len(get.content))
    for name in ("etag", "content-type", "cache-control"):
        assert head.headers[name] == get.headers[name]


# ---- 404s and methods

@pytest.mark.parametrize(
    "path",
    [
        "/nope",
        "/nope.html",
        "/assets/app-zzz999.js",
        "/assets/",
        "/assets",
        "/models",
        "/models/",
        "/models/characters",
        "/models/characters/",
        "/models/nope.onnx",
        "/.stamp",
        "/models/.hidden.json",
        "/pyproject.toml",
    ],
)
def test_unknown_paths_are_404(client, path):
    response = client.get(path)
    assert response.status_code == 404
    assert response.json() == {"detail": "Not Found"}


def test_the_api_answers_for_its_paths_that_no_endpoint_takes(client):
    # Not the static files' answer (which was a 503 while the app was not built): the API's own.
    missing = client.get("/api/nope")
    assert missing.status_code == 404 and "/api/openapi.json" in missing.json()["detail"]
    for method in ("OPTIONS", "TRACE", "PUT", "DELETE"):
        wrong = client.request(method, "/api/studies/3")
        assert wrong.status_code == 405, method
        assert wrong.headers["allow"] == "GET, HEAD, PATCH" and wrong.headers["cache-control"] == "no-store"
    assert client.request("QUERY", "/api/health").headers["allow"] == "GET, HEAD"


def test_other_methods(client):
    assert client.post("/index.html").status_code == 405
    assert client.post("/models/net.onnx").status_code == 405
    assert client.post("/nope").status_code == 404
    assert client.delete("/models/nope").status_code == 404


# ---- path traversal

TRAVERSALS = [
    "/models/../secret.txt",
    "/models/../../secret.txt",
    "/models/characters/../../secret.txt",
    "/models/characters/../mira.glb",
    "/models/./manifest.json",
    "/models/..",
    "/models/../",
    "/../secret.txt",
    "/assets/../../secret.txt",
    "/models/..\\secret.txt",
    "/models\\..\\secret.txt",
    "/models/characters\\..\\..\\secret.txt",
    "/models//etc/passwd",
    "/models///etc/passwd",
    "//etc/passwd",
    "/models/" + str(Path(__file__).resolve()),
    "/models/escape.txt",
    "/models/escape-dir/secret.txt",
    "/escape.html",
    "/escape",
    "/models/manifest.json\x00.png",
    "/models/\x00",
    "/\x00index.html",
]


@pytest.mark.parametrize("path", TRAVERSALS)
@pytest.mark.parametrize("method", ["GET", "HEAD"])
def test_traversal_raw(site, path, method):
    status, headers, body = raw_request(create_app(site.settings), path, method)
    assert status == 404, (path, status)
    assert SECRET.encode() not in body
    assert b"[project]" not in body and b"root:" not in body


ENCODED_TRAVERSALS = [
    "/models/%2e%2e/secret.txt",
    "/models/%2e%2e%2fsecret.txt",
    "/models/%2E%2E%2Fsecret.txt",
    "/models/..%2fsecret.txt",
    "/models/%2e%2e%2f%2e%2e%2fpyproject.toml",
    "/models/%2e%2e%5csecret.txt",
    "/models/..%5csecret.txt",
    "/models/%5c..%5csecret.txt",
    "/models/%2fetc%2fpasswd",
    "/models/%252e%252e%252fsecret.txt",
    "/models/manifest.json%00",
    "/models/%00",
    "/%2e%2e/secret.txt",
    "/assets/%2e%2e/%2e%2e/secret.txt",
    "/models/%2e/manifest.json",
    "/models/%2ehidden.json",
]


@pytest.mark.parametrize("path", ENCODED_TRAVERSALS)
def test_traversal_encoded(client, path):
    response = client.get(path)
    assert response.status_code == 404, path
    assert SECRET not in response.text


# ---- web/dist missing

def test_missing_dist_answers_503_but_models_and_health_work(site, tmp_path):
    settings = site.settings.model_copy(update={"web_dist_dir": tmp_path / "not-built"})
    with TestClient(create_app(settings)) as client:
        for path in ("/", "/render.html", "/assets/app-abc123.js"):
            response = client.get(path)
            assert response.status_code == 503
            assert "npm start" in response.json()["detail"]
        assert client.get("/models/manifest.json").status_code == 200
        assert client.get("/api/health").json() == {"status": "ok", "database": "ok"}
        assert client.get("/%2e%2e/secret.txt").status_code == 404


# ---- health and the database

def test_health(client, site):
    response = client.get("/api/health")
    assert response.status_code == 200
    assert response.json() == {"status": "ok", "database": "ok"}
    assert (site.root / "var" / "test.sqlite3").exists()


def test_health_without_database(site, tmp_path):
    # A folder where the SQLite file should be: the database cannot be opened.
    (tmp_path / "db-is-a-folder").mkdir()
    settings = site.settings.model_copy(update={"database_url": f"sqlite:///{tmp_path / 'db-is-a-folder'}"})
    with TestClient(create_app(settings)) as client:
        response = client.get("/api/health")
    assert response.status_code == 503
    body = response.json()
    assert body["status"] == "error" and body["database"] == "unreachable"
    assert "DATABASE_URL" in body["detail"]


def test_sqlite_gets_wal_and_foreign_keys(tmp_path):
    engine = create_db_engine(f"sqlite:///{tmp_path / 'new' / 'folder' / 'db.sqlite3'}")
    with engine.connect() as connection:
        assert connection.execute(text("PRAGMA journal_mode")).scalar_one() == "wal"
        assert connection.execute(text("PRAGMA foreign_keys")).scalar_one() == 1
        assert connection.execute(text("PRAGMA synchronous")).scalar_one() == 2  # FULL: every commit synced
    engine.dispose()
    assert (tmp_path / "new" / "folder" / "db.sqlite3").exists()


@pytest.mark.parametrize("setting, level", [("normal", 1), ("full", 2)])
def test_sqlite_synchronous_setting(tmp_path, setting, level):
    engine = create_db_engine(f"sqlite:///{tmp_path / 'db.sqlite3'}", sqlite_synchronous=setting)
    with engine.connect() as connection:
        assert connection.execute(text("PRAGMA synchronous")).scalar_one() == level
    engine.dispose()
    with pytest.raises(ValueError, match="'normal' or 'full'"):
        create_db_engine(f"sqlite:///{tmp_path / 'db.sqlite3'}", sqlite_synchronous="off")


def test_sqlite_writers_never_meet_sqlites_own_lock(tmp_path):
    """A writer is let in only once the one before it has committed: with SQLite's busy wait off, so that
    meeting its lock is an error at once rather than a sleep of 1 to 100 ms, eight threads writing at once
    never meet it and lose nothing."""
    engine = create_db_engine(f"sqlite:///{tmp_path / 'db.sqlite3'}")
    event.listen(engine, "connect", lambda dbapi_connection, _record: dbapi_connection.execute("PRAGMA busy_timeout=0"))
    with engine.begin() as connection:
        connection.execute(text("CREATE TABLE counter (n INTEGER)"))
        connection.execute(text("INSERT INTO counter VALUES (0)"))
    errors = []

    def write(times: int) -> None:
        try:
            for _ in range(times):
                with engine.connect().execution_options(**{WRITE: True}) as connection, connection.begin():
                    connection.execute(text("UPDATE counter SET n = n + 1"))
        except Exception as error:  # noqa: BLE001 - reported below
            errors.append(error)

    threads = [threading.Thread(target=write, args=(50,)) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert errors == []
    with engine.connect() as connection:
        assert connection.execute(text("SELECT n FROM counter")).scalar_one() == 400
    engine.dispose()


def test_an_invalidated_sqlite_writer_gives_the_write_slot_back(tmp_path):
    engine = create_db_engine(f"sqlite:///{tmp_path / 'db.sqlite3'}")
    with engine.begin() as connection:
        connection.execute(text("CREATE TABLE counter (n INTEGER)"))
        connection.execute(text("INSERT INTO counter VALUES (0)"))
    with engine.connect().execution_options(**{WRITE: True}) as broken:
        broken.begin()
        broken.execute(text("UPDATE counter SET n = 1"))
        broken.invalidate()  # as after an error that loses the connection: no COMMIT or ROLLBACK is sent
    started = time.monotonic()
    with engine.connect().execution_options(**{WRITE: True}) as connection, connection.begin():
        connection.execute(text("UPDATE counter SET n = n + 1"))
    assert time.monotonic() - started < 2  # not the write slot's 5 s timeout
    with engine.connect() as connection:
        assert connection.execute(text("SELECT n FROM counter")).scalar_one() == 1  # the lost write is not kept
    engine.dispose()


def test_sqlite_writers_of_other_processes_queue_on_the_lock_file(tmp_path):
    """Server processes over one SQLite file take turns on the flock of `<file>-writer.lock` (not SQLite's
    sleeping busy handler): a writer waits while another process holds it and goes on when it is let go; three
    processes writing at once lose nothing."""
    database = f"sqlite:///{tmp_path / 'db.sqlite3'}"
    script = ("import sys; from sqlalchemy import text; from exprgen_server.db import create_db_engine, WRITE\n"
              "engine = create_db_engine(sys.argv[1])\n"
              "for i in range(int(sys.argv[2])):\n"
              "    with engine.connect().execution_options(**{WRITE: True}) as c, c.begin():\n"
              "        n = c.execute(text('SELECT n FROM counter')).scalar_one()\n"
              "        c.execute(text('UPDATE counter SET n = :n'), {'n': n + 1})\n")
    engine = create_db_engine(database)
    with engine.begin() as connection:
        connection.execute(text("CREATE TABLE counter (n INTEGER)"))
        connection.execute(text("INSERT INTO counter VALUES (0)"))

    def counter() -> int:
        with engine.connect() as connection:
            return connection.execute(text("SELECT n FROM counter")).scalar_one()

    with open(tmp_path / "db.sqlite3-writer.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        waiting = subprocess.Popen([sys.executable, "-c", script, database, "1"], stderr=subprocess.PIPE, text=True)
        time.sleep(3)  # ample time to start and write, were it not waiting
        assert waiting.poll() is None and counter() == 0
        fcntl.flock(lock, fcntl.LOCK_UN)
    assert waiting.wait(timeout=30) == 0, waiting.stderr.read()
    assert counter() == 1

    workers = [subprocess.Popen([sys.executable, "-c", script, database, "200"], stderr=subprocess.PIPE, text=True)
               for _ in range(3)]
    for worker in workers:
        _, stderr = worker.communicate(timeout=120)
        assert worker.returncode == 0, stderr
    assert counter() == 601
    engine.dispose()


# ---- settings

def test_settings_defaults_and_environment(monkeypatch):
    for name in ("HOST", "PORT", "DATABASE_URL", "EXPRGEN_MODELS_DIR", "EXPRGEN_WEB_DIST_DIR", "EXPRGEN_ENV",
                 "EXPRGEN_ADMIN_TOKEN"):
        monkeypatch.delenv(name, raising=False)
    defaults = Settings()
    assert (defaults.host, defaults.port, defaults.environment) == ("127.0.0.1", 8000, "development")
    assert defaults.models_dir.name == "models"
    assert defaults.web_dist_dir.parts[-2:] == ("web", "dist")
    assert defaults.database_url.startswith("sqlite:///") and defaults.database_url.endswith("var/exprgen.sqlite3")
    assert defaults.sqlite_synchronous == "full"  # an acknowledged answer survives a power cut

    monkeypatch.setenv("HOST", "0.0.0.0")
    monkeypatch.setenv("PORT", "9123")
    monkeypatch.setenv("DATABASE_URL", "sqlite:///:memory:")
    monkeypatch.setenv("EXPRGEN_ENV", "production")
    monkeypatch.setenv("EXPRGEN_ADMIN_TOKEN", "a-production-secret-of-enough-length")
    monkeypatch.setenv("ENVIRONMENT", "this is not ours")
    settings = Settings()
    assert (settings.host, settings.port, settings.database_url) == ("0.0.0.0", 9123, "sqlite:///:memory:")
    assert settings.environment == "production"


def test_worker_threads_setting_sizes_the_pool_of_sync_endpoints(site, monkeypatch):
    """The threads that run sync endpoints (Starlette's pool, anyio's default limiter) are the setting's count."""

    async def threads_of_the_pool() -> int:
        return anyio.to_thread.current_default_thread_limiter().total_tokens

    assert Settings().worker_threads == 1
    for threads in (1, 7):
        with TestClient(create_app(site.settings.model_copy(update={"worker_threads": threads}))) as client:
            assert client.portal.call(threads_of_the_pool) == threads
            assert client.get("/api/health").status_code == 200
    monkeypatch.setenv("EXPRGEN_WORKER_THREADS", "0")
    with pytest.raises(ValueError, match="EXPRGEN_WORKER_THREADS"):
        Settings()


def test_a_server_process_freezes_its_startup_objects_out_of_full_collections(site):
    """`exprgen serve` builds the app with freeze_after_start: after its startup, the collector's full passes
    leave the startup's objects alone. Other apps (the tests' own) freeze nothing."""
    gc.collect()
    assert gc.get_freeze_count() == 0
    with TestClient(create_app(site.settings)) as client:
        assert client.get("/api/health").status_code == 200
        assert gc.get_freeze_count() == 0
    try:
        with TestClient(create_app(site.settings, freeze_after_start=True)) as client:
            frozen = gc.get_freeze_count()
            assert frozen > 10_000  # the modules, the app, its routes: far more than a handful
            assert client.get("/api/health").status_code == 200
    finally:
        gc.unfreeze()  # this test process goes on: let those objects be collected again


def test_production_hides_api_docs(site):
    development = TestClient(create_app(site.settings))
    production = TestClient(create_app(site.settings.model_copy(update={"environment": "production"})))
    assert development.get("/api/openapi.json").status_code == 200
    assert production.get("/api/openapi.json").status_code == 404


# ---- the real `exprgen serve`

def child_processes(pid: int) -> list[int]:
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rpartition(")")[2].split()
        except OSError:  # it ended meanwhile
            continue
        if int(fields[1]) == pid:
            children.append(int(stat.parent.name))
    return children


# The server's own commands and nothing else, for the thin install without the training package.
SERVER_COMMANDS = """
import argparse, sys
from exprgen_server.cli import add_commands
parser = argparse.ArgumentParser(prog="exprgen")
add_commands(parser.add_subparsers(dest="command", required=True))
arguments = parser.parse_args(sys.argv[1:])
sys.exit(arguments.run(arguments))
"""


@pytest.mark.parametrize("install, workers", [("full", 1), ("full", 2), ("thin", 1)])
def test_exprgen_serve(site, free_port, exprgen_command, install, workers):
    """`thin`: only what requirements-serve.lock installs can be imported, and no training code."""
    env = {
        **os.environ,
        "HOST": "127.0.0.2",  # --host wins over HOST
        "PORT": "1",  # --port wins over PORT
        "EXPRGEN_MODELS_DIR": str(site.models),
        "EXPRGEN_WEB_DIST_DIR": str(site.dist),
        "DATABASE_URL": f"sqlite:///{site.root / 'serve' / 'db.sqlite3'}",
        "EXPRGEN_ADMIN_TOKEN": ADMIN_TOKEN,
        "EXPRGEN_SESSION_STARTS_PER_IP_PER_MINUTE": "2",
        "EXPRGEN_UNKNOWN_TOKENS_PER_IP_PER_MINUTE": "2",
    }
    env.pop("EXPRGEN_TRUSTED_PROXIES", None)
    exprgen = exprgen_command if install == "full" else thin_python(SERVER_COMMANDS, without_training=True)
    command = [*exprgen, "serve", "--host", "127.0.0.1", "--port", str(free_port), "--workers", str(workers)]
    server = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        def get(path, headers=None):
            connection = http.client.HTTPConnection("127.0.0.1", free_port, timeout=5)
            try:
                connection.request("GET", path, headers=headers or {})  # sent as written, `..` included
                response = connection.getresponse()
                return response.status, dict(response.getheaders()), response.read()
            finally:
                connection.close()

        def post(path, body, headers):
            connection = http.client.HTTPConnection("127.0.0.1", free_port, timeout=5)
            try:
                connection.request("POST", path, body=json.dumps(body),
                                   headers={"Content-Type": "application/json", **headers})
                response = connection.getresponse()
                return response.status, dict(response.getheaders()), response.read()
            finally:
                connection.close()

        deadline = time.monotonic() + 30
        while True:
            assert server.poll() is None, f"exprgen serve exited:\n{server.stdout.read()}"
            try:
                status, _, body = get("/api/health")
                break
            except OSError:
                assert time.monotonic() < deadline, "exprgen serve did not answer within 30 s"
                time.sleep(0.1)
        assert status == 200
        assert body == b'{"status":"ok","database":"ok"}'
        if workers > 1:  # uvicorn's supervisor and its worker processes (and multiprocessing's helper)
            assert len(child_processes(server.pid)) >= workers

        status, headers, body = get("/models/characters/mira.glb")
        assert status == 200
        assert body == (site.models / "characters" / "mira.glb").read_bytes()
        assert headers["content-type"] == "model/gltf-binary"
        assert headers["access-control-allow-origin"] == "*"
        status, headers, _ = get("/models/characters/mira.glb", {"If-None-Match": headers["etag"]})
        assert status == 304

        status, headers, body = get("/")
        assert (status, body) == (200, INDEX.encode())
        assert headers["cross-origin-embedder-policy"] == "require-corp"

        for path in ("/models/../secret.txt", "/models/%2e%2e%2fsecret.txt", "/models/..%5csecret.txt",
                     "/models/escape.txt", "/../../pyproject.toml"):
            status, _, body = get(path)
            assert status in (400, 404), path
            assert SECRET.encode() not in body

        # X-Forwarded-For is nobody's to set without EXPRGEN_TRUSTED_PROXIES: new sessions count against the
        # connection's address whatever the header says, two a minute here, whichever worker takes them (the
        # count is the database's).
        status, _, body = post("/api/studies", study_body(), {"Authorization": f"Bearer {ADMIN_TOKEN}"})
        assert status == 201, body
        study = json.loads(body)["id"]
        statuses = [post(f"/api/studies/{study}/sessions", {"consent": True, "participant": f"p{index}"},
                         {"X-Forwarded-For": f"203.0.113.{index}"})[0] for index in range(2 * workers + 1)]
        assert statuses == [201, 201] + [429] * (2 * workers - 1), statuses
        # Nor can a flood of bad tokens pick a new address per request: two unknown tokens a minute here, then
        # every rater request from the connection's address is refused, at every worker (by the database, then
        # by each worker's memory of it, before the app) with the same reply.
        replies = [post("/api/tasks/next", {}, {"X-Forwarded-For": f"198.51.100.{index}", "X-Rater-Token": "bad"})
                   for index in range(4 * workers + 2)]
        assert [status for status, _, _ in replies] == [401, 401] + [429] * (4 * workers), replies
        assert len({(body, headers["content-type"]) for status, headers, body in replies if status == 429}) == 1
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()


def start_serve(command: list[str], env: dict, port: int) -> subprocess.Popen:
    """`command` (an `exprgen serve`) started, once it answers /api/health on `port`."""
    server = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 30
    while True:
        assert server.poll() is None, f"exprgen serve exited:\n{server.stdout.read()}"
        try:
            connection = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
            connection.request("GET", "/api/health")
            if connection.getresponse().status == 200:
                return server
        except OSError:
            pass
        finally:
            connection.close()
        assert time.monotonic() < deadline, "exprgen serve did not answer within 30 s"
        time.sleep(0.1)


def test_workers_end_with_a_killed_supervisor_and_the_server_restarts_at_once(site, free_port, exprgen_command):
    env = {**os.environ, "EXPRGEN_MODELS_DIR": str(site.models), "EXPRGEN_WEB_DIST_DIR": str(site.dist),
           "DATABASE_URL": f"sqlite:///{site.root / 'serve' / 'db.sqlite3'}"}
    command = [*exprgen_command, "serve", "--host", "127.0.0.1", "--port", str(free_port), "--workers", "2"]
    server = start_serve(command, env, free_port)
    commands = {pid: Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
                for pid in child_processes(server.pid)}
    workers = [pid for pid, line in commands.items()
               if "multiprocessing.spawn" in line and "resource_tracker" not in line]
    assert len(workers) == 2, workers

    def running(pid: int) -> bool:
        try:
            return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0] != "Z"
        except OSError:
            return False

    try:
        server.kill()  # SIGKILL: the supervisor cannot stop its workers itself
        server.wait()
        deadline = time.monotonic() + 15
        while any(map(running, workers)):
            assert time.monotonic() < deadline, "the workers outlived their supervisor by 15 s"
            time.sleep(0.1)
        again = start_serve(command, env, free_port)  # the port is free: no "address already in use"
        again.terminate()
        again.wait(timeout=10)
    finally:
        for pid in filter(running, workers):
            os.kill(pid, signal.SIGKILL)
