"""Ensembles (Monte Carlo studies of one fragment and table) and their trajectory members."""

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


class Ensemble(Base):
    """A Monte Carlo ensemble: ``spec`` is the full input (distributions, stop, options) as given.

    Member ``i`` draws from ``SeedSequence(root_seed, spawn_key=(i,))``, so growing ``n_requested``
    (``extend``) leaves members ``0..N-1`` untouched. Summary columns are refreshed every time a
    batch of members lands; ``summary`` keeps the full statistics dictionary (small).
    """

    __tablename__ = "ensembles"
    __table_args__ = (
        CheckConstraint("status IN ('queued', 'running', 'done', 'failed')", name="status"),
        CheckConstraint("n_requested > 0 AND n_done >= 0 AND n_done <= n_requested", name="counts"),
        {"sqlite_autoincrement": True},  # ids are never reused (migration 0002)
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    fragment_id: Mapped[int] = mapped_column(ForeignKey("fragments.id", ondelete="CASCADE"), index=True)
    aero_database_id: Mapped[int | None] = mapped_column(
        ForeignKey("aero_databases.id", ondelete="CASCADE"), index=True
    )
    spec: Mapped[dict] = mapped_column(JSON)
    root_seed: Mapped[int] = mapped_column(BigInteger)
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
    distance_p05_m: Mapped[float | None] = mapped_column(Float)
    distance_p50_m: Mapped[float | None] = mapped_column(Float)
    distance_p95_m: Mapped[float | None] = mapped_column(Float)
    distance_max_m: Mapped[float | None] = mapped_column(Float)
    final_angular_speed_p50_rad_s: Mapped[float | None] = mapped_column(Float)
    final_angular_speed_p95_rad_s: Mapped[float | None] = mapped_column(Float)
    summary: Mapped[dict | None] = mapped_column(JSON)
    #: science warnings counted per kind: ``[{"kind": ..., "count": ..., "message": ...}]``
    warnings: Mapped[list | None] = mapped_column(JSON)


class TrajectoryMember(Base):
    """One member of an ensemble: sampled initial conditions and the trajectory's results.

    The scalar results are columns (filterable); the small per-member vectors live in three JSON
    objects of a few floats each: ``initial_state`` (position_m, velocity_m_s, quaternion,
    omega_body_rad_s), ``final_state`` (velocity_m_s, quaternion, omega_body_rad_s) and
    ``stations`` (drift_m, speed_m_s, angular_speed_rad_s, time_s, one value per drift station).
    The decimated time history, when kept, is the blob ``history_sha256`` (.npz).
    """

    __tablename__ = "trajectory_members"
    __table_args__ = (UniqueConstraint("ensemble_id", "member_index"), {"sqlite_autoincrement": True})

    id: Mapped[int] = mapped_column(primary_key=True)
    ensemble_id: Mapped[int] = mapped_column(ForeignKey("ensembles.id", ondelete="CASCADE"))
    member_index: Mapped[int] = mapped_column(Integer)
    scale: Mapped[float] = mapped_column(Float, default=1.0)
    initial_speed_m_s: Mapped[float] = mapped_column(Float)
    initial_angular_speed_rad_s: Mapped[float] = mapped_column(Float)
    stop_reason: Mapped[str] = mapped_column(String(32), index=True)
    time_s: Mapped[float] = mapped_column(Float)
    distance_m: Mapped[float] = mapped_column(Float, index=True)
    steps: Mapped[int] = mapped_column(Integer)
    final_speed_m_s: Mapped[float] = mapped_column(Float)
    final_horizontal_speed_m_s: Mapped[float] = mapped_column(Float)
    final_angular_speed_rad_s: Mapped[float] = mapped_column(Float)
    final_drift_m: Mapped[float] = mapped_column(Float)
    tumbling: Mapped[str] = mapped_column(String(16), default="")
    final_x_m: Mapped[float] = mapped_column(Float)
    final_y_m: Mapped[float] = mapped_column(Float)
    final_z_m: Mapped[float] = mapped_column(Float)
    initial_state: Mapped[dict] = mapped_column(JSON)
    final_state: Mapped[dict] = mapped_column(JSON)
    stations: Mapped[dict] = mapped_column(JSON)
    history_sha256: Mapped[str | None] = mapped_column(ForeignKey("blobs.sha256"))
    mach_clamped_evaluations: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    tumbling_alignment_max_axis: Mapped[float | None] = mapped_column(Float)
    tumbling_alignment_mid_axis: Mapped[float | None] = mapped_column(Float)
    tumbling_alignment_min_axis: Mapped[float | None] = mapped_column(Float)
