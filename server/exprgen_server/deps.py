"""The routers' dependencies, as `Annotated` aliases: the database session, the settings, the admin check,
the current rater (with their rate limit)."""

import hashlib
import hmac
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import Depends, Header, HTTPException, Request
from sqlalchemy import select
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session

from exprgen_server.config import Settings
from exprgen_server.models import Rater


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


def current_rater(
    request: Request,
    session: SessionDep,
    x_rater_token: Annotated[str | None, Header(description="the token that starting a session returned")] = None,
) -> Rater:
    if not x_rater_token:
        raise HTTPException(401, "No rater token: send the X-Rater-Token header that starting a session returned.")
    rater = session.scalars(select(Rater).where(Rater.token_hash == hash_token(x_rater_token))).one_or_none()
    if rater is None:
        raise HTTPException(401, "Unknown rater token (the session was deleted, or it never existed).")
    # End the read so no connection stays checked out while the endpoint waits for a worker thread.
    session.commit()
    retry_after = request.app.state.rater_limiter.retry_after(rater.id)
    if retry_after is not None:
        raise HTTPException(429, "Too many requests from this rater; slow down.",
                            headers={"Retry-After": str(retry_after)})
    return rater


RaterDep = Annotated[Rater, Depends(current_rater)]
