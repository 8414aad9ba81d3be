"""Raters (admin): delete everything of one rater on their request, by the id their platform gave them."""

from typing import Literal

from fastapi import APIRouter, HTTPException
from sqlalchemy import delete, func, select

from exprgen_server.deps import AdminDep, SessionDep
from exprgen_server.schemas import RowId, errors
from exprgen_server.models import Rater, Response
from exprgen_server.ratings import lock_rater, release_assignments
from exprgen_server.routes.studies import get_study

router = APIRouter(prefix="/studies/{study_id}/raters", tags=["raters"], responses=errors(401, 403, 404, 422))


@router.delete("/{platform}/{platform_rater_id}")
def delete_rater(study_id: RowId, platform: Literal["prolific", "mturk", "direct"], platform_rater_id: str,
                 session: SessionDep, _admin: AdminDep) -> dict:
    get_study(session, study_id)
    rater_id = session.scalar(select(Rater.id).where(
        Rater.study_id == study_id, Rater.platform == platform, Rater.platform_rater_id == platform_rater_id))
    if rater_id is None:
        raise HTTPException(404, f"No {platform} rater {platform_rater_id!r} in study {study_id}.")
    rater = lock_rater(session, rater_id)
    responses = session.scalar(select(func.count()).where(Response.rater_id == rater.id))
    if rater.status != "screened_out":  # a screened-out rater's stimuli were released already
        release_assignments(session, rater)
    # The database cascades to assignments, responses and attention-check outcomes.
    session.execute(delete(Rater).where(Rater.id == rater.id))
    session.commit()
    return {"deleted": True, "responses_deleted": responses}
