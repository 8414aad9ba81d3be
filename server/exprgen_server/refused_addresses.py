"""Refuses the rater requests of an address this process has found over its budget of unknown tokens, before
FastAPI sees them: a raw ASGI middleware, so that a flood of bad tokens from such an address costs a lookup in
memory per request, not routing, dependency injection and an exception (0.3 ms of CPU a request there, 0.1 ms
here, measured on this 2-core machine; a flood of hundreds a second takes that from the real raters).

It only repeats what the database said: the memory is `RateLimits.refused`, which holds an address from the
take that found its bucket empty until the bucket holds a token again (other servers' takes can only have
emptied it further), and the reply is the one the rater dependency gives for that (deps.too_many_requests:
429, the same `detail`, Retry-After). It only refuses: what it lets through goes on to the app, whose queries
read the address's bucket, so it never grants what the database would refuse. The address is the
connection's, which uvicorn takes from X-Forwarded-For only when a proxy that EXPRGEN_TRUSTED_PROXIES names
sent it, so a client cannot pick which address it counts as. A session start is not refused here: one sent
again resumes its session whatever the limit (routes/sessions.py), which only the database can tell.

    RefusedAddresses(app, limits, routes=rater_routes(routers, "/api"))
"""

import re

from starlette.responses import JSONResponse
from starlette.types import ASGIApp, Receive, Scope, Send

from exprgen_server.deps import UNKNOWN_TOKENS
from exprgen_server.ratelimit import RateLimits, scope_address

TOKEN_HEADER = b"x-rater-token"


class RefusedAddresses:
    def __init__(self, app: ASGIApp, limits: RateLimits, routes: tuple[tuple[frozenset[str], re.Pattern], ...]) -> None:
        """`routes`: the (methods, path pattern) of the rater requests, those that depend on a rater token."""
        self.app = app
        self.limits = limits
        self.routes = routes

    def is_rater_request(self, scope: Scope) -> bool:
        # A request without a token gets the app's own 401 first, as it did before the address was refused.
        if not any(name == TOKEN_HEADER and value for name, value in scope["headers"]):
            return False
        return any(scope["method"] in methods and path.match(scope["path"]) for methods, path in self.routes)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http" and self.is_rater_request(scope):
            wait_s = self.limits.refused(self.limits.unknown_tokens, scope_address(scope))
            if wait_s is not None:
                # What FastAPI's handler makes of deps.too_many_requests(wait_s, UNKNOWN_TOKENS); the body is
                # never read.
                reply = JSONResponse({"detail": UNKNOWN_TOKENS}, 429, headers={"Retry-After": str(wait_s)})
                await reply(scope, receive, send)
                return
        await self.app(scope, receive, send)
