"""Results (admin): a study's tables (accuracy, confusion, closeness, agreement; see `analysis`)."""

from typing import Literal

from fastapi import APIRouter, Query

from exprgen_server.analysis import GROUPINGS, analyse
from exprgen_server.deps import AdminDep, SessionDep
from exprgen_server.schemas import RowId, errors
from exprgen_server.routes.exports import response_rows
from exprgen_server.routes.studies import get_study

router = APIRouter(prefix="/studies/{study_id}/results", tags=["results"], responses=errors(401, 403, 404, 422))


@router.get("")
def study_results(study_id: RowId, session: SessionDep, _admin: AdminDep,
                  by: Literal[GROUPINGS] = Query("known", description=(  # type: ignore[valid-type]
                      "each stimulus's class: its known label, or the expression most raters saw in the person"))
                  ) -> dict:
    get_study(session, study_id)
    return {"study_id": study_id, **analyse(response_rows(session, study_id), by)}
