"""Stimuli: an admin uploads one human image (with its consent record and known label, if any) and the
characters' renders and rigs made from it, one stimulus per (character, method). Everything is checked
before anything is stored: a bad field is a 422 naming it, and nothing of that upload is kept. A picture the
study holds already (the same pixels, whatever the file's encoding or metadata) is a 409 naming it."""

from functools import partial
from typing import Annotated

from anyio import to_thread
from fastapi import APIRouter, File, HTTPException, Request
from fastapi.concurrency import run_in_threadpool
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from exprgen_server.characters import character_parameters
from exprgen_server.config import Settings
from exprgen_server.db import begin_write
from exprgen_server.deps import AdminDep, SessionDep, SettingsDep
from exprgen_core.vocabulary import EXPRESSIONS
from exprgen_server.models import HumanImage, Image, Stimulus, Study
from exprgen_server.routes.studies import get_study, stimuli_out
from exprgen_server.schemas import UPLOAD_ENCODING, RowId, StimulusUpload, UploadOut, errors
from exprgen_server.uploads import CheckedImage, UploadRejected, check_image

router = APIRouter(prefix="/studies/{study_id}/stimuli", tags=["stimuli"],
                   responses=errors(400, 401, 403, 404, 409, 413, 422))


def invalid(field: str, message: str) -> HTTPException:
    return HTTPException(422, [{"loc": ["body", field], "msg": message, "type": "value_error"}])


def already_stored(session: Session, study_id: int, pixel_sha256: str) -> HTTPException | None:
    """The 409 for a picture this study holds already, naming where it came from; None when it is new."""
    earlier = session.scalars(select(HumanImage).where(
        HumanImage.study_id == study_id, HumanImage.pixel_sha256 == pixel_sha256)).one_or_none()
    if earlier is None:
        return None
    return HTTPException(409, f"This picture is in study {study_id} already, as human image {earlier.id} "
                              f"(source {earlier.source!r}); nothing was stored.")


@router.post("", status_code=201, response_model=UploadOut,
             openapi_extra={"requestBody": {"content": {"multipart/form-data": {"encoding": UPLOAD_ENCODING}}}})
async def upload_stimuli(
    study_id: RowId,
    # File(), not Form(): FastAPI documents a Form() model as urlencoded, and this form holds files.
    upload: Annotated[StimulusUpload, File()],
    session: SessionDep,
    settings: SettingsDep,
    _admin: AdminDep,
    request: Request,
) -> UploadOut:
    # The study is looked up first (a missing or closed one is refused before any image is decoded); the images
    # are checked on the upload threads (main.UPLOAD_CHECK_THREADS), not on the thread that runs the raters'
    # requests: decoding a large picture takes a few hundred milliseconds, and Pillow lets go of the GIL meanwhile.
    study = await run_in_threadpool(open_study, session, study_id)
    human, render_images = await to_thread.run_sync(partial(check_upload, upload, settings),
                                                    limiter=request.app.state.upload_checks)
    return await run_in_threadpool(store_upload, session, study, upload, human, render_images)


def open_study(session: Session, study_id: int) -> Study:
    study = get_study(session, study_id)
    if study.status == "closed":
        raise HTTPException(409, f"Study {study_id} is closed: it takes no new stimuli. Open it again first "
                                 f"(`exprgen study open {study_id}`, or PATCH it with status open).")
    return study


def check_upload(upload: StimulusUpload, settings: Settings) -> tuple[CheckedImage, list[CheckedImage]]:
    """The upload's fields checked against the manifest, and its images decoded and checked (else a 422)."""
    if upload.known_label is not None and upload.known_label not in EXPRESSIONS:
        raise invalid("known_label", f"{upload.known_label!r} is not one of {', '.join(EXPRESSIONS)}")
    infos, renders = upload.render_info.root, upload.renders
    if len(infos) != len(renders):
        raise invalid("render_info", f"{len(infos)} entries for {len(renders)} renders: give one per render")
    pairs = [(info.character, info.method) for info in infos]
    if len(set(pairs)) != len(pairs):
        raise invalid("render_info", "a (character, method) pair appears twice")
    parameters = character_parameters(settings.models_dir)
    for index, info in enumerate(infos):
        if info.character not in parameters:
            raise invalid("render_info", f"entry {index}: no character {info.character!r} in the manifest "
                                         f"(known: {', '.join(sorted(parameters))})")
        unknown = sorted(set(info.rig) - parameters[info.character])
        if unknown:
            raise invalid("render_info", f"entry {index}: {info.character} has no rig parameter "
                                         f"{', '.join(unknown)}")
    limits = {"max_bytes": settings.upload_max_bytes, "max_pixels": settings.upload_max_pixels}
    try:
        human = check_image(upload.human_image, "human_image", **limits)
        return human, [check_image(render, f"renders[{i}]", **limits) for i, render in enumerate(renders)]
    except UploadRejected as error:
        field, _, message = str(error).partition(": ")
        raise invalid(field, message) from None


def store_upload(session: Session, study: Study, upload: StimulusUpload, human: CheckedImage,
                 render_images: list[CheckedImage]) -> UploadOut:
    """Store the checked upload in one writing transaction: nothing of it if the picture is there already."""
    begin_write(session)
    if duplicate := already_stored(session, study.id, human.pixel_sha256):
        session.rollback()
        raise duplicate

    def store(image: CheckedImage) -> Image:
        row = Image(study_id=study.id, media_type=image.media_type, width=image.width, height=image.height,
                    sha256=image.sha256, data=image.data)
        session.add(row)
        return row

    human_row = HumanImage(study_id=study.id, image=store(human), pixel_sha256=human.pixel_sha256,
                           known_label=upload.known_label, source=upload.source,
                           consent=upload.consent.model_dump(mode="json"))
    session.add(human_row)
    for info, image in zip(upload.render_info.root, render_images):
        session.add(Stimulus(study_id=study.id, human_image=human_row, character=info.character,
                             method=info.method, render_image=store(image), rig=info.rig, assigned_count=0))
    try:
        session.commit()
    except IntegrityError:  # the same picture, uploaded at the same moment by another request
        session.rollback()
        duplicate = already_stored(session, study.id, human.pixel_sha256)
        raise duplicate or HTTPException(409, "A conflicting upload was stored first; nothing was stored.") from None
    stimuli = [s for s in stimuli_out(session, study.id) if s.human_image_id == human_row.id]
    return UploadOut(human_image_id=human_row.id, stimuli=stimuli)
