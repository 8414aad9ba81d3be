"""Rater sessions: a rater who consented joins a study with the platform's parameters and gets a token.

A start may carry a `session_key` the page drew; it becomes the token, so the same start sent again (its reply
was lost, the page was reloaded) resumes that session. New sessions are rate-limited per client address.
"""

import secrets

from fastapi import APIRouter, HTTPException, Request, Response
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from exprgen_server.db import begin_write
from exprgen_server.deps import SessionDep, hash_token
from exprgen_server.models import Rater, utc_now
from exprgen_server.ratings import draw_order_seed
from exprgen_server.routes.studies import get_study, public_study
from exprgen_server.schemas import SessionOut, SessionStart

router = APIRouter(prefix="/studies/{study_id}/sessions", tags=["sessions"])

ALREADY_STARTED = ("This participant has already started this study (each may take it once); continue in the "
                   "browser tab where you started.")


def resumed_session(session: Session, study_id: int, body: SessionStart, token: str) -> bool:
    """Whether `token` is the token of this participant's session in this study (a repeated start); a 409 if
    it belongs to someone else."""
    rater = session.scalars(select(Rater).where(Rater.token_hash == hash_token(token))).one_or_none()
    if rater is None:
        return False
    if (rater.study_id, rater.platform, rater.platform_rater_id) != (study_id, body.platform, body.platform_rater_id):
        raise HTTPException(409, "This session_key belongs to another session; draw a new one for a new session.")
    return True


@router.post("", status_code=201, response_model=SessionOut)
def start_session(study_id: int, body: SessionStart, session: SessionDep, request: Request,
                  response: Response) -> SessionOut:
    study = get_study(session, study_id)
    public = public_study(study_id, session)
    if body.preview:
        response.status_code = 200  # nothing stored: the worker has not accepted the HIT yet
        return SessionOut(preview=True, token=None, study=public)
    token = body.session_key or secrets.token_urlsafe(32)
    if body.session_key and resumed_session(session, study.id, body, token):
        response.status_code = 200
        return SessionOut(preview=False, resumed=True, token=token, study=public)
    client = request.client.host if request.client else "unknown"
    retry_after = request.app.state.session_start_limiter.retry_after(client)
    if retry_after is not None:
        raise HTTPException(429, "Too many new sessions from this address; try again in a minute.",
                            headers={"Retry-After": str(retry_after)})
    begin_write(session)
    session.add(Rater(study_id=study.id, token_hash=hash_token(token), platform=body.platform,
                      platform_rater_id=body.platform_rater_id, platform_params=body.platform_params(),
                      order_seed=draw_order_seed(), status="active", consented_at=utc_now()))
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        if body.session_key and resumed_session(session, study.id, body, token):  # the same start, at once
            response.status_code = 200
            return SessionOut(preview=False, resumed=True, token=token, study=public)
        raise HTTPException(409, ALREADY_STARTED) from None
    return SessionOut(preview=False, token=token, study=public)
