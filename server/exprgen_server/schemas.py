"""The API's request and reply bodies. Every field is bounded, so bad input is a 422 that names it. The API's
document says what each request's model takes: a value of the JSON type it gives, and a rule across fields (an
answer's fields follow its kind, say) as a `oneOf`."""

import json
from datetime import datetime, timezone
from typing import Annotated, Any, Literal

from fastapi.responses import Response
from fastapi import Path, UploadFile
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    RootModel,
    StringConstraints,
    WithJsonSchema,
    model_validator,
)
from pydantic_core import PydanticCustomError

from exprgen_core.vocabulary import EXPRESSIONS, METHODS

Expression = Literal[EXPRESSIONS]  # type: ignore[valid-type]
StudyStatus = Literal["open", "paused", "closed"]  # models.STUDY_STATUSES
Method = Literal[METHODS]  # type: ignore[valid-type]
# Stored without the whitespace around it, so it is more than whitespace (the pattern says so in the document).
ShortText = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=200, pattern=r"\S")]
LongText = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=20_000, pattern=r"\S")]
PlatformId = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_-]{1,100}$")]
MTURK_PREVIEW = "ASSIGNMENT_ID_NOT_AVAILABLE"  # Mechanical Turk's assignmentId while a worker previews
IdempotencyKey = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_-]{8,64}$")]
# A row's id in a path: a 64-bit integer, as the databases store it (a larger one is a 422, not an overflow).
RowId = Annotated[int, Path(ge=1, le=2**63 - 1)]
# A time in a reply always carries its zone: SQLite gives stored times back without one (they are UTC).
UtcTime = Annotated[datetime, AfterValidator(lambda moment: moment if moment.tzinfo else
                                             moment.replace(tzinfo=timezone.utc))]
SessionKey = Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_-]{43,128}$")]  # 256 random bits, base64url


def of_json_type(error_type: str, message: str, *types: type) -> BeforeValidator:
    """Takes a body's value only if json.loads gives it as one of `types` (exactly: a bool is no int here)."""

    def check(value: Any) -> Any:
        if type(value) not in types:
            raise PydanticCustomError(error_type, message)
        return value

    return BeforeValidator(check)


# A request's values as the JSON types the document gives them: pydantic alone would also take false or "5"
# for an integer, 1 for true, and a number of seconds for a time. In an optional or nested type, bounds go
# before the check (`Annotated[int, Field(ge=1), JSON_INTEGER] | None`): after it, pydantic would write them
# into the document as `ge`, a keyword JSON Schema does not have.
JSON_INTEGER = of_json_type("int_type", "Input should be a valid integer", int, float)
JSON_NUMBER = of_json_type("float_type", "Input should be a valid number", int, float)
Integer = Annotated[int, JSON_INTEGER]
Agreed = Annotated[Literal[True], of_json_type("bool_type", "Input should be a valid boolean", bool)]
Time = Annotated[datetime, of_json_type("datetime_type", "Input should be a valid datetime, as ISO 8601 text",
                                        str)]


def json_reply(body: BaseModel, status_code: int = 200) -> Response:
    """`body` as the JSON reply, serialized once. FastAPI would validate a returned model against the endpoint's
    `response_model` again before serializing it, a measurable share of the CPU of the raters' hot path (an
    answer, the next question). The endpoint still declares `response_model`, for the API's schema."""
    return Response(body.model_dump_json(), status_code=status_code, media_type="application/json")


class ErrorReply(BaseModel):
    """Every refusal: FastAPI's `detail`, a sentence (or, for a 422, where each problem is and what it is)."""

    detail: str | list[dict]


ERRORS = {
    400: "the body is not JSON (or not a multipart form, for an upload)",
    401: "the admin token (Authorization: Bearer) or the rater token (X-Rater-Token) is missing or wrong",
    403: "the admin API is off: the server has no EXPRGEN_ADMIN_TOKEN",
    404: "no such study, stimulus, rater or assignment",
    409: "the request conflicts with what is stored (a closed or paused study, a question not asked now, a "
         "picture the study holds already, ...)",
    413: "the body is over its route's limit (it is refused before it is read)",
    422: "a field is missing or out of its bounds",
    429: "too many requests; the Retry-After header says when to try again",
    503: "the database does not answer",
}


def errors(*statuses: int) -> dict[int, dict]:
    """An endpoint's (or a router's) refusals, for its OpenAPI `responses`."""
    return {status: {"model": ErrorReply, "description": ERRORS[status]} for status in statuses}


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


def body_variant(title: str, given: tuple[str, ...], left_out: tuple[str, ...], **fixed: dict) -> dict:
    """One entry of a body's `oneOf` in the API's document, for a rule across its fields that the model's
    validator checks: the fields this variant has (not null), those it leaves out (absent or null), and
    `fixed`, fields it has with what they must be beyond their own schema (an answer's kind, say)."""
    return {"title": title, "required": list(dict.fromkeys([*given, *fixed])),
            "properties": {name: {"not": {"type": "null"}} for name in given}
            | {name: {"type": "null"} for name in left_out} | fixed}


class AttentionCheck(Strict):
    prompt: LongText = Field(description="an instruction with an obvious answer", examples=["Please select Surprise."])
    answer: Expression = Field(description=f"the expression to pick: one of {', '.join(EXPRESSIONS)}",
                               examples=["surprise"])


class StudyCreate(Strict):
    """A study's settings (`exprgen study template` writes them as a commented TOML file)."""

    title: ShortText = Field(description="what raters see at the top of every page", examples=["Expressions pilot"])
    instructions: LongText = Field(description="shown before the first question",
                                   examples=["You will see a cartoon character, then a person. Pick the expression "
                                             "each shows, then say how close the two are."])
    consent_text: LongText = Field(description="what a rater agrees to before starting",
                                   examples=["I agree to take part in this study; my answers are stored without my "
                                             "name."])
    ratings_per_stimulus: Integer = Field(ge=1, le=1000, description="raters each stimulus needs", examples=[5])
    stimuli_per_rater: Integer = Field(ge=1, le=1000, description="stimuli each rater is shown (three questions "
                                       "each)", examples=[20])
    attention_check_every: Integer = Field(5, ge=1, le=1000, description="an attention check after every N "
                                           "stimuli")
    attention_failures_allowed: Integer = Field(0, ge=0, le=100, description="failed checks a rater may have "
                                                "before the session ends politely and their answers are kept "
                                                "apart")
    attention_checks: list[AttentionCheck] = Field(default_factory=list, max_length=100,
                                                   description="asked in this order, one every "
                                                   "attention_check_every stimuli")
    session_timeout_minutes: Integer = Field(60, ge=5, le=24 * 60, description="a session with no answer for "
                                             "this long expires and its open stimulus goes to other raters")
    completion_code: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9]{4,64}$")] = Field(
        description="the platform's completion code, shown (and sent to Prolific or MTurk) at the end",
        examples=["C0DE1234"])


class StudyLinks(BaseModel):
    """The study's rater link for each platform, with the parameters the page reads."""

    prolific: str = Field(description="Prolific's study URL: it fills in {{%PROLIFIC_PID%}}, {{%STUDY_ID%}} and "
                          "{{%SESSION_ID%}}")
    mturk: str = Field(description="Mechanical Turk's ExternalQuestion URL: MTurk appends workerId, assignmentId, "
                       "hitId and turkSubmitTo")
    direct: str = Field(description="without a platform: replace PARTICIPANT with each participant's id")
    results: str = Field(description="the results page, for the researchers (it asks for the admin token)")


class StudyOut(StudyCreate):
    id: int
    status: StudyStatus
    created_at: UtcTime
    links: StudyLinks


class StudyStatusChange(Strict):
    status: StudyStatus = Field(description="open: raters join and answer; paused: no new sessions, running ones "
                                "go on; closed: no new sessions and no more answers")


class StudySummary(BaseModel):
    """One study in the list: its settings' headline and its progress."""

    id: int
    title: str
    status: StudyStatus
    created_at: UtcTime
    stimuli: int
    raters: int = Field(description="sessions started, of every status")
    ratings_needed: int
    ratings_completed: int


class StudyPublic(BaseModel):
    """What a rater sees of a study before joining."""

    id: int
    title: str
    instructions: str
    consent_text: str
    status: StudyStatus = Field(description="open: raters may join; paused or closed: no new sessions")
    notice: str | None = Field(description="what to tell a participant when the study takes no new ones")
    expressions: list[str]


class Consent(Strict):
    """The consent of the person in a human image: who, when, to what, under which document."""

    subject: ShortText = Field(description="a pseudonymous id of the person, not their name")
    given_at: Time
    scope: ShortText = Field(description="what they agreed to, e.g. 'shown to raters in perceptual studies'")
    document: ShortText = Field(description="the consent form's name and version")


class RenderInfo(Strict):
    character: Annotated[str, StringConstraints(pattern=r"^[a-z0-9_-]{1,64}$")]
    method: Method
    rig: dict[Annotated[str, StringConstraints(min_length=1, max_length=64)],
              Annotated[float, Field(ge=0, le=1), JSON_NUMBER]] = Field(max_length=512)


MAX_RENDERS = 64  # an upload's renders, and so the entries of its render_info


class RenderInfos(RootModel[Annotated[list[RenderInfo], Field(min_length=1, max_length=MAX_RENDERS)]]):
    """What each render of an upload shows, in the renders' order."""


def json_part(max_length: int) -> BeforeValidator:
    """A multipart form field that holds its value as JSON text of at most `max_length` characters: parsed
    here, then validated as the field's type, whose schema is the field's in the API's document (with the
    part's content type, application/json, in the operation's `encoding`)."""

    def parse(text: Any) -> Any:
        if not isinstance(text, str):
            return text
        if len(text) > max_length:
            raise PydanticCustomError("string_too_long", "String should have at most {max_length} characters",
                                      {"max_length": max_length})
        try:
            return json.loads(text)
        except json.JSONDecodeError as error:
            raise ValueError(f"not JSON ({error.msg} at character {error.pos})") from None

    return BeforeValidator(parse)


class StimulusUpload(BaseModel):
    """An upload, as multipart/form-data: one human image, its consent record, and the renders made from it."""

    human_image: UploadFile = Field(description="the human face: PNG, JPEG or WebP")
    consent: Annotated[Consent, json_part(4000)] = Field(description="as JSON text of at most 4000 characters")
    source: str = Field(min_length=1, max_length=200, description="where the image comes from")
    renders: list[UploadFile] = Field(min_length=1, max_length=MAX_RENDERS,
                                      description="one render per entry of render_info, in order: PNG, JPEG or "
                                      "WebP")
    render_info: Annotated[RenderInfos, json_part(200_000)] = Field(
        description="as JSON text of at most 200,000 characters: one entry per render, each of a character the "
        "server's manifest has with rig parameters that character has, and no (character, method) twice")
    # Checked by the endpoint, for a refusal that names the expressions; the document gives them.
    known_label: Annotated[str | None, WithJsonSchema({"enum": list(EXPRESSIONS)})] = Field(
        None, description="the expression, for an image from a labelled set")


# The upload's parts that hold JSON, in OpenAPI's terms (the others are files or text).
UPLOAD_ENCODING = {name: {"contentType": "application/json"} for name in ("consent", "render_info")}


class StimulusOut(BaseModel):
    id: int
    human_image_id: int
    character: str
    method: str
    known_label: str | None
    assigned_count: int
    completed_count: int


class UploadOut(BaseModel):
    human_image_id: int
    stimuli: list[StimulusOut]


class Monitor(BaseModel):
    study: StudyOut
    stimuli: list[StimulusOut]
    raters: dict[str, int] = Field(description="how many raters by status: active, completed, screened_out, expired")
    responses: int
    ratings_needed: int
    ratings_completed: int


PROLIFIC_FIELDS = ("PROLIFIC_PID", "STUDY_ID", "SESSION_ID")
MTURK_FIELDS = ("workerId", "assignmentId", "hitId", "turkSubmitTo")


class SessionStart(Strict):
    """The query parameters a platform appends to the study link, passed on by the rater page as they came:
    those of exactly one platform, all of them (but in Mechanical Turk's preview)."""

    model_config = ConfigDict(json_schema_extra={"oneOf": [
        body_variant("Prolific", PROLIFIC_FIELDS, (*MTURK_FIELDS, "participant")),
        body_variant("Mechanical Turk", MTURK_FIELDS, (*PROLIFIC_FIELDS, "participant"),
                     assignmentId={"not": {"enum": [None, MTURK_PREVIEW]}}),
        body_variant("Mechanical Turk's preview of a HIT not yet accepted: nothing is stored", (),
                     (*PROLIFIC_FIELDS, "participant"), assignmentId={"const": MTURK_PREVIEW}),
        body_variant("without a platform", ("participant",), (*PROLIFIC_FIELDS, *MTURK_FIELDS)),
    ]})

    consent: Agreed = Field(description="the rater agreed to the consent text")
    PROLIFIC_PID: PlatformId | None = None
    STUDY_ID: PlatformId | None = None
    SESSION_ID: PlatformId | None = None
    workerId: PlatformId | None = None
    assignmentId: PlatformId | None = None
    hitId: PlatformId | None = None
    turkSubmitTo: Annotated[str, StringConstraints(pattern=r"^https://(workersandbox\.)?mturk\.com/?$")] | None = (
        None
    )
    participant: PlatformId | None = Field(None, description="a participant id for a study run without a platform")
    session_key: SessionKey | None = Field(
        None, description="a secret the page draws (32 random bytes, base64url) and becomes the rater token: "
        "sending the same start again resumes that session instead of being refused, so a start whose reply "
        "was lost can be retried. Without one the server draws the token and a retry is a 409.")

    @model_validator(mode="after")
    def _one_platform(self) -> "SessionStart":
        prolific = [getattr(self, name) for name in PROLIFIC_FIELDS]
        mturk = [getattr(self, name) for name in MTURK_FIELDS]
        given = [any(v is not None for v in group) for group in (prolific, mturk, [self.participant])]
        if sum(given) != 1:
            raise ValueError("give the parameters of exactly one platform: Prolific (PROLIFIC_PID, STUDY_ID, "
                             "SESSION_ID), Mechanical Turk (workerId, assignmentId, hitId, turkSubmitTo) "
                             "or participant")
        if given[0] and not all(v is not None for v in prolific):
            raise ValueError("Prolific needs all of PROLIFIC_PID, STUDY_ID and SESSION_ID")
        if given[1] and self.assignmentId != MTURK_PREVIEW and not all(v is not None for v in mturk):
            raise ValueError("Mechanical Turk needs all of workerId, assignmentId, hitId and turkSubmitTo")
        return self

    @property
    def platform(self) -> str:
        if self.PROLIFIC_PID is not None:
            return "prolific"
        return "mturk" if self.assignmentId is not None or self.workerId is not None else "direct"

    @property
    def preview(self) -> bool:
        """Mechanical Turk's preview of a HIT not yet accepted: the page may be shown, nothing is stored."""
        return self.assignmentId == MTURK_PREVIEW

    @property
    def platform_rater_id(self) -> str:
        return {"prolific": self.PROLIFIC_PID, "mturk": self.workerId, "direct": self.participant}[self.platform]

    def platform_params(self) -> dict[str, str]:
        return self.model_dump(exclude={"consent", "session_key"}, exclude_none=True)



class SessionOut(BaseModel):
    preview: bool
    resumed: bool = Field(False, description="true: this start was sent before, its session goes on")
    token: str | None = Field(None, description="send as X-Rater-Token with every later request")
    study: StudyPublic


class Task(BaseModel):
    """One question. `images` lists only what the question may show (no human face for the character's label)."""

    kind: Literal["character_label", "human_label", "closeness", "attention"]
    assignment_id: int | None = None
    check_index: int | None = None
    prompt: str
    images: dict[str, str] = Field(description="role (human, character) to URL")
    options: list[str] | list[int]


class Progress(BaseModel):
    done: int = Field(description="questions answered")
    total: int = Field(description="questions this rater will be asked, attention checks included")


class Finish(BaseModel):
    status: Literal["completed", "screened_out", "expired"]
    message: str
    completion_code: str | None
    redirect: dict | None = Field(None, description="{url, method, fields}: where the page sends the rater")


class NextOut(BaseModel):
    task: Task | None
    progress: Progress
    finish: Finish | None


class AnswerIn(Strict):
    """An answer to the question being asked: a stimulus's (its assignment) with a label, or for closeness a
    closeness; or an attention check's (its index) with a label."""

    model_config = ConfigDict(json_schema_extra={"oneOf": [
        body_variant("the character's or the person's expression", ("assignment_id", "label"),
                     ("check_index", "closeness"), kind={"enum": ["character_label", "human_label"]}),
        body_variant("how close the two expressions are", ("assignment_id", "closeness"), ("check_index", "label"),
                     kind={"const": "closeness"}),
        body_variant("an attention check", ("check_index", "label"), ("assignment_id", "closeness"),
                     kind={"const": "attention"}),
    ]})

    idempotency_key: IdempotencyKey = Field(description="one per answer; a retry sends the same key")
    kind: Literal["character_label", "human_label", "closeness", "attention"]
    assignment_id: Annotated[int, Field(ge=1), JSON_INTEGER] | None = None
    check_index: Annotated[int, Field(ge=0), JSON_INTEGER] | None = None
    label: Expression | None = None
    closeness: Annotated[int, Field(ge=1, le=5), JSON_INTEGER] | None = None

    @model_validator(mode="after")
    def _fits_the_kind(self) -> "AnswerIn":
        if self.kind == "attention":
            if self.check_index is None or self.assignment_id is not None:
                raise ValueError("an attention check's answer has check_index and no assignment_id")
        elif self.assignment_id is None or self.check_index is not None:
            raise ValueError(f"a {self.kind} answer has assignment_id and no check_index")
        if self.kind == "closeness":
            if self.closeness is None or self.label is not None:
                raise ValueError("a closeness answer has closeness (1-5) and no label")
        elif self.label is None or self.closeness is not None:
            raise ValueError(f"a {self.kind} answer has label (one of {', '.join(EXPRESSIONS)}) and no closeness")
        return self


class AnswerOut(BaseModel):
    accepted: bool = Field(description="true: stored now; false: the same key was stored before (a retry)")
    next: NextOut
