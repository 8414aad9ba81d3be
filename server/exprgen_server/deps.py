"""The routers' dependencies, as `Annotated` aliases: the database session, the settings, the admin check,
and a rater's request (their token, within its rate limit, with a database session)."""

import hashlib
import hmac
from collections.abc import AsyncIterator, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from exprgen_server.config import Settings
from exprgen_server.ratings import RaterState, StudyPlan, UnknownRater, begin_rater_request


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


@dataclass
class RaterCall:
    """A request of a rater's: the hash of the token it came with, and its database session."""

    token_hash: str
    session: Session


async def rater_call(
    request: Request,
    x_rater_token: Annotated[str | None, Header(description="the token that starting a session returned")] = None,
) -> AsyncIterator[RaterCall]:
    """The rater's token, within its rate limit, and a session (async for the reason `get_session` is). One
    dependency, not two: FastAPI's per-dependency cost shows on the raters' hot path. The endpoint finds the
    rater in the transaction that locks their row (`rater_request`): one database round, no read before it."""
    if not x_rater_token:
        raise HTTPException(401, "No rater token: send the X-Rater-Token header that starting a session returned.")
    token_hash = hash_token(x_rater_token)
    retry_after = request.app.state.rater_limiter.retry_after(token_hash)
    if retry_after is not None:
        raise HTTPException(429, "Too many requests from this rater; slow down.",
                            headers={"Retry-After": str(retry_after)})
    with request_session(request) as session:
        yield RaterCall(token_hash, session)


RaterCallDep = Annotated[RaterCall, Depends(rater_call)]
UNKNOWN_RATER = "Unknown rater token (the session was deleted, or it never existed)."
STUDY_CLOSED = ("This study has closed: it takes no more answers. The answers you gave are kept; thank you. "
                "Please return to your platform.")


def rater_request(call: RaterCall) -> tuple[RaterState, StudyPlan]:
    """`ratings.begin_rater_request`, with an unknown token as the 401 it is and a closed study as a 409."""
    try:
        rater, study = begin_rater_request(call.session, call.token_hash)
    except UnknownRater:
        raise HTTPException(401, UNKNOWN_RATER) from None
    if study.status == "closed":
        call.session.rollback()
        raise HTTPException(409, STUDY_CLOSED)
    return rater, study
