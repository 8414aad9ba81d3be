"""Rater sessions: a rater who consented joins a study with the platform's parameters and gets a token.

A start may carry a `session_key` the page drew; it becomes the token, so the same start sent again (its reply
was lost, the page was reloaded) resumes that session. New sessions are rate-limited per client address, in
the database (ratelimit.py), so the limit holds across processes and machines.
Every rater arriving at once starts here, so it runs as Core statements, as the rest of their requests do
(ratings.py).
"""

import secrets

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import Response as HTTPResponse
from sqlalchemy import bindparam, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from exprgen_server.deps import SessionDep, client_address, hash_token, too_many_requests
from exprgen_server.models import Rater, utc_now
from exprgen_server.ratings import draw_order_seed
from exprgen_server.routes.studies import read_public_study
from exprgen_server.schemas import RowId, SessionOut, SessionStart, StudyPublic, errors, json_reply

router = APIRouter(prefix="/studies/{study_id}/sessions", tags=["sessions"],
                   responses=errors(400, 404, 409, 413, 422, 429))

ALREADY_STARTED = ("This participant has already started this study (each may take it once); continue in the "
                   "browser tab where you started.")
SESSION_OF_TOKEN = select(Rater.study_id, Rater.platform, Rater.platform_rater_id).where(
    Rater.token_hash == bindparam("token_hash"))
NEW_RATER = insert(Rater.__table__)


def resumed_session(session: Session, study_id: int, body: SessionStart, token: str) -> bool:
    """Whether `token` is the token of this participant's session in this study (a repeated start); a 409 if
    it belongs to someone else."""
    rater = session.execute(SESSION_OF_TOKEN, {"token_hash": hash_token(token)}).one_or_none()
    if rater is None:
        return False
    if tuple(rater) != (study_id, body.platform, body.platform_rater_id):
        raise HTTPException(409, "This session_key belongs to another session; draw a new one for a new session.")
    return True


def session_reply(study: StudyPublic, token: str | None, *, resumed: bool = False,
                  status_code: int = 200) -> HTTPResponse:
    return json_reply(SessionOut(preview=token is None, resumed=resumed, token=token, study=study), status_code)


@router.post("", status_code=201, response_model=SessionOut, responses={200: {
    "model": SessionOut, "description": "Mechanical Turk's preview (nothing stored, no token), or a start sent "
                                        "again with its session_key: that session resumed"}})
def start_session(study_id: RowId, body: SessionStart, session: SessionDep, request: Request) -> HTTPResponse:
    public = read_public_study(session, study_id)
    token = body.session_key or secrets.token_urlsafe(32)
    # A paused study lets its running sessions go on (a reloaded page resumes); a closed one takes no answers.
    if (body.session_key and not body.preview and public.status != "closed"
            and resumed_session(session, study_id, body, token)):
        return session_reply(public, token, resumed=True)
    if public.status != "open":
        raise HTTPException(409, public.notice)
    if body.preview:  # nothing stored: the worker has not accepted the HIT yet
        return session_reply(public, token=None)
    limits = request.app.state.rate_limits
    # Taken in the transaction that stores the session, so a start that fails (409) is not counted.
    if (wait_s := limits.take(session, limits.session_starts, client_address(request))) is not None:
        raise too_many_requests(wait_s, "Too many new sessions from this address; try again in a minute.")
    now = utc_now()
    try:
        session.execute(NEW_RATER, {
            "study_id": study_id, "token_hash": hash_token(token), "platform": body.platform,
            "platform_rater_id": body.platform_rater_id, "platform_params": body.platform_params(),
            "order_seed": draw_order_seed(), "status": "active", "consented_at": now, "started_at": now,
            "last_seen_at": now})
        session.commit()
    except IntegrityError:
        session.rollback()
        if body.session_key and resumed_session(session, study_id, body, token):  # the same start, at once
            return session_reply(public, token, resumed=True)
        raise HTTPException(409, ALREADY_STARTED) from None
    return session_reply(public, token, status_code=201)
