"""Studies: create and monitor (admin), and what a rater may read of one before joining."""

from fastapi import APIRouter, HTTPException
from sqlalchemy import bindparam, func, select

from exprgen_server.db import begin_write
from exprgen_server.deps import AdminDep, SessionDep
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen_server.models import RATER_STATUSES, Assignment, HumanImage, Rater, Response, Stimulus, Study
from exprgen_server.schemas import Monitor, StimulusOut, StudyCreate, StudyOut, StudyPublic

router = APIRouter(prefix="/studies", tags=["studies"])


def get_study(session, study_id: int) -> Study:
    study = session.get(Study, study_id)
    if study is None:
        raise HTTPException(404, f"No study {study_id}.")
    return study


def stimuli_out(session, study_id: int) -> list[StimulusOut]:
    completed = (
        select(Assignment.stimulus_id, func.count().label("n"))
        .join(Rater, Rater.id == Assignment.rater_id)
        .where(Assignment.completed_at.is_not(None), Rater.status != "screened_out")
        .group_by(Assignment.stimulus_id)
        .subquery()
    )
    rows = session.execute(
        select(Stimulus, HumanImage.known_label, func.coalesce(completed.c.n, 0).label("completed"))
        .join(HumanImage, HumanImage.id == Stimulus.human_image_id)
        .outerjoin(completed, completed.c.stimulus_id == Stimulus.id)
        .where(Stimulus.study_id == study_id)
        .order_by(Stimulus.id)
    ).all()
    return [
        StimulusOut(id=s.id, human_image_id=s.human_image_id, character=s.character, method=s.method,
                    known_label=label, assigned_count=s.assigned_count, completed_count=done)
        for s, label, done in rows
    ]


@router.post("", status_code=201, response_model=StudyOut)
def create_study(body: StudyCreate, session: SessionDep, _admin: AdminDep) -> Study:
    begin_write(session)
    study = Study(**body.model_dump(exclude={"attention_checks"}),
                  attention_checks=[check.model_dump() for check in body.attention_checks])
    session.add(study)
    session.commit()
    return study


@router.get("/{study_id}", response_model=Monitor)
def monitor_study(study_id: int, session: SessionDep, _admin: AdminDep) -> Monitor:
    study = get_study(session, study_id)
    stimuli = stimuli_out(session, study_id)
    statuses = dict(session.execute(
        select(Rater.status, func.count()).where(Rater.study_id == study_id).group_by(Rater.status)
    ).all())
    responses = session.scalar(
        select(func.count()).select_from(Response).join(Rater, Rater.id == Response.rater_id)
        .where(Rater.study_id == study_id)
    )
    return Monitor(
        study=StudyOut.model_validate(study, from_attributes=True),
        stimuli=stimuli,
        raters={status: statuses.get(status, 0) for status in RATER_STATUSES},
        responses=responses,
        ratings_needed=len(stimuli) * study.ratings_per_stimulus,
        ratings_completed=sum(min(s.completed_count, study.ratings_per_stimulus) for s in stimuli),
    )


PUBLIC_STUDY = select(Study.id, Study.title, Study.instructions, Study.consent_text).where(
    Study.id == bindparam("study_id"))


def read_public_study(session, study_id: int) -> StudyPublic:
    """What a rater may read of the study (a 404 if there is none), in one query: every session start reads it."""
    row = session.execute(PUBLIC_STUDY, {"study_id": study_id}).one_or_none()
    if row is None:
        raise HTTPException(404, f"No study {study_id}.")
    return StudyPublic(**row._mapping, expressions=list(EXPRESSIONS))


@router.get("/{study_id}/public", response_model=StudyPublic)
def public_study(study_id: int, session: SessionDep) -> StudyPublic:
    return read_public_study(session, study_id)
