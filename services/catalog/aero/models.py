"""Aerodynamic coefficient databases (one CoefficientTable each, stored as a blob)."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import JSON, CheckConstraint, Float, ForeignKey, Integer, String, Text, func
from sqlalchemy.orm import Mapped, mapped_column

from services.catalog.db import Base, UTCDateTime

AERO_STATUSES = ("queued", "running", "ready", "failed")


class AeroDatabase(Base):
    """A coefficient table of one fragment.

    ``method`` is ``newtonian`` (computed here, one job per orientation chunk and Mach number,
    ``chunks_done`` of ``chunks_total`` is the progress) or ``import`` (a validated CSV). The
    table itself (``fragmodel.aero.CoefficientTable.to_npz_bytes``) is the blob ``table_sha256``.
    """

    __tablename__ = "aero_databases"
    __table_args__ = (
        CheckConstraint("status IN ('queued', 'running', 'ready', 'failed')", name="status"),
        CheckConstraint("chunks_done >= 0 AND chunks_done <= chunks_total", name="chunks"),
        {"sqlite_autoincrement": True},  # ids are never reused (migration 0002)
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    fragment_id: Mapped[int] = mapped_column(ForeignKey("fragments.id", ondelete="CASCADE"), index=True)
    method: Mapped[str] = mapped_column(String(32))
    parameters: Mapped[dict] = mapped_column(JSON, default=dict)
    mach_list: Mapped[list] = mapped_column(JSON)
    step_deg: Mapped[float | None] = mapped_column(Float)
    n_alpha: Mapped[int | None] = mapped_column(Integer)
    n_beta: Mapped[int | None] = mapped_column(Integer)
    reference_area_m2: Mapped[float | None] = mapped_column(Float)
    reference_length_m: Mapped[float | None] = mapped_column(Float)
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    chunks_total: Mapped[int] = mapped_column(Integer, default=0)
    chunks_done: Mapped[int] = mapped_column(Integer, default=0)
    error: Mapped[str | None] = mapped_column(Text)
    input_hash: Mapped[str] = mapped_column(String(64), unique=True)
    table_sha256: Mapped[str | None] = mapped_column(ForeignKey("blobs.sha256"))
    cd_mean: Mapped[float | None] = mapped_column(Float)
    cd_min: Mapped[float | None] = mapped_column(Float)
    cd_max: Mapped[float | None] = mapped_column(Float)
    #: science warnings counted per kind: ``[{"kind": ..., "count": ..., "message": ...}]``
    warnings: Mapped[list | None] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), server_default=func.now())
    #: the name of the API key that created it (None: stored before migration 0007)
    owner_key: Mapped[str | None] = mapped_column(String(100))
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime())
