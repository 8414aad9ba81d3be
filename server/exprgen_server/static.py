"""Serving a folder of files: the built web app at `/`, `models/` at `/models/`.

One ASGI app, `StaticFolder`, mounted once per folder with its own policy:
- Only files inside the folder are ever served. A path with an empty, `.`-leading (`.`, `..`, hidden) or
  backslash/NUL-containing segment is refused, and the resolved file (symlinks followed) must still lie
  inside the folder; anything else is 404.
- Strong ETags from the content (SHA-256, cached per file by inode, size and mtime); `If-None-Match` and
  `If-Modified-Since` answer 304.
- `Cache-Control`: `public, max-age=31536000, immutable` under `immutable_dirs` (vite writes
  content-hashed names into `assets/`), `no-cache` (always revalidate) for everything else.
- `headers` are sent on every answer of the folder (cross-origin isolation for the app, CORP for models);
  `cors=True` adds `Access-Control-Allow-Origin: *` and answers preflight `OPTIONS`.
- Compressed variants, chosen by `Accept-Encoding` (encodings.choose): a file's `NAME.br` / `NAME.gz` sibling
  (the build writes them into web/dist), else, with `encoded_dir`, `encoded_dir/TAG.br` / `TAG.gz` where TAG
  is the file's content hash, its ETag's (the set-up writes the models' there, outside the committed folder;
  keyed by content, an entry made for an older version of a file is never sent for the new one). A variant
  is used only where it is smaller than the file. Each is a representation of its own: its own ETag (of its
  bytes), `Content-Encoding`, and ranges in its bytes; every answer for a file that has variants says
  `Vary: Accept-Encoding`, so a shared cache keeps them apart.
"""

import hashlib
import os
import stat
from email.utils import formatdate, parsedate_to_datetime
from pathlib import Path

import anyio.to_thread
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.types import Receive, Scope, Send

from exprgen_server.encodings import IDENTITY, SUFFIXES, choose

IMMUTABLE = "public, max-age=31536000, immutable"
REVALIDATE = "no-cache"

CONTENT_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".mjs": "text/javascript; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".json": "application/json",
    ".map": "application/json",
    ".jsonl": "application/jsonl",
    ".txt": "text/plain; charset=utf-8",
    ".wasm": "application/wasm",
    ".onnx": "application/octet-stream",
    ".bin": "application/octet-stream",
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
    ".vrm": "model/gltf-binary",  # a VRM avatar is a .glb with the VRM extension
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".webp": "image/webp",
    ".svg": "image/svg+xml",
    ".ico": "image/x-icon",
    ".woff2": "font/woff2",
    ".ktx2": "image/ktx2",
}

CROSS_ORIGIN_ISOLATION = {
    "Cross-Origin-Opener-Policy": "same-origin",
    "Cross-Origin-Embedder-Policy": "require-corp",
}
CORS = {
    "Access-Control-Allow-Origin": "*",
    "Access-Control-Expose-Headers": "ETag, Content-Length, Content-Type, Last-Modified",
}
READ_METHODS = ("GET", "HEAD")


def content_type(path: Path) -> str:
    return CONTENT_TYPES.get(path.suffix.lower(), "application/octet-stream")


class StaticFolder:
    """An ASGI app that serves the files of `root` (see the module's docstring for the rules)."""

    def __init__(
        self,
        root: Path,
        *,
        headers: dict[str, str] | None = None,
        immutable_dirs: tuple[str, ...] = (),
        cors: bool = False,
        html: bool = False,
        missing_message: str | None = None,
        encoded_dir: Path | None = None,
    ) -> None:
        self.root = Path(root)
        self.encoded_dir = Path(encoded_dir) if encoded_dir is not None else None
        self.headers = {"X-Content-Type-Options": "nosniff", **(headers or {}), **(CORS if cors else {})}
        self.immutable_dirs = immutable_dirs
        self.cors = cors
        self.html = html  # `/` and `dir/` serve index.html; `/name` serves name.html
        self.missing_message = missing_message or f"{self.root} does not exist."
        self._etags: dict[tuple[str, int, int, int], str] = {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        assert scope["type"] == "http"
        response = await self._answer(scope)
        await response(scope, receive, send)

    async def _answer(self, scope: Scope) -> Response:
        method = scope["method"].upper()
        segments = self._segments(route_path(scope))
        if segments is None:
            return self._error(404, "Not Found")
        if not self.root.is_dir():
            return self._error(503, self.missing_message)
        if method == "OPTIONS":
            return self._options(scope)
        found = await anyio.to_thread.run_sync(self._find, segments)
        if found is None:
            return self._error(404, "Not Found")
        path, stat_result, name = found
        if method not in READ_METHODS:
            return self._error(405, "Method Not Allowed", {"Allow": "GET, HEAD, OPTIONS"})
        variants = await anyio.to_thread.run_sync(self._variants, path, stat_result)
        coding = choose(header(scope, "accept-encoding"), list(variants))
        served, served_stat = variants.get(coding, (path, stat_result))
        etag = await anyio.to_thread.run_sync(self._etag, served, served_stat)
        # Either file's change is a change of what this answer holds.
        mtime = max(stat_result.st_mtime, served_stat.st_mtime)
        headers = {
            **self.headers,
            "Cache-Control": IMMUTABLE if self._is_immutable(segments) else REVALIDATE,
            "ETag": etag,
            "Last-Modified": formatdate(mtime, usegmt=True),
        }
        if variants:
            headers["Vary"] = "Accept-Encoding"
        if coding != IDENTITY:
            headers["Content-Encoding"] = coding
        if not_modified(scope, etag, mtime):
            return Response(status_code=304, headers=headers)
        return FileResponse(served, headers=headers, media_type=content_type(name), stat_result=served_stat)

    # ---- which file
    @staticmethod
    def _segments(path: str) -> list[str] | None:
        """The path's segments, or None if any segment could step outside the folder or name a hidden file.

        A trailing slash gives a last empty segment (a folder's index); every other segment must be a plain
        name: not empty (`//`, an absolute path), not starting with `.` (`.`, `..`, dotfiles), no backslash,
        no NUL. Starlette hands over the path percent-decoded, so `%2e%2e%2f` arrives here as `../`.
        """
        if not path.startswith("/"):
            return None
        segments = path[1:].split("/")
        for index, segment in enumerate(segments):
            if segment == "" and index == len(segments) - 1:
                continue
            if segment == "" or segment.startswith(".") or "\\" in segment or "\x00" in segment:
                return None
        return segments

    def _find(self, segments: list[str]) -> tuple[Path, os.stat_result, Path] | None:
        """(the real file, its stat, the name asked for) of the first candidate that is a file in the folder."""
        names = segments[:-1] if segments[-1:] == [""] else segments
        candidates: list[Path] = []
        if not names or segments[-1] == "":
            if self.html:
                candidates.append(self.root.joinpath(*names, "index.html"))
        else:
            candidates.append(self.root.joinpath(*names))
            if self.html and "." not in names[-1]:
                candidates.append(self.root.joinpath(*names[:-1], names[-1] + ".html"))
        root = self.root.resolve()
        for candidate in candidates:
            found = regular_file_inside(candidate, root)
            if found is not None:
                return *found, candidate
        return None

    def _variants(self, path: Path, stat_result: os.stat_result) -> dict[str, tuple[Path, os.stat_result]]:
        """The compressed variants of the file at `path` (resolved), by coding, best first (see the module)."""
        variants = {}
        for coding, suffix in SUFFIXES.items():
            found = regular_file_inside(path.with_name(path.name + suffix), self.root.resolve())
            if found is None and self.encoded_dir is not None:
                tag = self._etag(path, stat_result).strip('"')
                found = regular_file_inside(self.encoded_dir / f"{tag}{suffix}", self.encoded_dir.resolve())
            if found is not None and found[1].st_size < stat_result.st_size:
                variants[coding] = found
        return variants

    def _is_immutable(self, segments: list[str]) -> bool:
        return len(segments) > 1 and segments[0] in self.immutable_dirs

    # ---- ETags
    def _etag(self, path: Path, stat_result: os.stat_result) -> str:
        key = (str(path), stat_result.st_ino, stat_result.st_size, stat_result.st_mtime_ns)
        etag = self._etags.get(key)
        if etag is None:
            digest = hashlib.sha256()
            with path.open("rb") as file:
                for chunk in iter(lambda: file.read(1 << 20), b""):
                    digest.update(chunk)
            etag = f'"{digest.hexdigest()[:32]}"'
            if len(self._etags) > 4096:
                self._etags.clear()
            self._etags[key] = etag
        return etag

    # ---- other answers
    def _options(self, scope: Scope) -> Response:
        headers = {**self.headers, "Allow": "GET, HEAD, OPTIONS"}
        if self.cors:
            requested = header(scope, "access-control-request-headers")
            headers |= {
                "Access-Control-Allow-Methods": "GET, HEAD, OPTIONS",
                "Access-Control-Allow-Headers": requested or "*",
                "Access-Control-Max-Age": "86400",
            }
        return Response(status_code=204, headers=headers)

    def _error(self, status_code: int, detail: str, extra: dict[str, str] | None = None) -> Response:
        headers = {**self.headers, "Cache-Control": "no-store", **(extra or {})}
        return JSONResponse({"detail": detail}, status_code=status_code, headers=headers)


def regular_file_inside(candidate: Path, root: Path) -> tuple[Path, os.stat_result] | None:
    """(the real file, its stat) if `candidate` is, symlinks followed, a regular file inside `root` (resolved)."""
    try:
        resolved = candidate.resolve(strict=True)
        if not resolved.is_relative_to(root):
            return None
        stat_result = resolved.stat()
    except (OSError, ValueError, RuntimeError):
        return None
    return (resolved, stat_result) if stat.S_ISREG(stat_result.st_mode) else None


def route_path(scope: Scope) -> str:
    """The request's path below the mount point (what Starlette's Mount left for the mounted app)."""
    path: str = scope["path"]
    root_path: str = scope.get("root_path", "")
    if root_path and path.startswith(root_path):
        return path[len(root_path) :] or "/"
    return path


def header(scope: Scope, name: str) -> str | None:
    wanted = name.encode("latin-1")
    for key, value in scope.get("headers", []):
        if key.lower() == wanted:
            return value.decode("latin-1")
    return None


def not_modified(scope: Scope, etag: str, mtime: float) -> bool:
    """RFC 9110 conditional GET: If-None-Match (weak comparison) wins over If-Modified-Since."""
    if_none_match = header(scope, "if-none-match")
    if if_none_match is not None:
        if if_none_match.strip() == "*":
            return True
        tags = {tag.strip().removeprefix("W/") for tag in if_none_match.split(",")}
        return etag in tags
    if_modified_since = header(scope, "if-modified-since")
    if if_modified_since:
        try:
            since = parsedate_to_datetime(if_modified_since).timestamp()
        except (TypeError, ValueError, IndexError, OverflowError):
            return False
        return int(mtime) <= since
    return False
