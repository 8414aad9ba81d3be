"""The static files' compressed variants: Accept-Encoding negotiation, Vary, ETags per encoding, 304, ranges, HEAD.

The variants are made as the build and the set-up make them (web/build/precompress.js, in Node), and read
back through Node's zlib, the same brotli the browsers' is compatible with.
"""

import gzip
import json
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import pytest
from fastapi.testclient import TestClient

from exprgen_server.config import Settings
from exprgen_server.encodings import choose
from exprgen_server.main import create_app

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = "export const app = 'ExprGen';\n" * 200
MANIFEST = json.dumps({"characters": [{"name": f"character {i}"} for i in range(100)]})

pytestmark = pytest.mark.skipif(shutil.which("node") is None, reason="needs Node.js (npm test installs it)")


def node(script: str, *args: str, stdin: bytes = b"") -> bytes:
    done = subprocess.run(["node", "--input-type=module", "-e", script, *args], input=stdin, capture_output=True,
                          cwd=ROOT, check=True)
    return done.stdout


def precompress(path: Path, into: Path | None, cache: Path) -> None:
    """What the build (beside the file: `into` None) or the set-up (into `into`, by content hash) writes."""
    node(
        "import { readFileSync, writeFileSync } from 'node:fs';"
        "import { compressed, contentHash } from './web/build/precompress.js';"
        "const [path, into, cache] = process.argv.slice(1); const bytes = readFileSync(path);"
        "for (const [suffix, encoded] of Object.entries(compressed(bytes, cache)))"
        "  writeFileSync(into ? `${into}/${contentHash(bytes)}${suffix}` : path + suffix, encoded);",
        str(path), str(into or ""), str(cache),
    )


def unbrotli(data: bytes) -> bytes:
    return node("import { readFileSync } from 'node:fs'; import { brotliDecompressSync } from 'node:zlib';"
                "process.stdout.write(brotliDecompressSync(readFileSync(0)));", stdin=data)


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> SimpleNamespace:
    root = tmp_path_factory.mktemp("site")
    dist, models, encoded = root / "dist", root / "models", root / "encoded"
    (dist / "assets").mkdir(parents=True)
    (models / "characters").mkdir(parents=True)
    encoded.mkdir()
    (dist / "index.html").write_text("<!doctype html><title>ExprGen</title>" + "<p>ExprGen</p>" * 100)
    (dist / "assets" / "app-abc123.js").write_text(SCRIPT)
    (dist / "assets" / "tiny-abc123.js").write_text("1")  # nothing smaller to make of it
    (models / "manifest.json").write_text(MANIFEST)
    (models / "characters" / "mira.glb").write_bytes(b"glTF\x02\0\0\0" + bytes(range(256)) * 64)
    (models / "changed.json").write_text(MANIFEST)
    for path in (dist / "index.html", dist / "assets" / "app-abc123.js", dist / "assets" / "tiny-abc123.js"):
        precompress(path, None, root / "cache")
    for path in (models / "manifest.json", models / "characters" / "mira.glb", models / "changed.json"):
        precompress(path, encoded, root / "cache")
    (models / "changed.json").write_text(MANIFEST.replace("character", "someone"))  # after its variants were made
    settings = Settings(models_dir=models, web_dist_dir=dist, models_encoded_dir=encoded,
                        database_url=f"sqlite:///{root / 'test.sqlite3'}", environment="development")
    return SimpleNamespace(dist=dist, models=models, settings=settings)


@pytest.fixture(scope="module")
def client(site) -> TestClient:
    with TestClient(create_app(site.settings)) as test_client:
        yield test_client


def fetch(client, path: str, accept_encoding: str | None, method: str = "GET", **headers: str):
    """(status, headers, the bytes as sent, never decoded); `accept_encoding` None sends no such header."""
    request = client.build_request(method, path, headers=headers)
    del request.headers["accept-encoding"]  # the client's own default
    if accept_encoding is not None:
        request.headers["accept-encoding"] = accept_encoding
    response = client.send(request, stream=True)
    body = b"".join(response.iter_raw())
    response.close()
    return response.status_code, response.headers, body


FILES = [("/", "index.html"), ("/assets/app-abc123.js", "assets/app-abc123.js"),
         ("/models/manifest.json", "manifest.json"), ("/models/characters/mira.glb", "characters/mira.glb")]


def original(site, name: str) -> bytes:
    folder = site.models if (site.models / name).is_file() else site.dist
    return (folder / name).read_bytes()


@pytest.mark.parametrize(("path", "name"), FILES)
def test_brotli_is_preferred_and_decodes_to_the_file(client, site, path, name):
    status, headers, body = fetch(client, path, "gzip, deflate, br, zstd")
    assert status == 200
    assert headers["content-encoding"] == "br"
    assert headers["vary"] == "Accept-Encoding"
    assert int(headers["content-length"]) == len(body) < len(original(site, name))
    assert unbrotli(body) == original(site, name)


@pytest.mark.parametrize(("path", "name"), FILES)
def test_gzip_when_brotli_is_not_accepted(client, site, path, name):
    for accept in ("gzip", "gzip, br;q=0", "br;q=0.5, gzip", "*;q=0.1, gzip;q=0.9"):
        status, headers, body = fetch(client, path, accept)
        assert (status, headers["content-encoding"], headers["vary"]) == (200, "gzip", "Accept-Encoding"), accept
        assert gzip.decompress(body) == original(site, name)


@pytest.mark.parametrize(("path", "name"), FILES)
def test_identity_when_nothing_is_accepted(client, site, path, name):
    for accept in (None, "", "identity", "deflate", "br;q=0, gzip;q=0", "*;q=0", "zstd"):
        status, headers, body = fetch(client, path, accept)
        assert status == 200, accept
        assert "content-encoding" not in headers, accept
        assert headers["vary"] == "Accept-Encoding", accept  # a cache must not give this to a brotli client
        assert body == original(site, name), accept


def test_a_wildcard_accepts_brotli():
    assert choose("*", ["br", "gzip"]) == "br"
    assert choose("gzip;q=1, *;q=0.5", ["br", "gzip"]) == "gzip"
    assert choose("br;q=0.001, identity", ["br", "gzip"]) == "identity"
    assert choose("br;q=abc, gzip", ["br", "gzip"]) == "gzip"
    assert choose("BR", ["br"]) == "br"


def test_each_encoding_has_its_own_etag_and_revalidates(client):
    tags = {}
    for accept, coding in (("br", "br"), ("gzip", "gzip"), ("identity", None)):
        _, headers, _ = fetch(client, "/assets/app-abc123.js", accept)
        assert headers.get("content-encoding") == coding
        tags[accept] = headers["etag"]
        status, again, body = fetch(client, "/assets/app-abc123.js", accept, **{"If-None-Match": headers["etag"]})
        assert (status, body) == (304, b"")
        assert again["etag"] == headers["etag"]
        assert again["vary"] == "Accept-Encoding"
    assert len(set(tags.values())) == 3
    # A tag of another encoding's bytes is not a match: the client gets the bytes it asked for.
    status, headers, _ = fetch(client, "/assets/app-abc123.js", "br", **{"If-None-Match": tags["gzip"]})
    assert (status, headers["content-encoding"]) == (200, "br")


def test_head_gives_the_encoded_length(client):
    _, get, body = fetch(client, "/models/manifest.json", "br")
    status, head, empty = fetch(client, "/models/manifest.json", "br", method="HEAD")
    assert (status, empty) == (200, b"")
    assert head["content-length"] == str(len(body))
    for name in ("etag", "content-encoding", "vary", "content-type", "cache-control"):
        assert head[name] == get[name]


def test_a_range_is_of_the_encoded_bytes(client):
    _, headers, whole = fetch(client, "/models/characters/mira.glb", "br")
    status, part, body = fetch(client, "/models/characters/mira.glb", "br", Range="bytes=10-19")
    assert (status, part["content-encoding"], body) == (206, "br", whole[10:20])
    assert part["content-range"] == f"bytes 10-19/{len(whole)}"
    # If-Range with another representation's tag: the whole of this one.
    _, identity, _ = fetch(client, "/models/characters/mira.glb", "identity")
    status, _, body = fetch(client, "/models/characters/mira.glb", "br", Range="bytes=10-19",
                            **{"If-Range": identity["etag"]})
    assert (status, body) == (200, whole)


def test_a_variant_is_sent_only_where_smaller(client, site):
    status, headers, body = fetch(client, "/assets/tiny-abc123.js", "br, gzip")
    assert (status, body) == (200, b"1")
    assert "content-encoding" not in headers and "vary" not in headers
    assert not list(site.dist.glob("assets/tiny-abc123.js.*"))  # and never written


def test_a_models_variant_of_older_content_is_never_sent(client, site):
    status, headers, body = fetch(client, "/models/changed.json", "br, gzip")
    assert (status, body) == (200, (site.models / "changed.json").read_bytes())
    assert "content-encoding" not in headers


def test_the_content_type_is_the_files(client):
    for accept in ("br", "gzip", "identity"):
        _, headers, _ = fetch(client, "/assets/app-abc123.js", accept)
        assert headers["content-type"] == "text/javascript; charset=utf-8"
