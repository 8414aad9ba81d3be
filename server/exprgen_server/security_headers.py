"""The security headers of every answer: what the pages may load and who may frame them, and that API replies
(rater tokens, exports) are never stored by a cache.

Pages (the web app) run under a Content-Security-Policy that allows what they use and nothing else: their own
scripts, WebAssembly (onnxruntime-web compiles its .wasm: 'wasm-unsafe-eval'), workers from the app or blob:
URLs, inline styles (the renderer page's and Observable Plot's charts), images, video and fetches of the
app's own files or the page's own blob:/data: URLs (photos, videos and pictures of the user's, read in the
page); no plugins, no framing by other sites. The widget under /embed/ is scripts, which another site's page
loads as its own: its folder gets no frame-ancestors rule, only the headers every file gets.
"""

from starlette.datastructures import MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

PAGE_POLICY = "; ".join([
    "default-src 'self'",
    "script-src 'self' 'wasm-unsafe-eval'",
    "worker-src 'self' blob:",
    "style-src 'self' 'unsafe-inline'",
    "img-src 'self' blob: data:",
    "media-src 'self' blob:",
    "connect-src 'self' blob: data:",
    "object-src 'none'",
    "base-uri 'self'",
    "form-action 'self'",
    "frame-ancestors 'self'",
])

FILE_HEADERS = {"X-Content-Type-Options": "nosniff", "Referrer-Policy": "same-origin"}
"""Every static file's (the app, models/, the widget)."""
PAGE_HEADERS = FILE_HEADERS | {"Content-Security-Policy": PAGE_POLICY, "X-Frame-Options": "SAMEORIGIN"}
"""The web app's: its pages' policy (sent with its scripts and styles too, where browsers ignore it)."""
API_HEADERS = FILE_HEADERS | {"Cache-Control": "no-store"}
"""Every reply under /api/ (a route's own Cache-Control, as strict, is kept)."""


class ApiHeaders:
    """Adds API_HEADERS to every reply under /api/ that lacks them (a pure ASGI middleware: nothing buffered)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or not scope["path"].startswith("/api/"):
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = MutableHeaders(scope=message)
                for name, value in API_HEADERS.items():
                    if name not in headers:
                        headers[name] = value
            await send(message)

        await self.app(scope, receive, with_headers)
