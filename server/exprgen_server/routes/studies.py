"""Studies: create, list, monitor, open, pause and close (admin), and what a rater may read of one before
joining."""

from urllib.parse import urlencode

from fastapi import APIRouter, HTTPException, Request
from sqlalchemy import bindparam, func, select

from exprgen_server.db import begin_write
from exprgen_server.deps import AdminDep, SessionDep
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen_server.models import RATER_STATUSES, Assignment, HumanImage, Rater, Response, Stimulus, Study
from exprgen_server.schemas import (
    RowId,
    Monitor,
    StimulusOut,
    StudyCreate,
    StudyLinks,
    StudyOut,
    StudyPublic,
    StudyStatusChange,
    StudySummary,
    errors,
)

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


def study_links(request: Request, study_id: int) -> StudyLinks:
    """The rater page's address for each platform, and the results page's, on the server as this request
    reached it."""
    base = str(request.base_url).rstrip("/")
    page = f"{base}/rate.html?study={study_id}"
    # Prolific's placeholders keep their braces and percent signs: Prolific replaces them as written.
    prolific = "&".join(f"{name}={{{{%{name}%}}}}" for name in ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID"))
    return StudyLinks(prolific=f"{page}&{prolific}", mturk=page,
                      direct=f"{page}&{urlencode({'participant': 'PARTICIPANT'})}",
                      results=f"{base}/results.html?study={study_id}")


def study_out(study: Study, request: Request) -> StudyOut:
    return StudyOut.model_validate({
        **{name: getattr(study, name) for name in StudyOut.model_fields if name != "links"},
        "links": study_links(request, study.id)})


def rating_progress(stimuli: list[StimulusOut], per_stimulus: int) -> dict[str, int]:
    """The ratings a study's plan needs and those done (a stimulus's ratings past the plan do not count)."""
    return {"ratings_needed": len(stimuli) * per_stimulus,
            "ratings_completed": sum(min(s.completed_count, per_stimulus) for s in stimuli)}


@router.post("", status_code=201, response_model=StudyOut, responses=errors(400, 401, 403, 413, 422))
def create_study(body: StudyCreate, session: SessionDep, _admin: AdminDep, request: Request) -> StudyOut:
    begin_write(session)
    study = Study(**body.model_dump(exclude={"attention_checks"}),
                  attention_checks=[check.model_dump() for check in body.attention_checks])
    session.add(study)
    session.commit()
    return study_out(study, request)


@router.get("", response_model=list[StudySummary], responses=errors(401, 403))
def list_studies(session: SessionDep, _admin: AdminDep) -> list[StudySummary]:
    """Every study, newest first, with how far its ratings have come."""
    raters = dict(session.execute(select(Rater.study_id, func.count()).group_by(Rater.study_id)).all())
    summaries = []
    for study in session.scalars(select(Study).order_by(Study.id.desc())):
        stimuli = stimuli_out(session, study.id)
        summaries.append(StudySummary(
            id=study.id, title=study.title, status=study.status, created_at=study.created_at,
            stimuli=len(stimuli), raters=raters.get(study.id, 0),
            **rating_progress(stimuli, study.ratings_per_stimulus)))
    return summaries


@router.get("/{study_id}", response_model=Monitor, responses=errors(401, 403, 404, 422))
def monitor_study(study_id: RowId, session: SessionDep, _admin: AdminDep, request: Request) -> Monitor:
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
        study=study_out(study, request),
        stimuli=stimuli,
        raters={status: statuses.get(status, 0) for status in RATER_STATUSES},
        responses=responses,
        **rating_progress(stimuli, study.ratings_per_stimulus),
    )


@router.patch("/{study_id}", response_model=StudyOut, responses=errors(400, 401, 403, 404, 413, 422))
def change_study_status(study_id: RowId, body: StudyStatusChange, session: SessionDep, _admin: AdminDep,
                        request: Request) -> StudyOut:
    """Open, pause or close the study (any of them from any other: a closed study can be opened again)."""
    begin_write(session)
    study = get_study(session, study_id)
    study.status = body.status
    session.commit()
    return study_out(study, request)


NOT_OPEN = {
    "paused": "This study is paused: it takes no new participants just now. Please try again later.",
    "closed": "This study has closed: it takes no new participants. Thank you for your interest.",
}
PUBLIC_STUDY = select(Study.id, Study.title, Study.instructions, Study.consent_text, Study.status).where(
    Study.id == bindparam("study_id"))


def read_public_study(session, study_id: int) -> StudyPublic:
    """What a rater may read of the study (a 404 if there is none), in one query: every session start reads it."""
    row = session.execute(PUBLIC_STUDY, {"study_id": study_id}).one_or_none()
    if row is None:
        raise HTTPException(404, f"No study {study_id}.")
    return StudyPublic(**row._mapping, notice=NOT_OPEN.get(row.status), expressions=list(EXPRESSIONS))


@router.get("/{study_id}/public", response_model=StudyPublic, responses=errors(404, 422))
def public_study(study_id: RowId, session: SessionDep) -> StudyPublic:
    return read_public_study(session, study_id)
