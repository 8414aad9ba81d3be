"""Tasks: the current rater's next question, and the images of their own assignments."""

from typing import Literal

from fastapi import APIRouter, HTTPException
from fastapi.responses import Response as HTTPResponse
from sqlalchemy import select

from exprgen_server.deps import RaterDep, SessionDep
from exprgen_server.models import Assignment, HumanImage, Image, Response, Study
from exprgen_server.ratings import lock_rater, next_step
from exprgen_server.schemas import NextOut

router = APIRouter(prefix="/tasks", tags=["tasks"])


@router.post("/next", response_model=NextOut)
def next_task(rater: RaterDep, session: SessionDep) -> NextOut:
    """POST because asking may claim a stimulus for this rater; asking again returns the same question."""
    rater = lock_rater(session, rater.id)
    step = next_step(session, rater, session.get(Study, rater.study_id))
    session.commit()
    return step


@router.get("/{assignment_id}/images/{role}")
def task_image(assignment_id: int, role: Literal["human", "character"], rater: RaterDep,
               session: SessionDep) -> HTTPResponse:
    assignment = session.get(Assignment, assignment_id)
    if assignment is None or assignment.rater_id != rater.id:
        raise HTTPException(404, f"No assignment {assignment_id} for this rater.")
    stimulus = assignment.stimulus
    if role == "human":
        answered = session.scalar(select(Response.id).where(
            Response.assignment_id == assignment.id, Response.question == "character_label"))
        if answered is None:
            raise HTTPException(409, "The person's image is shown only after the character's expression is "
                                     "answered (so that answer is not primed).")
        image_id = session.get(HumanImage, stimulus.human_image_id).image_id
    else:
        image_id = stimulus.render_image_id
    image = session.get(Image, image_id)
    return HTTPResponse(image.data, media_type=image.media_type,
                        headers={"Cache-Control": "private, no-store", "X-Content-Type-Options": "nosniff"})
