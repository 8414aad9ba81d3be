"""Answers: the current rater answers the question being asked now. Idempotent by key: a retry of a stored
answer (same key, same content) is acknowledged again and not stored twice."""

from fastapi import APIRouter, HTTPException
from fastapi.responses import Response as HTTPResponse
from sqlalchemy.exc import IntegrityError

from exprgen_server.deps import RaterCallDep, rater_request
from exprgen_server.ratings import (
    NotTheCurrentQuestion,
    next_step,
    record_answer,
    save,
    stored_answer,
)
from exprgen_server.schemas import AnswerIn, AnswerOut, errors, json_reply

router = APIRouter(prefix="/answers", tags=["answers"], responses=errors(400, 401, 409, 413, 422, 429))


@router.post("", response_model=AnswerOut)
def submit_answer(answer: AnswerIn, call: RaterCallDep) -> HTTPResponse:
    session = call.session
    rater, study = rater_request(call)
    earlier = stored_answer(session, rater, answer.idempotency_key)
    if earlier is not None:
        if earlier != answer:
            call.refuse(rater)  # let go of the rater's row at once, not when the request is torn down
            raise HTTPException(422, [{"loc": ["body", "idempotency_key"], "type": "value_error",
                                       "msg": "this key was used for a different answer; use a new key per answer"}])
        step = next_step(session, rater, study)
        save(session, rater)
        session.commit()
        return json_reply(AnswerOut(accepted=False, next=step))
    if rater.status != "active":
        step = next_step(session, rater, study)
        save(session, rater)
        session.commit()  # an expiry found now is kept
        raise HTTPException(409, f"This session has ended; no more answers are taken. {step.finish.message}")
    try:
        record_answer(session, rater, study, answer)
        session.flush()
    except NotTheCurrentQuestion:
        call.refuse(rater)
        raise HTTPException(409, "That is not the question being asked now (answered already, or not yet "
                                 "reached); POST /api/tasks/next for the current one.") from None
    except IntegrityError:  # only reachable if two identical requests raced past the rater lock
        call.refuse(rater)
        raise HTTPException(409, "That answer is already stored.") from None
    step = next_step(session, rater, study)
    save(session, rater)
    session.commit()
    return json_reply(AnswerOut(accepted=True, next=step))
