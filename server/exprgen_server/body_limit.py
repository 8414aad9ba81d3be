"""A cap on the size of request bodies, per route, checked as they arrive and before anything parses them: a
body over it is answered 413 without being read to the end (a declared Content-Length over it without reading
any of it). JSON bodies get a small cap (a rater's request is well under a kilobyte); the upload route gets the
upload's (the multipart parser would otherwise spool all of it before any endpoint runs).

    BodyLimit(app, max_bytes=64 * 1024, routes=(("POST", re.compile(r"^/api/studies/[^/]+/stimuli$"), cap),))
"""

import re

from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Message, Receive, Scope, Send


class BodyTooLarge(Exception):
    pass


class BodyLimit:
    def __init__(self, app: ASGIApp, max_bytes: int,
                 routes: tuple[tuple[str, re.Pattern, int], ...] = ()) -> None:
        """`max_bytes` for every request but those of `routes`: (method, path pattern, their cap)."""
        self.app = app
        self.max_bytes = max_bytes
        self.routes = routes

    def limit_for(self, scope: Scope) -> int:
        for method, path, max_bytes in self.routes:
            if scope["method"] == method and path.match(scope["path"]):
                return max_bytes
        return self.max_bytes

    @staticmethod
    def too_large(max_bytes: int) -> JSONResponse:
        return JSONResponse({"detail": f"The request body is larger than the limit of {max_bytes} bytes."},
                            status_code=413)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        max_bytes = self.limit_for(scope)
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > max_bytes:
            await self.too_large(max_bytes)(scope, receive, send)
            return
        received = 0
        exceeded = answered = False

        async def counting_receive() -> Message:
            nonlocal received, exceeded
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > max_bytes:
                    exceeded = True
                    raise BodyTooLarge
            return message

        async def answer_413() -> None:
            nonlocal answered
            if not answered:
                answered = True
                await self.too_large(max_bytes)(scope, receive, send)

        async def replacing_send(message: Message) -> None:
            # The app may turn the interrupted read into an answer of its own (FastAPI: 400); 413 it is.
            if exceeded:
                await answer_413()
            else:
                await send(message)

        try:
            await self.app(scope, counting_receive, replacing_send)
        except BodyTooLarge:
            await answer_413()
