"""Exports (admin): every response of a study, as CSV or JSON, each row marked with its rater's status
(a screened-out rater's answers are `excluded`, kept apart from the analysis)."""

import csv
import io

from fastapi import APIRouter
from fastapi.responses import Response as HTTPResponse
from sqlalchemy import select

from exprgen_server.deps import AdminDep, SessionDep
from exprgen_server.schemas import RowId, errors
from exprgen_server.models import Assignment, AttentionCheckOutcome, HumanImage, Rater, Response, Stimulus, as_utc
from exprgen_server.routes.studies import get_study

router = APIRouter(prefix="/studies/{study_id}/responses", tags=["exports"], responses=errors(401, 403, 404, 422))

COLUMNS = ("response_id", "rater_id", "platform", "platform_rater_id", "rater_status", "excluded",
           "stimulus_id", "human_image_id", "known_label", "character", "method", "position", "question",
           "label", "closeness", "answered_at")


def response_rows(session, study_id: int) -> list[dict]:
    rows = session.execute(
        select(Response, Rater, Assignment, Stimulus, HumanImage.known_label)
        .join(Rater, Rater.id == Response.rater_id)
        .join(Assignment, Assignment.id == Response.assignment_id)
        .join(Stimulus, Stimulus.id == Assignment.stimulus_id)
        .join(HumanImage, HumanImage.id == Stimulus.human_image_id)
        .where(Rater.study_id == study_id)
        .order_by(Response.id)
    ).all()
    return [
        {"response_id": response.id, "rater_id": rater.id, "platform": rater.platform,
         "platform_rater_id": rater.platform_rater_id, "rater_status": rater.status,
         "excluded": rater.status == "screened_out", "stimulus_id": stimulus.id,
         "human_image_id": stimulus.human_image_id, "known_label": known_label, "character": stimulus.character,
         "method": stimulus.method, "position": assignment.position, "question": response.question,
         "label": response.label, "closeness": response.closeness,
         "answered_at": as_utc(response.answered_at).isoformat()}
        for response, rater, assignment, stimulus, known_label in rows
    ]


@router.get(".json")
def export_json(study_id: RowId, session: SessionDep, _admin: AdminDep) -> dict:
    get_study(session, study_id)
    outcomes = session.execute(
        select(AttentionCheckOutcome, Rater.platform_rater_id)
        .join(Rater, Rater.id == AttentionCheckOutcome.rater_id)
        .where(Rater.study_id == study_id)
        .order_by(AttentionCheckOutcome.id)
    ).all()
    checks = [{"rater_id": o.rater_id, "platform_rater_id": pid, "check_index": o.check_index, "answer": o.answer,
               "passed": o.passed, "answered_at": as_utc(o.answered_at).isoformat()} for o, pid in outcomes]
    return {"study_id": study_id, "responses": response_rows(session, study_id), "attention_checks": checks}


@router.get(".csv", response_class=HTTPResponse,
            responses={200: {"content": {"text/csv": {}}, "description": "every response, one row each"}})
def export_csv(study_id: RowId, session: SessionDep, _admin: AdminDep) -> HTTPResponse:
    get_study(session, study_id)
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(response_rows(session, study_id))
    return HTTPResponse(buffer.getvalue(), media_type="text/csv; charset=utf-8", headers={
        "Content-Disposition": f'attachment; filename="study-{study_id}-responses.csv"'})
