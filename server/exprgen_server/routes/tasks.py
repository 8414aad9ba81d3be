"""Tasks: the current rater's next question, and the images of their own assignments."""

import time
from typing import Literal

from fastapi import APIRouter, HTTPException
from fastapi.responses import Response as HTTPResponse
from sqlalchemy import bindparam, case, select

from exprgen_server.db import read_alone
from exprgen_server.deps import RaterCallDep, rater_request
from exprgen_server.models import Assignment, HumanImage, Image, Rater, Response, Stimulus
from exprgen_server.ratelimit import ADDRESS_LEFT, OverLimit
from exprgen_server.ratings import RATE_LEFT, next_step, save
from exprgen_server.schemas import NextOut, RowId, errors, json_reply

router = APIRouter(prefix="/tasks", tags=["tasks"], responses=errors(401, 422, 429))


@router.post("/next", response_model=NextOut, responses=errors(409))
def next_task(call: RaterCallDep) -> HTTPResponse:
    """POST because asking may claim a stimulus for this rater; asking again returns the same question."""
    rater, study = rater_request(call)
    step = next_step(call.session, rater, study)
    save(call.session, rater)
    call.session.commit()
    return json_reply(step)


# Read-only and asked for every image shown, so one query: the token's rater and what the buckets it counts
# against hold, their assignment (if it is theirs), whether its character was answered, and the image of the role
# asked for. An image is refused while the rater's bucket is empty but takes nothing from it: taking would make
# every image a writing transaction (on SQLite one more commit synced to disk, queued for the write lock),
# where it is a read of one row by its key, and outside a transaction (db.read_alone).
_assignment = (
    select(Assignment.id, Assignment.rater_id, Stimulus.render_image_id, HumanImage.image_id.label("human_image_id"))
    .join(Stimulus, Stimulus.id == Assignment.stimulus_id)
    .join(HumanImage, HumanImage.id == Stimulus.human_image_id)
    .where(Assignment.id == bindparam("assignment_id"))
    .subquery()
)
TASK_IMAGE = (
    select(Rater.id.label("rater_id"), RATE_LEFT.label("rate_left"), ADDRESS_LEFT.label("address_left"),
           _assignment.c.id.label("assignment_id"),
           select(Response.id).where(Response.assignment_id == _assignment.c.id,
                                     Response.question == "character_label").exists().label("character_answered"),
           Image.media_type, Image.data)
    .select_from(Rater)
    .outerjoin(_assignment, _assignment.c.rater_id == Rater.id)
    .outerjoin(Image, Image.id == case((bindparam("role") == "human", _assignment.c.human_image_id),
                                       else_=_assignment.c.render_image_id))
    .where(Rater.token_hash == bindparam("token_hash"))
)


@router.get("/{assignment_id}/images/{role}", response_class=HTTPResponse, responses={
    200: {"content": {"image/png": {}, "image/jpeg": {}, "image/webp": {}}, "description": "the image"},
    **errors(404, 409)})
def task_image(assignment_id: RowId, role: Literal["human", "character"], call: RaterCallDep) -> HTTPResponse:
    read_alone(call.session)
    found = call.session.execute(TASK_IMAGE, {"assignment_id": assignment_id, "role": role,
                                              "token_hash": call.token_hash,
                                              **call.limits.request_params(time.time(), call.address)}
                                 ).one_or_none()
    if found is None:
        raise call.unknown_token()
    try:
        call.limits.check(found.rate_left, found.address_left)
    except OverLimit as over:
        raise call.over_limit(over) from None
    if found.assignment_id is None:
        raise HTTPException(404, f"No assignment {assignment_id} for this rater.")
    if role == "human" and not found.character_answered:
        raise HTTPException(409, "The person's image is shown only after the character's expression is "
                                 "answered (so that answer is not primed).")
    return HTTPResponse(found.data, media_type=found.media_type,
                        headers={"Cache-Control": "private, no-store", "X-Content-Type-Options": "nosniff"})
