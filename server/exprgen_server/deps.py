"""The routers' dependencies, as `Annotated` aliases: the database session, the settings, the admin check,
and a rater's request (their token, with a database session and the rate limits it counts against)."""

import hashlib
import hmac
import re
from collections.abc import AsyncIterator, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Annotated

from fastapi import APIRouter, Depends, Header, HTTPException, Request
from fastapi.routing import APIRoute
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session
from starlette.routing import compile_path

from exprgen_server.config import Settings
from exprgen_server.ratelimit import OverLimit, RateLimits, scope_address
from exprgen_server.ratings import RaterState, StudyPlan, UnknownRater, begin_rater_request, refuse


def get_settings_of_app(request: Request) -> Settings:
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(get_settings_of_app)]


@contextmanager
def request_session(request: Request) -> Iterator[Session]:
    """A database session for the request, once the schema is migrated (a 503 that says why when it cannot be)."""
    try:
        request.app.state.schema.ensure()
    except (SQLAlchemyError, OSError) as error:
        raise HTTPException(503, f"The database cannot be reached ({type(error).__name__}); check DATABASE_URL.")
    with request.app.state.session_factory() as session:
        yield session


async def get_session(request: Request) -> AsyncIterator[Session]:
    """FastAPI runs each sync dependency and the endpoint in a worker thread of its own; this one is async so
    that closing the session (giving back its connection, and on SQLite the write lock) runs on the event loop
    and never waits for a free worker."""
    with request_session(request) as session:
        yield session


SessionDep = Annotated[Session, Depends(get_session)]


def require_admin(settings: SettingsDep, authorization: Annotated[str | None, Header()] = None) -> None:
    expected = settings.admin_token.get_secret_value()
    if not expected:
        raise HTTPException(403, "The admin API is disabled: set EXPRGEN_ADMIN_TOKEN on the server.")
    scheme, _, given = (authorization or "").partition(" ")
    if scheme.lower() != "bearer" or not hmac.compare_digest(given.encode(), expected.encode()):
        raise HTTPException(401, "Admin token missing or wrong: send `Authorization: Bearer <token>`.",
                            headers={"WWW-Authenticate": "Bearer"})


AdminDep = Annotated[None, Depends(require_admin)]


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode()).hexdigest()


def client_address(request: Request) -> str:
    """The address a client's requests count against (ratelimit.scope_address)."""
    return scope_address(request.scope)


def too_many_requests(wait_s: int, detail: str) -> HTTPException:
    return HTTPException(429, detail, headers={"Retry-After": str(wait_s)})


UNKNOWN_RATER = "Unknown rater token (the session was deleted, or it never existed)."
UNKNOWN_TOKENS = "Too many requests with unknown rater tokens from this address; try again in a minute."
SLOW_DOWN = "Too many requests from this rater; slow down."
STUDY_CLOSED = ("This study has closed: it takes no more answers. The answers you gave are kept; thank you. "
                "Please return to your platform.")


@dataclass
class RaterCall:
    """A request of a rater's: the hash of the token it came with, its database session, the server's rate
    limits and the client's address."""

    token_hash: str
    session: Session
    limits: RateLimits
    address: str

    def unknown_token(self, begun: bool = False) -> HTTPException:
        """The refusal of a token that matches no rater, counted against the client's address (in the writing
        transaction that found no rater, if `begun`): a 401, or a 429 once the address has sent more than its
        budget of them."""
        wait_s = self.limits.take(self.session, self.limits.unknown_tokens, self.address, begun)
        if wait_s is not None:
            return too_many_requests(wait_s, UNKNOWN_TOKENS)
        self.session.commit()
        return HTTPException(401, UNKNOWN_RATER)

    def over_limit(self, over: OverLimit) -> HTTPException:
        """The 429 of a request over the rater's limit or their address's."""
        return too_many_requests(over.wait_s, UNKNOWN_TOKENS if over.budget is self.limits.unknown_tokens
                                 else SLOW_DOWN)

    def refuse(self, rater: RaterState) -> None:
        """`ratings.refuse` under this server's budget for raters."""
        refuse(self.session, rater, self.limits.rater)


async def rater_call(
    request: Request,
    x_rater_token: Annotated[str | None, Header(description="the token that starting a session returned")] = None,
) -> AsyncIterator[RaterCall]:
    """The rater's token and a session (async for the reason `get_session` is). One dependency, not two:
    FastAPI's per-dependency cost shows on the raters' hot path. The endpoint finds the rater in the
    transaction that locks their row (`rater_request`): one database round, no read before it. An address that
    this process has seen send too many unknown tokens was refused before the app (refused_addresses.py)."""
    if not x_rater_token:
        raise HTTPException(401, "No rater token: send the X-Rater-Token header that starting a session returned.")
    with request_session(request) as session:
        yield RaterCall(hash_token(x_rater_token), session, request.app.state.rate_limits, client_address(request))


RaterCallDep = Annotated[RaterCall, Depends(rater_call)]


def rater_routes(routers: Iterable[APIRouter], prefix: str) -> tuple[tuple[frozenset[str], re.Pattern], ...]:
    """The (methods, path pattern) of the routes of `routers`, included under `prefix`, that take a rater's
    request (those that depend on `rater_call`), for refused_addresses.RefusedAddresses."""

    def depends_on_rater_call(dependant) -> bool:
        return any(sub.call is rater_call or depends_on_rater_call(sub) for sub in dependant.dependencies)

    return tuple((frozenset(route.methods), compile_path(prefix + route.path)[0])
                 for router in routers for route in router.routes
                 if isinstance(route, APIRoute) and depends_on_rater_call(route.dependant))


def rater_request(call: RaterCall) -> tuple[RaterState, StudyPlan]:
    """`ratings.begin_rater_request`, with an unknown token as the 401 it is (counted against the address), a
    request over a limit (the rater's, or their address's) as a 429 and a closed study as a 409."""
    try:
        rater, study = begin_rater_request(call.session, call.token_hash, call.limits, call.address)
    except UnknownRater:
        raise call.unknown_token(begun=True) from None
    except OverLimit as over:
        raise call.over_limit(over) from None
    if study.status == "closed":
        call.refuse(rater)
        raise HTTPException(409, STUDY_CLOSED)
    return rater, study
