"""Rater sessions: a rater who consented joins a study with the platform's parameters and gets a token."""

import random
import secrets

from fastapi import APIRouter, HTTPException, Response
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from exprgen_server.db import begin_write
from exprgen_server.deps import SessionDep, hash_token
from exprgen_server.models import Rater, Stimulus, utc_now
from exprgen_server.routes.studies import get_study, public_study
from exprgen_server.schemas import SessionOut, SessionStart

router = APIRouter(prefix="/studies/{study_id}/sessions", tags=["sessions"])


@router.post("", status_code=201, response_model=SessionOut)
def start_session(study_id: int, body: SessionStart, session: SessionDep, response: Response) -> SessionOut:
    study = get_study(session, study_id)
    public = public_study(study_id, session)
    if body.preview:
        response.status_code = 200  # nothing stored: the worker has not accepted the HIT yet
        return SessionOut(preview=True, token=None, study=public)
    begin_write(session)
    order = list(session.scalars(select(Stimulus.id).where(Stimulus.study_id == study.id)))
    random.SystemRandom().shuffle(order)
    token = secrets.token_urlsafe(32)
    session.add(Rater(study_id=study.id, token_hash=hash_token(token), platform=body.platform,
                      platform_rater_id=body.platform_rater_id, platform_params=body.platform_params(),
                      stimulus_order=order, status="active", consented_at=utc_now()))
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        raise HTTPException(409, "This participant has already started this study (each may take it once); "
                                 "continue in the browser tab where you started.") from None
    return SessionOut(preview=False, token=token, study=public)
