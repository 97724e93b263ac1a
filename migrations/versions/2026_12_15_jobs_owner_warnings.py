"""Jobs know their owner, when they were last sent and when they may run next; results carry
warnings; members keep the library's Mach-clamp and tumbling-alignment columns.

- ``jobs.owner`` (host:pid:start-time of the process holding the lease): an embedded server that
  restarts takes over, at once, jobs whose owner is provably gone (issue 9, item 2).
- ``jobs.submitted_at``: the last publish to a runner or broker; the reaper re-publishes a queued
  job only when it was never sent or its send is older than a threshold (issue 10).
- ``jobs.not_before``: exponential backoff of a transient failure (issue 10).
- ``jobs.claimed_at``: start of the current attempt (job durations for /metrics).
- ``jobs.kind`` also admits the flow-solver kinds ``cfd_mesh`` and ``cfd_orientation`` (issue 14).
- ``ensembles.warnings`` / ``aero_databases.warnings``: science warnings counted per kind (issue 9, item 3).
- ``trajectory_members.mach_clamped_evaluations``, ``tumbling_alignment_{max,mid,min}_axis`` (issue 9, 4).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-15 20:10:00+00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

OLD_KINDS = "kind IN ('aero_chunk', 'aero_assemble', 'ensemble_batch')"
NEW_KINDS = "kind IN ('aero_chunk', 'aero_assemble', 'ensemble_batch', 'cfd_mesh', 'cfd_orientation')"
AXES = ("max_axis", "mid_axis", "min_axis")
#: SQLite rebuilds ``jobs`` for the constraint change: keep migration 0002's AUTOINCREMENT
KEEP_AUTOINCREMENT = {"sqlite_autoincrement": True}


def upgrade() -> None:
    with op.batch_alter_table("jobs", table_kwargs=KEEP_AUTOINCREMENT) as batch:
        batch.add_column(sa.Column("owner", sa.String(length=200), nullable=True))
        batch.add_column(sa.Column("submitted_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("not_before", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("claimed_at", sa.DateTime(timezone=True), nullable=True))
        batch.drop_constraint(op.f("ck_jobs_kind"), type_="check")
        batch.create_check_constraint(op.f("ck_jobs_kind"), NEW_KINDS)
    with op.batch_alter_table("ensembles") as batch:
        batch.add_column(sa.Column("warnings", sa.JSON(), nullable=True))
    with op.batch_alter_table("aero_databases") as batch:
        batch.add_column(sa.Column("warnings", sa.JSON(), nullable=True))
    with op.batch_alter_table("trajectory_members") as batch:
        batch.add_column(
            sa.Column("mach_clamped_evaluations", sa.Integer(), server_default="0", nullable=False)
        )
        for axis in AXES:
            batch.add_column(sa.Column(f"tumbling_alignment_{axis}", sa.Float(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("trajectory_members") as batch:
        for axis in AXES:
            batch.drop_column(f"tumbling_alignment_{axis}")
        batch.drop_column("mach_clamped_evaluations")
    with op.batch_alter_table("aero_databases") as batch:
        batch.drop_column("warnings")
    with op.batch_alter_table("ensembles") as batch:
        batch.drop_column("warnings")
    op.execute("DELETE FROM jobs WHERE kind IN ('cfd_mesh', 'cfd_orientation')")
    with op.batch_alter_table("jobs", table_kwargs=KEEP_AUTOINCREMENT) as batch:
        batch.drop_constraint(op.f("ck_jobs_kind"), type_="check")
        batch.create_check_constraint(op.f("ck_jobs_kind"), OLD_KINDS)
        batch.drop_column("claimed_at")
        batch.drop_column("not_before")
        batch.drop_column("submitted_at")
        batch.drop_column("owner")
