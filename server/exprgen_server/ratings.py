"""A rater's way through a study: which question comes next, balanced assignment, answers, the ending.

Per stimulus a rater answers QUESTIONS in order. After every `attention_check_every` finished stimuli the next
of the study's attention checks comes. A rater who fails more than `attention_failures_allowed` of them is
screened out: their session ends, their assignments are released (other raters take those stimuli) and
their answers stay stored but apart (analysis and exports leave them out or mark them).

Assignment is balanced and safe under concurrent raters:
- the rater's row is locked for the whole request (`FOR UPDATE` on PostgreSQL; on SQLite the writing
  transaction is `BEGIN IMMEDIATE`), so one rater's requests run one at a time;
- a stimulus is claimed by `UPDATE ... SET assigned_count = assigned_count + 1 WHERE assigned_count < need`,
  which one transaction at a time can win, so no stimulus gets more raters than the plan needs;
- the least-assigned stimuli come first; ties go in the rater's own random order (recorded on the rater);
- (rater, stimulus) is unique in the database: never the same stimulus twice to one rater.
"""

from dataclasses import dataclass

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from exprgen_server.db import begin_write
from exprgen_server.models import (
    EXPRESSIONS,
    QUESTIONS,
    Assignment,
    AttentionCheckOutcome,
    Rater,
    Response,
    Stimulus,
    Study,
    utc_now,
)
from exprgen_server.schemas import AnswerIn, Finish, NextOut, Progress, Task

PROMPTS = {
    "character_label": "Which expression does the character show?",
    "human_label": "Which expression does the person show?",
    "closeness": "How close is the character's expression to the person's? 1: not at all, 5: the same.",
}
IMAGES = {"character_label": ("character",), "human_label": ("human",), "closeness": ("human", "character")}
COMPLETED_MESSAGE = "Thank you! You have finished this study."
SCREENED_OUT_MESSAGE = (
    "Thank you for your time. Some answers did not follow the instructions of the check questions, so this "
    "session has ended here. Please return the study on your platform; you will not be penalised by us."
)


class NotTheCurrentQuestion(Exception):
    """An answer to something other than the question being asked now."""


@dataclass
class Position:
    """Where a rater stands: the open assignment (if any), how many stimuli and checks are done."""

    open_assignment: Assignment | None
    answered: set[str]
    stimuli_done: int
    checks_done: int
    checks_failed: int


def lock_rater(session: Session, rater_id: int) -> Rater:
    """Start a writing transaction holding the rater's row (re-read, so nothing stale is kept)."""
    begin_write(session)
    statement = select(Rater).where(Rater.id == rater_id).with_for_update()
    return session.scalars(statement.execution_options(populate_existing=True)).one()


def locate(session: Session, rater: Rater) -> Position:
    open_assignment = session.scalars(
        select(Assignment).where(Assignment.rater_id == rater.id, Assignment.completed_at.is_(None))
    ).one_or_none()
    answered = set()
    if open_assignment is not None:
        answered = set(session.scalars(select(Response.question).where(Response.assignment_id == open_assignment.id)))
    stimuli_done = session.scalar(
        select(func.count()).where(Assignment.rater_id == rater.id, Assignment.completed_at.is_not(None))
    )
    outcomes = session.execute(select(AttentionCheckOutcome.passed).where(AttentionCheckOutcome.rater_id == rater.id))
    passed = [row.passed for row in outcomes]
    return Position(open_assignment, answered, stimuli_done, len(passed), passed.count(False))


def planned_stimuli(session: Session, study: Study) -> int:
    available = session.scalar(select(func.count()).where(Stimulus.study_id == study.id))
    return min(study.stimuli_per_rater, available)


def planned_checks(study: Study, stimuli: int) -> int:
    return min(len(study.attention_checks), stimuli // study.attention_check_every)


def progress(session: Session, study: Study, position: Position) -> Progress:
    stimuli = planned_stimuli(session, study)
    done = position.stimuli_done * len(QUESTIONS) + len(position.answered) + position.checks_done
    total = max(stimuli * len(QUESTIONS) + planned_checks(study, stimuli), done)
    return Progress(done=done, total=total)


def pending_task(study: Study, position: Position) -> Task | None:
    """The question being asked now, if one is: the open assignment's next question, or a due check."""
    if position.open_assignment is not None:
        question = next(q for q in QUESTIONS if q not in position.answered)
        assignment_id = position.open_assignment.id
        return Task(
            kind=question,
            assignment_id=assignment_id,
            prompt=PROMPTS[question],
            images={role: f"/api/tasks/{assignment_id}/images/{role}" for role in IMAGES[question]},
            options=list(range(1, 6)) if question == "closeness" else list(EXPRESSIONS),
        )
    due = position.checks_done < len(study.attention_checks) and (
        position.stimuli_done >= (position.checks_done + 1) * study.attention_check_every
    )
    if due:
        check = study.attention_checks[position.checks_done]
        return Task(kind="attention", check_index=position.checks_done, prompt=check["prompt"], images={},
                    options=list(EXPRESSIONS))
    return None


def claim_stimulus(session: Session, study: Study, rater: Rater, position: Position) -> Assignment | None:
    taken = select(Assignment.stimulus_id).where(Assignment.rater_id == rater.id)
    candidates = session.execute(
        select(Stimulus.id, Stimulus.assigned_count).where(
            Stimulus.study_id == study.id,
            Stimulus.assigned_count < study.ratings_per_stimulus,
            Stimulus.id.not_in(taken),
        )
    ).all()
    order = {stimulus_id: index for index, stimulus_id in enumerate(rater.stimulus_order)}
    candidates.sort(key=lambda row: (row.assigned_count, order.get(row.id, len(order)), row.id))
    for candidate in candidates:
        claimed = session.execute(
            update(Stimulus)
            .where(Stimulus.id == candidate.id, Stimulus.assigned_count < study.ratings_per_stimulus)
            .values(assigned_count=Stimulus.assigned_count + 1)
        )
        if claimed.rowcount == 1:
            position_in_order = session.scalar(select(func.count()).where(Assignment.rater_id == rater.id))
            assignment = Assignment(rater_id=rater.id, stimulus_id=candidate.id, position=position_in_order)
            session.add(assignment)
            session.flush()
            return assignment
    return None


def release_assignments(session: Session, rater: Rater) -> None:
    """Give the rater's stimuli back to the pool (a screened-out or deleted rater's ratings do not count)."""
    stimulus_ids = list(session.scalars(select(Assignment.stimulus_id).where(Assignment.rater_id == rater.id)))
    if stimulus_ids:
        session.execute(
            update(Stimulus).where(Stimulus.id.in_(stimulus_ids)).values(assigned_count=Stimulus.assigned_count - 1)
        )


def finish(rater: Rater, study: Study) -> Finish:
    if rater.status == "screened_out":
        return Finish(status="screened_out", message=SCREENED_OUT_MESSAGE, completion_code=None, redirect=None)
    params = rater.platform_params
    redirect = None
    if rater.platform == "prolific":
        url = f"https://app.prolific.com/submissions/complete?cc={study.completion_code}"
        redirect = {"url": url, "method": "GET", "fields": {}}
    elif rater.platform == "mturk":
        url = f"{params['turkSubmitTo'].rstrip('/')}/mturk/externalSubmit"
        fields = {"assignmentId": params["assignmentId"], "completionCode": study.completion_code}
        redirect = {"url": url, "method": "POST", "fields": fields}
    return Finish(status="completed", message=COMPLETED_MESSAGE, completion_code=study.completion_code,
                  redirect=redirect)


def next_step(session: Session, rater: Rater, study: Study) -> NextOut:
    """The next question, claiming a new stimulus when none is open; or the ending. The caller commits."""
    position = locate(session, rater)
    if rater.status == "active":
        task = pending_task(study, position)
        if task is None and position.stimuli_done < study.stimuli_per_rater:
            assignment = claim_stimulus(session, study, rater, position)
            if assignment is not None:
                position.open_assignment = assignment
                task = pending_task(study, position)
        if task is not None:
            return NextOut(task=task, progress=progress(session, study, position), finish=None)
        rater.status = "completed"
        rater.finished_at = utc_now()
    return NextOut(task=None, progress=progress(session, study, position), finish=finish(rater, study))


def record_answer(session: Session, rater: Rater, study: Study, answer: AnswerIn) -> None:
    """Store an answer to the question being asked now (else NotTheCurrentQuestion). The caller commits."""
    position = locate(session, rater)
    task = pending_task(study, position) if rater.status == "active" else None
    if task is None or (task.kind, task.assignment_id, task.check_index) != (
        answer.kind, answer.assignment_id, answer.check_index
    ):
        raise NotTheCurrentQuestion
    if answer.kind == "attention":
        passed = answer.label == study.attention_checks[answer.check_index]["answer"]
        session.add(AttentionCheckOutcome(rater_id=rater.id, check_index=answer.check_index, answer=answer.label,
                                          passed=passed, idempotency_key=answer.idempotency_key))
        if not passed and position.checks_failed + 1 > study.attention_failures_allowed:
            rater.status = "screened_out"
            rater.finished_at = utc_now()
            release_assignments(session, rater)
        return
    session.add(Response(rater_id=rater.id, assignment_id=answer.assignment_id, question=answer.kind,
                         label=answer.label, closeness=answer.closeness, idempotency_key=answer.idempotency_key))
    if len(position.answered) + 1 == len(QUESTIONS):
        position.open_assignment.completed_at = utc_now()


def stored_answer(session: Session, rater: Rater, key: str) -> AnswerIn | None:
    """The answer stored earlier under this idempotency key, if any."""
    response = session.scalars(
        select(Response).where(Response.rater_id == rater.id, Response.idempotency_key == key)
    ).one_or_none()
    if response is not None:
        return AnswerIn(idempotency_key=key, kind=response.question, assignment_id=response.assignment_id,
                        label=response.label, closeness=response.closeness)
    outcome = session.scalars(
        select(AttentionCheckOutcome).where(
            AttentionCheckOutcome.rater_id == rater.id, AttentionCheckOutcome.idempotency_key == key
        )
    ).one_or_none()
    if outcome is not None:
        return AnswerIn(idempotency_key=key, kind="attention", check_index=outcome.check_index, label=outcome.answer)
    return None
