"""A rater's way through a study: which question comes next, balanced assignment, answers, the ending.

Per stimulus a rater answers QUESTIONS in order. After every `attention_check_every` finished stimuli the next
of the study's attention checks comes. A rater who fails more than `attention_failures_allowed` of them is
screened out: their session ends, their assignments are released (other raters take those stimuli) and
their answers stay stored but apart (analysis and exports leave them out or mark them).
A session with no request for the study's `session_timeout_minutes` expires: its open stimulus goes back to
the pool (its partial answers stay stored, the assignment never completes) and the rater's finished stimuli
still count. Idle sessions are expired when another rater claims a stimulus, and on the rater's own return.

Where a rater stands is kept on their row (models.Rater), so a request reads the one row it locks. The rater's
requests run here as constant Core statements on the tables, not ORM queries: they are the server's hot path
(every answer of every rater), and SQLAlchemy's ORM costs several times their database time
(benchmarks/ratings_load.py).

Assignment is balanced and safe under concurrent raters:
- the rater's row is locked for the whole request (`FOR UPDATE` on PostgreSQL; on SQLite the writing
  transaction is `BEGIN IMMEDIATE`), so one rater's requests run one at a time, and take from the rater's
  request bucket on that row one at a time (ratelimit.py);
- a stimulus is claimed by `UPDATE ... SET assigned_count = assigned_count + 1 WHERE assigned_count < need`,
  which one transaction at a time can win, so no stimulus gets more raters than the plan needs;
- the least-assigned stimuli come first; ties go in the rater's own random order (`order_key`), which places
  stimuli added after the rater started at random too; the order each rater met them is recorded
  (Assignment.position);
- (rater, stimulus) is unique in the database: never the same stimulus twice to one rater.
"""

import random
from dataclasses import dataclass, fields
from datetime import datetime, timedelta

from sqlalchemy import (
    BigInteger,
    ColumnElement,
    bindparam,
    cast,
    func,
    insert,
    literal,
    null,
    select,
    union_all,
    update,
)
from sqlalchemy.orm import Session

from exprgen_core.vocabulary import EXPRESSIONS
from exprgen_server.db import begin_write
from exprgen_server.models import (
    QUESTIONS,
    Assignment,
    AttentionCheckOutcome,
    Rater,
    Response,
    Stimulus,
    Study,
    as_utc,
    utc_now,
)
from exprgen_server.ratelimit import ADDRESS_LEFT, NOW, Budget, OverLimit, RateLimits, available
from exprgen_server.schemas import AnswerIn, Finish, NextOut, Progress, Task

PROMPTS = {
    "character_label": "Which expression does the character show?",
    "human_label": "Which expression does the person show?",
    "closeness": "How close is the character's expression to the person's? 1: not at all, 5: the same.",
}
IMAGES = {"character_label": ("character",), "human_label": ("human",), "closeness": ("human", "character")}
COMPLETED_MESSAGE = "Thank you! You have finished this study."
EXPIRED_MESSAGE = (
    "This session has expired: there was no answer for {minutes} minutes, so its questions went to other "
    "raters. Thank you for the answers you gave; please return the study on your platform."
)
SCREENED_OUT_MESSAGE = (
    "Thank you for your time. Some answers did not follow the instructions of the check questions, so this "
    "session has ended here. Please return the study on your platform; you will not be penalised by us."
)
ORDER_MODULUS = 2_147_483_647  # a prime above every stimulus id
CLAIM_BATCH = 8  # candidates fetched per try; on PostgreSQL another rater may win some of them

RATERS, STUDIES, STIMULI = Rater.__table__, Study.__table__, Stimulus.__table__
ASSIGNMENTS, RESPONSES, OUTCOMES = Assignment.__table__, Response.__table__, AttentionCheckOutcome.__table__


class NotTheCurrentQuestion(Exception):
    """An answer to something other than the question being asked now."""


class UnknownRater(Exception):
    """No rater has this token (the session was deleted, or it never existed)."""


@dataclass
class RaterState:
    """A rater's row as one request of theirs reads it; `save` writes the changes back."""

    id: int
    study_id: int
    platform: str
    platform_params: dict
    order_seed: int
    status: str
    open_assignment_id: int | None
    open_answered: int
    stimuli_done: int
    checks_done: int
    checks_failed: int
    last_seen_at: datetime
    finished_at: datetime | None
    rate_tokens: float | None
    rate_counted_at: float | None


@dataclass(frozen=True)
class StudyPlan:
    """What a rater's way through a study depends on."""

    id: int
    ratings_per_stimulus: int
    stimuli_per_rater: int
    attention_check_every: int
    attention_failures_allowed: int
    attention_checks: list
    completion_code: str
    session_timeout_minutes: int
    status: str  # models.STUDY_STATUSES
    stimuli_in_study: int  # counted when the request began


def _columns(table, record) -> list:
    return [table.c[field.name] for field in fields(record)]


SAVED = ("status", "open_assignment_id", "open_answered", "stimuli_done", "checks_done", "checks_failed",
         "last_seen_at", "finished_at", "rate_tokens", "rate_counted_at")
RATE_LEFT = available(RATERS.c.rate_tokens, RATERS.c.rate_counted_at, "rater_")
_PLAN = "plan_"  # the prefix of the StudyPlan columns in a rater's row
_RATER_ROW = (
    select(*_columns(RATERS, RaterState),
           *(STUDIES.c[field.name].label(_PLAN + field.name) for field in fields(StudyPlan)
             if field.name != "stimuli_in_study"),
           select(func.count()).where(STIMULI.c.study_id == RATERS.c.study_id).scalar_subquery()
           .label(_PLAN + "stimuli_in_study"))
    .join(STUDIES, STUDIES.c.id == RATERS.c.study_id)
    .with_for_update(of=RATERS)
)
LOCK_RATER = _RATER_ROW.where(RATERS.c.id == bindparam("rater_id"))
LOCK_RATER_BY_TOKEN = (_RATER_ROW.add_columns(RATE_LEFT.label("rate_left"), ADDRESS_LEFT.label("address_left"))
                       .where(RATERS.c.token_hash == bindparam("token_hash")))
# A refused request's count, kept after its transaction was rolled back: relative to the row as it is now, so
# a request of the rater's that ran in between keeps its own.
COUNT_REFUSED = update(RATERS).where(RATERS.c.id == bindparam("rater_id")).values(
    rate_tokens=RATE_LEFT - 1, rate_counted_at=NOW)
SAVE_RATER = update(RATERS).where(RATERS.c.id == bindparam("rater_id")).values(
    {name: bindparam(f"new_{name}") for name in SAVED})
STORED_ANSWER = union_all(
    select(RESPONSES.c.question.label("kind"), RESPONSES.c.assignment_id, null().label("check_index"),
           RESPONSES.c.label, RESPONSES.c.closeness)
    .where(RESPONSES.c.rater_id == bindparam("rater_id"), RESPONSES.c.idempotency_key == bindparam("key")),
    select(literal("attention").label("kind"), null(), OUTCOMES.c.check_index, OUTCOMES.c.answer, null())
    .where(OUTCOMES.c.rater_id == bindparam("rater_id"), OUTCOMES.c.idempotency_key == bindparam("key")),
)
RELEASE_ASSIGNMENT = update(STIMULI).where(STIMULI.c.id == select(ASSIGNMENTS.c.stimulus_id).where(
    ASSIGNMENTS.c.id == bindparam("assignment_id")).scalar_subquery()).values(
    assigned_count=STIMULI.c.assigned_count - 1)
IDLE_RATERS = select(RATERS.c.id, RATERS.c.open_assignment_id).where(
    RATERS.c.study_id == bindparam("study_id"), RATERS.c.status == "active", RATERS.c.id != bindparam("rater_id"),
    RATERS.c.last_seen_at < bindparam("cutoff")).with_for_update(skip_locked=True)
EXPIRE_RATER = update(RATERS).where(RATERS.c.id == bindparam("rater_id"), RATERS.c.status == "active").values(
    status="expired", finished_at=bindparam("now"), open_assignment_id=None, open_answered=0)
CLAIM = update(STIMULI).where(STIMULI.c.id == bindparam("stimulus_id"),
                              STIMULI.c.assigned_count < bindparam("need")).values(
    assigned_count=STIMULI.c.assigned_count + 1)
OPEN_ASSIGNMENT = insert(ASSIGNMENTS).returning(ASSIGNMENTS.c.id)
COMPLETE_ASSIGNMENT = update(ASSIGNMENTS).where(ASSIGNMENTS.c.id == bindparam("assignment_id")).values(
    completed_at=bindparam("now"))


def order_key() -> ColumnElement[int]:
    """The rank of each stimulus in a rater's random order: (id + b)^5 mod p, times a, mod p, with a and b from
    the rater's seed (`order_params`). x -> x^5 is a permutation mod p (5 and p - 1 share no factor), so no two
    stimuli tie. Computed in the query, so only the few best candidates are fetched, and for any stimulus, old
    or added later; reduced after every product, the integers stay under 2^62, exact on SQLite and PostgreSQL."""
    x = cast(STIMULI.c.id, BigInteger) + bindparam("b", type_=BigInteger)
    x2 = x * x % ORDER_MODULUS
    x4 = x2 * x2 % ORDER_MODULUS
    return (x4 * (x % ORDER_MODULUS) % ORDER_MODULUS) * bindparam("a", type_=BigInteger) % ORDER_MODULUS


def order_params(seed: int) -> dict[str, int]:
    return {"a": seed % (ORDER_MODULUS - 1) + 1, "b": (seed // ORDER_MODULUS) % (1 << 30)}


CANDIDATES = (
    select(STIMULI.c.id)
    .where(STIMULI.c.study_id == bindparam("study_id"), STIMULI.c.assigned_count < bindparam("need"),
           STIMULI.c.id.not_in(select(ASSIGNMENTS.c.stimulus_id).where(ASSIGNMENTS.c.rater_id == bindparam("rater_id"))))
    .order_by(STIMULI.c.assigned_count, order_key(), STIMULI.c.id)
    .limit(CLAIM_BATCH)
)
# Every rater's first choice is the same least-assigned stimulus, and on PostgreSQL a claim holds its row until
# it commits: the best candidate that no other claim holds, locked by this query (SKIP LOCKED), spreads claims
# made at once over rows instead of queueing them on one. SQLite has no row locks (the clause is left out):
# there it is simply the best candidate.
FREE_CANDIDATE = CANDIDATES.limit(1).with_for_update(of=STIMULI, skip_locked=True)


def draw_order_seed() -> int:
    return random.SystemRandom().randrange(1, 1 << 61)


def _rater_and_plan(row) -> tuple[RaterState, StudyPlan]:
    values = row._mapping
    return (RaterState(**{field.name: values[field.name] for field in fields(RaterState)}),
            StudyPlan(**{field.name: values[_PLAN + field.name] for field in fields(StudyPlan)}))


def lock_rater(session: Session, rater_id: int) -> RaterState:
    """Start a writing transaction holding the rater's row, and read it."""
    begin_write(session)
    return _rater_and_plan(session.execute(LOCK_RATER, {"rater_id": rater_id}).one())[0]


def save(session: Session, rater: RaterState) -> None:
    """Write the rater's changed position back (in the transaction `lock_rater` began)."""
    session.execute(SAVE_RATER, {"rater_id": rater.id, **{f"new_{name}": getattr(rater, name) for name in SAVED}})


def begin_rater_request(session: Session, token_hash: str, limits: RateLimits,
                        address: str) -> tuple[RaterState, StudyPlan]:
    """Lock the rater whose token this is for a request of theirs from `address`, in one writing transaction
    with no read before it, and read their study's plan and the buckets it counts against in the same query;
    take the request from the rater's bucket (else ratelimit.OverLimit, with nothing changed); expire their
    session if it was idle too long, else note that they were seen now. The caller saves the rater and
    commits, or ends a refused request with `refuse`. A token of no rater is UnknownRater, with the writing
    transaction left open (it has changed nothing): the caller counts it against the address in it
    (`RateLimits.take(..., begun=True)`), rather than queue for the write lock a second time."""
    begin_write(session)
    now = utc_now()
    row = session.execute(LOCK_RATER_BY_TOKEN, {"token_hash": token_hash,
                                                **limits.request_params(now.timestamp(), address)}).one_or_none()
    if row is None:
        raise UnknownRater
    try:
        limits.check(row.rate_left, row.address_left)
    except OverLimit:
        session.rollback()
        raise
    rater, study = _rater_and_plan(row)
    rater.rate_tokens, rater.rate_counted_at = row.rate_left - 1, now.timestamp()
    if rater.status == "active" and as_utc(rater.last_seen_at) < idle_cutoff(study, now):
        expire(session, rater, now)
    else:
        rater.last_seen_at = now
    return rater, study


def refuse(session: Session, rater: RaterState, budget: Budget) -> None:
    """End a request that `begin_rater_request` began and that is refused: nothing it did is kept, but it still
    counts against the rater's bucket, so requests that fail are limited as those that succeed."""
    session.rollback()
    begin_write(session)
    session.execute(COUNT_REFUSED, {"rater_id": rater.id, **budget.params(rater.rate_counted_at, "rater_")})
    session.commit()


def idle_cutoff(study: StudyPlan, now: datetime) -> datetime:
    return now - timedelta(minutes=study.session_timeout_minutes)


def expire(session: Session, rater: RaterState, now: datetime) -> None:
    """End an idle session: its open stimulus goes back to the pool. The caller holds the rater's row."""
    if rater.open_assignment_id is not None:
        session.execute(RELEASE_ASSIGNMENT, {"assignment_id": rater.open_assignment_id})
    rater.status, rater.finished_at = "expired", now
    rater.open_assignment_id, rater.open_answered = None, 0


def expire_idle_sessions(session: Session, study: StudyPlan, rater: RaterState) -> None:
    """Expire the study's other sessions idle past the timeout. Rows locked by a request of their own are
    skipped (that rater is back); on SQLite the write lock serializes everything anyway."""
    now = utc_now()
    idle = session.execute(IDLE_RATERS, {"study_id": study.id, "rater_id": rater.id,
                                         "cutoff": idle_cutoff(study, now)}).all()
    for rater_id, open_assignment_id in idle:
        if session.execute(EXPIRE_RATER, {"rater_id": rater_id, "now": now}).rowcount == 1 and open_assignment_id:
            session.execute(RELEASE_ASSIGNMENT, {"assignment_id": open_assignment_id})


def planned_stimuli(study: StudyPlan) -> int:
    return min(study.stimuli_per_rater, study.stimuli_in_study)


def planned_checks(study: StudyPlan, stimuli: int) -> int:
    return min(len(study.attention_checks), stimuli // study.attention_check_every)


def progress(study: StudyPlan, rater: RaterState) -> Progress:
    stimuli = planned_stimuli(study)
    done = rater.stimuli_done * len(QUESTIONS) + rater.open_answered + rater.checks_done
    total = max(stimuli * len(QUESTIONS) + planned_checks(study, stimuli), done)
    return Progress(done=done, total=total)


def pending_task(study: StudyPlan, rater: RaterState) -> Task | None:
    """The question being asked now, if one is: the open assignment's next question, or a due check."""
    if rater.status != "active":
        return None
    if rater.open_assignment_id is not None:
        question = QUESTIONS[rater.open_answered]
        assignment_id = rater.open_assignment_id
        return Task(
            kind=question,
            assignment_id=assignment_id,
            prompt=PROMPTS[question],
            images={role: f"/api/tasks/{assignment_id}/images/{role}" for role in IMAGES[question]},
            options=list(range(1, 6)) if question == "closeness" else list(EXPRESSIONS),
        )
    due = rater.checks_done < len(study.attention_checks) and (
        rater.stimuli_done >= (rater.checks_done + 1) * study.attention_check_every
    )
    if due:
        check = study.attention_checks[rater.checks_done]
        return Task(kind="attention", check_index=rater.checks_done, prompt=check["prompt"], images={},
                    options=list(EXPRESSIONS))
    return None


def claim_stimulus(session: Session, study: StudyPlan, rater: RaterState) -> int | None:
    """Claim the least-assigned stimulus this rater has not had (ties in their own order) and open it on the
    rater; its assignment's id, or None if none is left."""
    expire_idle_sessions(session, study, rater)
    query = {"study_id": study.id, "rater_id": rater.id, "need": study.ratings_per_stimulus,
             **order_params(rater.order_seed)}
    free = session.execute(FREE_CANDIDATE, query).scalars().all()
    # None free: every candidate is being claimed by someone else, or none is left; waiting on them tells which.
    while batch := free or session.execute(CANDIDATES, query).scalars().all():
        free = []
        for stimulus_id in batch:
            if session.execute(CLAIM, {"stimulus_id": stimulus_id, "need": study.ratings_per_stimulus}).rowcount:
                assignment_id = session.execute(OPEN_ASSIGNMENT, {
                    "rater_id": rater.id, "stimulus_id": stimulus_id, "position": rater.stimuli_done,
                    "assigned_at": utc_now()}).scalar_one()
                rater.open_assignment_id, rater.open_answered = assignment_id, 0
                return assignment_id
    return None


def release_assignments(session: Session, rater: RaterState) -> None:
    """Give the stimuli the rater holds back to the pool (a screened-out or deleted rater's ratings do not
    count): the finished ones and the open one. An unfinished one that is not open was released already (the
    session expired)."""
    held = select(Assignment.stimulus_id).where(
        Assignment.rater_id == rater.id,
        Assignment.completed_at.is_not(None) | (Assignment.id == rater.open_assignment_id),
    )
    session.execute(update(Stimulus).where(Stimulus.id.in_(held)).values(assigned_count=Stimulus.assigned_count - 1))
    rater.open_assignment_id, rater.open_answered = None, 0


def finish(rater: RaterState, study: StudyPlan) -> Finish:
    if rater.status == "screened_out":
        return Finish(status="screened_out", message=SCREENED_OUT_MESSAGE, completion_code=None, redirect=None)
    if rater.status == "expired":
        message = EXPIRED_MESSAGE.format(minutes=study.session_timeout_minutes)
        return Finish(status="expired", message=message, completion_code=None, redirect=None)
    params = rater.platform_params
    redirect = None
    if rater.platform == "prolific":
        url = f"https://app.prolific.com/submissions/complete?cc={study.completion_code}"
        redirect = {"url": url, "method": "GET", "fields": {}}
    elif rater.platform == "mturk":
        url = f"{params['turkSubmitTo'].rstrip('/')}/mturk/externalSubmit"
        form = {"assignmentId": params["assignmentId"], "completionCode": study.completion_code}
        redirect = {"url": url, "method": "POST", "fields": form}
    return Finish(status="completed", message=COMPLETED_MESSAGE, completion_code=study.completion_code,
                  redirect=redirect)


def next_step(session: Session, rater: RaterState, study: StudyPlan) -> NextOut:
    """The next question, claiming a new stimulus when none is open; or the ending. The caller saves the
    rater and commits."""
    if rater.status == "active":
        task = pending_task(study, rater)
        if task is None and rater.stimuli_done < study.stimuli_per_rater:
            if claim_stimulus(session, study, rater) is not None:
                task = pending_task(study, rater)
        if task is not None:
            return NextOut(task=task, progress=progress(study, rater), finish=None)
        rater.status = "completed"
        rater.finished_at = utc_now()
    return NextOut(task=None, progress=progress(study, rater), finish=finish(rater, study))


def record_answer(session: Session, rater: RaterState, study: StudyPlan, answer: AnswerIn) -> None:
    """Store an answer to the question being asked now (else NotTheCurrentQuestion). The caller saves the
    rater and commits."""
    task = pending_task(study, rater)
    if task is None or (task.kind, task.assignment_id, task.check_index) != (
        answer.kind, answer.assignment_id, answer.check_index
    ):
        raise NotTheCurrentQuestion
    now = utc_now()
    if answer.kind == "attention":
        passed = answer.label == study.attention_checks[answer.check_index]["answer"]
        session.execute(insert(OUTCOMES), {"rater_id": rater.id, "check_index": answer.check_index,
                                           "answer": answer.label, "passed": passed,
                                           "idempotency_key": answer.idempotency_key, "answered_at": now})
        rater.checks_done += 1
        rater.checks_failed += 0 if passed else 1
        if rater.checks_failed > study.attention_failures_allowed:
            rater.status, rater.finished_at = "screened_out", now
            release_assignments(session, rater)
        return
    session.execute(insert(RESPONSES), {"rater_id": rater.id, "assignment_id": answer.assignment_id,
                                        "question": answer.kind, "label": answer.label,
                                        "closeness": answer.closeness, "idempotency_key": answer.idempotency_key,
                                        "answered_at": now})
    rater.open_answered += 1
    if rater.open_answered == len(QUESTIONS):
        session.execute(COMPLETE_ASSIGNMENT, {"assignment_id": rater.open_assignment_id, "now": now})
        rater.open_assignment_id, rater.open_answered = None, 0
        rater.stimuli_done += 1


def stored_answer(session: Session, rater: RaterState, key: str) -> AnswerIn | None:
    """The answer stored earlier under this idempotency key, if any."""
    stored = session.execute(STORED_ANSWER, {"rater_id": rater.id, "key": key}).one_or_none()
    return None if stored is None else AnswerIn(idempotency_key=key, **stored._mapping)
