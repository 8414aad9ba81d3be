"""Tasks: the current rater's next question, and the images of their own assignments."""

from typing import Literal

from fastapi import APIRouter, HTTPException
from fastapi.responses import Response as HTTPResponse
from sqlalchemy import bindparam, select

from exprgen_server.deps import RaterTokenDep, SessionDep, rater_id_of, rater_request
from exprgen_server.models import Assignment, HumanImage, Image, Response, Stimulus
from exprgen_server.ratings import next_step, save
from exprgen_server.schemas import NextOut

router = APIRouter(prefix="/tasks", tags=["tasks"])


@router.post("/next", response_model=NextOut)
def next_task(token_hash: RaterTokenDep, session: SessionDep) -> NextOut:
    """POST because asking may claim a stimulus for this rater; asking again returns the same question."""
    rater, study = rater_request(session, token_hash)
    step = next_step(session, rater, study)
    save(session, rater)
    session.commit()
    return step


# Read-only and asked for every question shown: one query finds the image the rater may see, one reads it.
TASK_IMAGES = (
    select(Stimulus.render_image_id, HumanImage.image_id.label("human_image_id"),
           select(Response.id).where(Response.assignment_id == Assignment.id,
                                     Response.question == "character_label").exists().label("character_answered"))
    .select_from(Assignment)
    .join(Stimulus, Stimulus.id == Assignment.stimulus_id)
    .join(HumanImage, HumanImage.id == Stimulus.human_image_id)
    .where(Assignment.id == bindparam("assignment_id"), Assignment.rater_id == bindparam("rater_id"))
)
IMAGE_DATA = select(Image.media_type, Image.data).where(Image.id == bindparam("image_id"))


@router.get("/{assignment_id}/images/{role}")
def task_image(assignment_id: int, role: Literal["human", "character"], token_hash: RaterTokenDep,
               session: SessionDep) -> HTTPResponse:
    rater_id = rater_id_of(session, token_hash)
    images = session.execute(TASK_IMAGES, {"assignment_id": assignment_id, "rater_id": rater_id}).one_or_none()
    if images is None:
        raise HTTPException(404, f"No assignment {assignment_id} for this rater.")
    if role == "human" and not images.character_answered:
        raise HTTPException(409, "The person's image is shown only after the character's expression is "
                                 "answered (so that answer is not primed).")
    image_id = images.human_image_id if role == "human" else images.render_image_id
    image = session.execute(IMAGE_DATA, {"image_id": image_id}).one()
    return HTTPResponse(image.data, media_type=image.media_type,
                        headers={"Cache-Control": "private, no-store", "X-Content-Type-Options": "nosniff"})
