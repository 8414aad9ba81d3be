"""The rating studies' tables (SQLAlchemy 2 declarative). Alembic's migrations in `migrations/` create them.

A study has human images (each with the consent its subject gave) and stimuli: one human image with, for one
character and one method, the character's render and rig. Raters join a study through a platform link; each
gets assignments (one stimulus each, never the same stimulus twice: a unique constraint) and answers three
questions per assignment. Images are stored in the database so that several server workers over one
PostgreSQL serve the same files.
"""

from datetime import datetime, timezone

from sqlalchemy import (
    JSON,
    BigInteger,
    CheckConstraint,
    DateTime,
    Double,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

RATER_STATUSES = ("active", "completed", "screened_out", "expired")
STUDY_STATUSES = ("open", "paused", "closed")
"""open: raters join and answer; paused: no new sessions, running ones go on to their end; closed: no new
sessions and no more answers (what is stored stays, for the results and exports)."""
QUESTIONS = ("character_label", "human_label", "closeness")
"""Asked in this order per assignment: the character's expression first, while the human face is not in view
(so the answer is not primed), then the human's, then closeness with both shown."""


def utc_now() -> datetime:
    return datetime.now(timezone.utc)


def as_utc(moment: datetime) -> datetime:
    """SQLite gives back naive datetimes (stored as UTC); PostgreSQL gives aware ones."""
    return moment if moment.tzinfo is not None else moment.replace(tzinfo=timezone.utc)


class Base(DeclarativeBase):
    pass


class Study(Base):
    __tablename__ = "studies"
    __table_args__ = (CheckConstraint("status IN ('open', 'paused', 'closed')", name="ck_studies_status"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    title: Mapped[str] = mapped_column(String(200))
    instructions: Mapped[str] = mapped_column(Text)
    consent_text: Mapped[str] = mapped_column(Text)
    ratings_per_stimulus: Mapped[int] = mapped_column(Integer)
    stimuli_per_rater: Mapped[int] = mapped_column(Integer)
    attention_check_every: Mapped[int] = mapped_column(Integer)
    attention_failures_allowed: Mapped[int] = mapped_column(Integer)
    attention_checks: Mapped[list] = mapped_column(JSON)  # [{"prompt": str, "answer": expression}]
    completion_code: Mapped[str] = mapped_column(String(64))
    # A session with no request for this long expires: its open stimulus goes back to the pool.
    session_timeout_minutes: Mapped[int] = mapped_column(Integer, default=60)
    status: Mapped[str] = mapped_column(String(10), default="open", server_default="open")  # STUDY_STATUSES
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)

    stimuli: Mapped[list["Stimulus"]] = relationship(back_populates="study", cascade="all, delete-orphan")


class Image(Base):
    """An uploaded picture (a human face or a character's render), checked to be a real PNG, JPEG or WebP."""

    __tablename__ = "images"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    media_type: Mapped[str] = mapped_column(String(20))
    width: Mapped[int] = mapped_column(Integer)
    height: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64))
    data: Mapped[bytes] = mapped_column(LargeBinary)


class HumanImage(Base):
    __tablename__ = "human_images"
    __table_args__ = (UniqueConstraint("study_id", "pixel_sha256", name="uq_human_images_study_id_pixel_sha256"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    image_id: Mapped[int] = mapped_column(ForeignKey("images.id", ondelete="CASCADE"))
    # uploads.pixel_digest: the same picture uploaded twice to a study, even saved again with other metadata, is
    # refused. NULL only for copies a study held before migration 0002 added the check.
    pixel_sha256: Mapped[str | None] = mapped_column(String(64))
    known_label: Mapped[str | None] = mapped_column(String(20))
    source: Mapped[str] = mapped_column(String(200))
    consent: Mapped[dict] = mapped_column(JSON)  # {"subject", "given_at", "scope", "document"}
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)

    image: Mapped[Image] = relationship()


class Stimulus(Base):
    __tablename__ = "stimuli"
    __table_args__ = (
        UniqueConstraint("human_image_id", "character", "method"),
        CheckConstraint("assigned_count >= 0"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    human_image_id: Mapped[int] = mapped_column(ForeignKey("human_images.id", ondelete="CASCADE"))
    character: Mapped[str] = mapped_column(String(64))
    method: Mapped[str] = mapped_column(String(20))
    render_image_id: Mapped[int] = mapped_column(ForeignKey("images.id", ondelete="CASCADE"))
    rig: Mapped[dict] = mapped_column(JSON)
    # Assignments handed out and not released: the balancing key, raised only while below the plan's
    # ratings_per_stimulus by one conditional UPDATE (atomic on SQLite and PostgreSQL alike).
    assigned_count: Mapped[int] = mapped_column(Integer, default=0)

    study: Mapped[Study] = relationship(back_populates="stimuli")
    human_image: Mapped[HumanImage] = relationship()
    render_image: Mapped[Image] = relationship()


class Rater(Base):
    """A rater's session. Where they stand (the open assignment, how many of its questions are answered, the
    stimuli and attention checks done) is kept on this row, updated in the transaction that changes it, so the
    next question is found from the one row the request locks anyway."""

    __tablename__ = "raters"
    __table_args__ = (
        UniqueConstraint("study_id", "platform", "platform_rater_id"),
        Index("ix_raters_study_status_seen", "study_id", "status", "last_seen_at"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    platform: Mapped[str] = mapped_column(String(20))  # prolific, mturk, direct
    platform_rater_id: Mapped[str] = mapped_column(String(100))
    platform_params: Mapped[dict] = mapped_column(JSON)
    # Ties in assignment go in this rater's own random order of the stimuli, a permutation drawn from the
    # seed (ratings.order_key); stimuli added after the rater started take random places in it too.
    order_seed: Mapped[int] = mapped_column(BigInteger)
    status: Mapped[str] = mapped_column(String(20), default="active")  # one of RATER_STATUSES
    open_assignment_id: Mapped[int | None] = mapped_column(Integer)  # the stimulus being rated now
    open_answered: Mapped[int] = mapped_column(Integer, default=0)  # its QUESTIONS answered, in order
    stimuli_done: Mapped[int] = mapped_column(Integer, default=0)
    checks_done: Mapped[int] = mapped_column(Integer, default=0)
    checks_failed: Mapped[int] = mapped_column(Integer, default=0)
    consented_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)
    last_seen_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    # The rater's own request bucket (ratelimit.py): its tokens when last counted, and when (seconds since the
    # epoch). NULL until their first request: a full bucket.
    rate_tokens: Mapped[float | None] = mapped_column(Double)
    rate_counted_at: Mapped[float | None] = mapped_column(Double)


class RateBucket(Base):
    """A request bucket per client address (ratelimit.py), keyed `<budget>:<address>`. Rows a minute old are
    deleted: an address is kept only while it is being counted, and is in no export."""

    __tablename__ = "rate_buckets"

    key: Mapped[str] = mapped_column(String(120), primary_key=True)
    tokens: Mapped[float] = mapped_column(Double)
    counted_at: Mapped[float] = mapped_column(Double, index=True)  # seconds since the epoch


class Assignment(Base):
    __tablename__ = "assignments"
    __table_args__ = (UniqueConstraint("rater_id", "stimulus_id"), UniqueConstraint("rater_id", "position"))

    id: Mapped[int] = mapped_column(primary_key=True)
    rater_id: Mapped[int] = mapped_column(ForeignKey("raters.id", ondelete="CASCADE"), index=True)
    stimulus_id: Mapped[int] = mapped_column(ForeignKey("stimuli.id", ondelete="CASCADE"), index=True)
    position: Mapped[int] = mapped_column(Integer)  # 0, 1, ... in the order the rater saw them
    assigned_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)
    completed_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))

    stimulus: Mapped[Stimulus] = relationship()


class Response(Base):
    __tablename__ = "responses"
    __table_args__ = (
        UniqueConstraint("rater_id", "idempotency_key"),
        UniqueConstraint("assignment_id", "question"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    rater_id: Mapped[int] = mapped_column(ForeignKey("raters.id", ondelete="CASCADE"), index=True)
    assignment_id: Mapped[int] = mapped_column(ForeignKey("assignments.id", ondelete="CASCADE"))
    question: Mapped[str] = mapped_column(String(20))
    label: Mapped[str | None] = mapped_column(String(20))
    closeness: Mapped[int | None] = mapped_column(Integer)
    idempotency_key: Mapped[str] = mapped_column(String(64))
    answered_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)


class AttentionCheckOutcome(Base):
    __tablename__ = "attention_check_outcomes"
    __table_args__ = (UniqueConstraint("rater_id", "check_index"), UniqueConstraint("rater_id", "idempotency_key"))

    id: Mapped[int] = mapped_column(primary_key=True)
    rater_id: Mapped[int] = mapped_column(ForeignKey("raters.id", ondelete="CASCADE"), index=True)
    check_index: Mapped[int] = mapped_column(Integer)
    answer: Mapped[str] = mapped_column(String(20))
    passed: Mapped[bool] = mapped_column()
    idempotency_key: Mapped[str] = mapped_column(String(64))
    answered_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utc_now)
