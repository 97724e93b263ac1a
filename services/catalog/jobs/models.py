"""Jobs: one row per unit of queued work. PostgreSQL is the source of truth for their state."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import JSON, CheckConstraint, ForeignKey, Integer, String, Text, func
from sqlalchemy.orm import Mapped, mapped_column

from services.catalog.db import Base, UTCDateTime

JOB_KINDS = (
    "aero_chunk",
    "aero_assemble",
    "ensemble_batch",
    "cfd_mesh",
    "cfd_orientation",
    "hazard_prepare",
    "hazard_batch",
    "hazard_assemble",
)
#: the check constraint on ``jobs.kind`` (migration 0006)
KIND_CHECK = "kind IN ({})".format(", ".join(f"'{k}'" for k in JOB_KINDS))
JOB_STATUSES = ("queued", "running", "done", "failed")


class Job(Base):
    """A unit of work, claimed with a lease (``lease_until``) and finished exactly once.

    ``input_hash`` is unique: enqueuing the same work twice finds the existing job. ``payload``
    holds the small parameters (chunk index, member range); ``result_sha256`` a chunk's result
    blob when the result is an array.
    """

    __tablename__ = "jobs"
    __table_args__ = (
        CheckConstraint("status IN ('queued', 'running', 'done', 'failed')", name="status"),
        CheckConstraint(KIND_CHECK, name="kind"),
        {"sqlite_autoincrement": True},  # ids are never reused (migration 0002)
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(32))
    input_hash: Mapped[str] = mapped_column(String(64), unique=True)
    aero_database_id: Mapped[int | None] = mapped_column(
        ForeignKey("aero_databases.id", ondelete="CASCADE"), index=True
    )
    ensemble_id: Mapped[int | None] = mapped_column(
        ForeignKey("ensembles.id", ondelete="CASCADE"), index=True
    )
    hazard_study_id: Mapped[int | None] = mapped_column(
        ForeignKey("hazard_studies.id", ondelete="CASCADE"), index=True
    )
    payload: Mapped[dict] = mapped_column(JSON, default=dict)
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    lease_until: Mapped[datetime | None] = mapped_column(UTCDateTime())
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: ``host:pid:start`` of the process holding the lease (an embedded restart takes over at once)
    owner: Mapped[str | None] = mapped_column(String(200))
    #: last publish to a runner or broker (None: never sent)
    submitted_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: backoff after a transient failure: not claimed or published before this
    not_before: Mapped[datetime | None] = mapped_column(UTCDateTime())
    #: start of the current attempt
    claimed_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    error: Mapped[str | None] = mapped_column(Text)
    result_sha256: Mapped[str | None] = mapped_column(ForeignKey("blobs.sha256"))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), server_default=func.now())
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
