"""What `/api/...` answers when no endpoint takes the request: 405 with the methods its OpenAPI document gives
the path, or 404. Mounted at /api after the routers and before the static folders, it takes every method
(TRACE and QUERY too); without it such requests fell through to the web app's static files (their 405, or a
503 while the app is not built), so the API answered for paths and methods its own document does not have."""

import re

from fastapi import FastAPI
from fastapi.responses import JSONResponse
from starlette.requests import Request
from starlette.types import Receive, Scope, Send


class UnmatchedApi:
    """An ASGI app over `app`'s OpenAPI document (read on first use: the routes are complete by then)."""

    def __init__(self, app: FastAPI) -> None:
        self.app = app
        self._paths: list[tuple[re.Pattern, list[str]]] | None = None

    def allowed_methods(self, path: str) -> list[str]:
        """The methods the document gives `path` (HEAD with GET, as Starlette answers it), or [] for none."""
        if self._paths is None:
            self._paths = []
            for template, operations in self.app.openapi()["paths"].items():
                pattern = "".join("[^/]+" if part.startswith("{") else re.escape(part)
                                  for part in re.split(r"(\{[^/}]+\})", template))
                methods = {method.upper() for method in operations} | ({"HEAD"} if "get" in operations else set())
                self._paths.append((re.compile(pattern), sorted(methods)))
        return next((methods for pattern, methods in self._paths if pattern.fullmatch(path)), [])

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        request = Request(scope, receive)
        path = request.url.path
        allowed = self.allowed_methods(path)
        if allowed:
            reply = JSONResponse({"detail": f"{request.method} is not a method of {path}: {', '.join(allowed)}."},
                                 405, headers={"Allow": ", ".join(allowed)})
        else:
            reply = JSONResponse({"detail": f"No API endpoint {path}; its operations are in /api/openapi.json."},
                                 404)
        await reply(scope, receive, send)
