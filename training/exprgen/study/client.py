"""The study server's admin API, as `exprgen study` calls it. Standard-library HTTP: httpx is only a test
dependency of this project.

    server = StudyServer("http://127.0.0.1:8000", token)
    server.create_study(settings)    # the new study, with its platform links
    server.studies()                 # every study, newest first
    server.study(3)                  # the study's monitor; StudyServerError when it cannot be had
    server.set_status(3, "paused")   # open, paused or closed
    server.upload_stimuli(3, stimuli, consent, source="photo.jpg", known_label="joy")
                                     # the server's reply: {"human_image_id", "stimuli": [...]}
    server.results(3, by="majority") # the tables of the results page
    server.export(3, "csv")          # every response, as the file's bytes
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request
import uuid
from dataclasses import dataclass
from typing import TYPE_CHECKING
from urllib.parse import urlencode, urlsplit

from exprgen_core.errors import UserError

if TYPE_CHECKING:
    from exprgen.study.stimuli import Stimuli

TIMEOUT_S = 120  # an upload is a few MB to a server that decodes and checks every image before storing

# What the user can do about each refusal, beside the server's own message.
FIXES = {
    401: "check --token-file or EXPRGEN_ADMIN_TOKEN against the server's EXPRGEN_ADMIN_TOKEN",
    403: "the server's admin API is off until EXPRGEN_ADMIN_TOKEN is set there",
    404: "check the study's id (`exprgen study list` lists them; `exprgen study create` makes one)",
}


class StudyServerError(UserError):
    """The server could not be reached, or refused; `status` is its HTTP status (None when unreachable)."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class FilePart:
    name: str  # the form field
    filename: str
    media_type: str
    data: bytes


def multipart(fields: list[tuple[str, str]], files: list[FilePart]) -> tuple[bytes, str]:
    """A multipart/form-data body and its Content-Type; a field or file name may repeat (as `renders` does)."""
    boundary = f"exprgen-{uuid.uuid4().hex}"
    chunks = []
    for name, value in fields:
        chunks.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{name}"\r\n\r\n'.encode())
        chunks.append(value.encode() + b"\r\n")
    for part in files:
        chunks.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{part.name}"; '
                      f'filename="{part.filename}"\r\nContent-Type: {part.media_type}\r\n\r\n'.encode())
        chunks.append(part.data + b"\r\n")
    chunks.append(f"--{boundary}--\r\n".encode())
    return b"".join(chunks), f"multipart/form-data; boundary={boundary}"


def server_message(body: bytes) -> str:
    """FastAPI's `detail` as one line: a string, or a 422's list of {loc, msg} as `field: message; ...`."""
    try:
        detail = json.loads(body)["detail"]
    except (ValueError, KeyError, TypeError):
        return body.decode(errors="replace").strip()[:500] or "no message"
    if isinstance(detail, list):
        return "; ".join(
            f"{'.'.join(str(part) for part in item.get('loc', []) if part != 'body')}: {item.get('msg')}"
            for item in detail if isinstance(item, dict)
        )
    return str(detail)


class StudyServer:
    def __init__(self, url: str, token: str) -> None:
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.netloc:
            raise UserError(f"--server {url!r} is not an http:// or https:// URL; give the server's address, "
                            "e.g. http://127.0.0.1:8000")
        self.url = url.rstrip("/")
        self._token = token

    def create_study(self, settings: dict) -> dict:
        return self._request("POST", "/api/studies", json.dumps(settings).encode(), "application/json")

    def studies(self) -> list[dict]:
        return self._request("GET", "/api/studies")

    def study(self, study_id: int) -> dict:
        return self._request("GET", f"/api/studies/{study_id}")

    def set_status(self, study_id: int, status: str) -> dict:
        return self._request("PATCH", f"/api/studies/{study_id}", json.dumps({"status": status}).encode(),
                             "application/json")

    def results(self, study_id: int, by: str = "known") -> dict:
        return self._request("GET", f"/api/studies/{study_id}/results?{urlencode({'by': by})}")

    def export(self, study_id: int, format: str) -> bytes:
        """Every response of the study as the server's CSV or JSON file."""
        return self._request("GET", f"/api/studies/{study_id}/responses.{format}", raw=True)

    def upload_stimuli(self, study_id: int, stimuli: Stimuli, consent: dict, source: str,
                       known_label: str | None = None) -> dict:
        """One human image and its renders, as POST /api/studies/{id}/stimuli takes them."""
        info = [{"character": r.character, "method": r.method, "rig": r.rig} for r in stimuli.renders]
        fields = [("consent", json.dumps(consent)), ("source", source), ("render_info", json.dumps(info))]
        if known_label is not None:
            fields.append(("known_label", known_label))
        extension = stimuli.media_type.removeprefix("image/")
        files = [FilePart("human_image", f"human.{extension}", stimuli.media_type, stimuli.image)]
        files += [FilePart("renders", f"render-{i}.png", "image/png", r.png) for i, r in enumerate(stimuli.renders)]
        body, content_type = multipart(fields, files)
        return self._request("POST", f"/api/studies/{study_id}/stimuli", body, content_type)

    def _request(self, method: str, path: str, body: bytes | None = None, content_type: str | None = None,
                 raw: bool = False):
        headers = {"Authorization": f"Bearer {self._token}", "Accept": "*/*" if raw else "application/json"}
        if content_type:
            headers["Content-Type"] = content_type
        request = urllib.request.Request(self.url + path, data=body, method=method, headers=headers)
        try:
            with urllib.request.urlopen(request, timeout=TIMEOUT_S) as response:
                data = response.read()
                return data if raw else json.loads(data)
        except urllib.error.HTTPError as error:
            fix = FIXES.get(error.code)
            raise StudyServerError(f"{method} {path} refused ({error.code}): {server_message(error.read())}"
                                   + (f"; {fix}" if fix else ""), error.code) from None
        except (urllib.error.URLError, OSError) as error:
            reason = getattr(error, "reason", error)
            raise StudyServerError(f"cannot reach the study server at {self.url} ({reason}); check --server "
                                   "and that `exprgen serve` runs there") from None
