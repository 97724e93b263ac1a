"""Hazard studies (a detonation's fragments flown to the ground, issue 24) and their batches.

A study's members are flown in batches; each batch's members are ONE row here (their
:class:`fragmodel.hazard.result.HazardMembers`, crossings of every range sphere included, as an
.npz blob): a study of 10^5 members with 73 spheres has ~4 x 10^7 crossing values, which would be
10^7 rows as one row per member and sphere. ``(study_id, start)`` is unique, so a batch run twice
(a worker killed after its commit, a redelivered message) lands once.
"""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import (
    JSON,
    BigInteger,
    CheckConstraint,
    Float,
    ForeignKey,
    Integer,
    String,
    Text,
    UniqueConstraint,
    func,
)
from sqlalchemy.orm import Mapped, mapped_column

from services.catalog.db import Base, UTCDateTime


class HazardStudy(Base):
    """A hazard study: ``spec`` is the canonical description (``HazardConfig.to_dict()``, the
    ``fragmodel hazard`` TOML's tree with its defaults filled).

    ``n_requested`` grows with ``extend`` (``spec.ensemble.n`` stays what was asked first: it is
    part of the input hash). ``shapes`` is set by the study's first job (``hazard_prepare``): each
    shape's description for hazard.json and the blob of the coefficient table it flies.
    ``summary`` is hazard.json of the members ``[0, summary_n)``; ``outputs`` maps the files of
    ``fragmodel hazard`` (hazard.json, hazard.nc, members.parquet, ..., the figures) to blobs.
    """

    __tablename__ = "hazard_studies"
    __table_args__ = (
        CheckConstraint("status IN ('queued', 'running', 'done', 'failed')", name="status"),
        CheckConstraint("n_requested > 0 AND n_done >= 0 AND n_done <= n_requested", name="counts"),
        {"sqlite_autoincrement": True},
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    spec: Mapped[dict] = mapped_column(JSON)
    seed: Mapped[int] = mapped_column(BigInteger)
    n_requested: Mapped[int] = mapped_column(Integer)
    n_done: Mapped[int] = mapped_column(Integer, default=0)
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    error: Mapped[str | None] = mapped_column(Text)
    input_hash: Mapped[str] = mapped_column(String(64), unique=True)
    compute_time_s: Mapped[float] = mapped_column(Float, default=0.0)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), server_default=func.now(), index=True)
    #: the name of the API key that created it (None: stored before migration 0007)
    owner_key: Mapped[str | None] = mapped_column(String(100))
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
    shapes: Mapped[list | None] = mapped_column(JSON)
    summary: Mapped[dict | None] = mapped_column(JSON)
    summary_n: Mapped[int | None] = mapped_column(Integer)
    outputs: Mapped[dict | None] = mapped_column(JSON)
    #: the summary's hazardous fragment distance (m; None when not reached or not done): a column
    #: to list and rank by
    hfd_m: Mapped[float | None] = mapped_column(Float)
    warnings: Mapped[list | None] = mapped_column(JSON)


class HazardBatch(Base):
    """The members ``[start, stop)`` of a study, flown by one ``hazard_batch`` job."""

    __tablename__ = "hazard_batches"
    __table_args__ = (UniqueConstraint("study_id", "start"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("hazard_studies.id", ondelete="CASCADE"))
    start: Mapped[int] = mapped_column(Integer)
    stop: Mapped[int] = mapped_column(Integer)
    members_sha256: Mapped[str] = mapped_column(ForeignKey("blobs.sha256"))
    compute_time_s: Mapped[float] = mapped_column(Float, default=0.0)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), server_default=func.now())
