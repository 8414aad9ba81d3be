"""The routers' dependencies, as `Annotated` aliases: the database session, the settings, the admin check,
the current rater's token (with their rate limit)."""

import hashlib
import hmac
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request
from sqlalchemy import bindparam, select
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from exprgen_server.config import Settings
from exprgen_server.models import Rater
from exprgen_server.ratings import RaterState, StudyPlan, UnknownRater, begin_rater_request


def get_settings_of_app(request: Request) -> Settings:
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(get_settings_of_app)]


async def get_session(request: Request) -> AsyncIterator[Session]:
    """A session for the request. FastAPI runs each sync dependency and the endpoint in a worker thread of
    its own; this one is async so that closing the session (giving back its connection, and on SQLite the
    write lock) runs on the event loop and never waits for a free worker."""
    try:
        request.app.state.schema.ensure()
    except (SQLAlchemyError, OSError) as error:
        raise HTTPException(503, f"The database cannot be reached ({type(error).__name__}); check DATABASE_URL.")
    with request.app.state.session_factory() as session:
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


async def rater_token_hash(
    request: Request,
    x_rater_token: Annotated[str | None, Header(description="the token that starting a session returned")] = None,
) -> str:
    """The hash of the rater token the request came with, within that token's rate limit. The endpoint finds the
    rater in the transaction that locks their row (`rater_request`): one database round, no read before it."""
    if not x_rater_token:
        raise HTTPException(401, "No rater token: send the X-Rater-Token header that starting a session returned.")
    token_hash = hash_token(x_rater_token)
    retry_after = request.app.state.rater_limiter.retry_after(token_hash)
    if retry_after is not None:
        raise HTTPException(429, "Too many requests from this rater; slow down.",
                            headers={"Retry-After": str(retry_after)})
    return token_hash


RaterTokenDep = Annotated[str, Depends(rater_token_hash)]
RATER_ID = select(Rater.id).where(Rater.token_hash == bindparam("token_hash"))
UNKNOWN_RATER = "Unknown rater token (the session was deleted, or it never existed)."


def rater_request(session: Session, token_hash: str) -> tuple[RaterState, StudyPlan]:
    """`ratings.begin_rater_request`, with an unknown token as the 401 it is."""
    try:
        return begin_rater_request(session, token_hash)
    except UnknownRater:
        raise HTTPException(401, UNKNOWN_RATER) from None


def rater_id_of(session: Session, token_hash: str) -> int:
    """The id of the token's rater, for a request that only reads."""
    rater_id = session.execute(RATER_ID, {"token_hash": token_hash}).scalar_one_or_none()
    if rater_id is None:
        raise HTTPException(401, UNKNOWN_RATER)
    return rater_id
