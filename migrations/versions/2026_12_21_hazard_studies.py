"""Hazard studies: ``hazard_studies``, their batches of members ``hazard_batches``, and the jobs
that compute them (issue 24).

- ``hazard_studies``: the canonical description (the ``fragmodel hazard`` TOML's tree), counts,
  status, the shapes' tables, the assembled summary (hazard.json) and the blobs of its files.
- ``hazard_batches``: one row per batch of members (an .npz blob of ``HazardMembers``), unique on
  ``(study_id, start)``: a batch run twice lands once.
- ``jobs.hazard_study_id`` and the kinds ``hazard_prepare`` (aero queue), ``hazard_batch`` and
  ``hazard_assemble`` (trajectories queue).

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-21 19:00:00+00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

OLD_KINDS = "kind IN ('aero_chunk', 'aero_assemble', 'ensemble_batch', 'cfd_mesh', 'cfd_orientation')"
NEW_KINDS = (
    "kind IN ('aero_chunk', 'aero_assemble', 'ensemble_batch', 'cfd_mesh', 'cfd_orientation', "
    "'hazard_prepare', 'hazard_batch', 'hazard_assemble')"
)
KEEP_AUTOINCREMENT = {"sqlite_autoincrement": True}


def upgrade() -> None:
    op.create_table(
        "hazard_studies",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("spec", sa.JSON(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("n_requested", sa.Integer(), nullable=False),
        sa.Column("n_done", sa.Integer(), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("input_hash", sa.String(length=64), nullable=False),
        sa.Column("compute_time_s", sa.Float(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), server_default=sa.func.now(), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("shapes", sa.JSON(), nullable=True),
        sa.Column("summary", sa.JSON(), nullable=True),
        sa.Column("summary_n", sa.Integer(), nullable=True),
        sa.Column("outputs", sa.JSON(), nullable=True),
        sa.Column("hfd_m", sa.Float(), nullable=True),
        sa.Column("warnings", sa.JSON(), nullable=True),
        sa.CheckConstraint(
            "status IN ('queued', 'running', 'done', 'failed')", name=op.f("ck_hazard_studies_status")
        ),
        sa.CheckConstraint(
            "n_requested > 0 AND n_done >= 0 AND n_done <= n_requested", name=op.f("ck_hazard_studies_counts")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_hazard_studies")),
        sa.UniqueConstraint("input_hash", name=op.f("uq_hazard_studies_input_hash")),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f("ix_hazard_studies_status"), "hazard_studies", ["status"])
    op.create_index(op.f("ix_hazard_studies_created_at"), "hazard_studies", ["created_at"])
    op.create_table(
        "hazard_batches",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=False),
        sa.Column("start", sa.Integer(), nullable=False),
        sa.Column("stop", sa.Integer(), nullable=False),
        sa.Column("members_sha256", sa.String(length=64), nullable=False),
        sa.Column("compute_time_s", sa.Float(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), server_default=sa.func.now(), nullable=False),
        sa.ForeignKeyConstraint(
            ["study_id"],
            ["hazard_studies.id"],
            name=op.f("fk_hazard_batches_study_id_hazard_studies"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["members_sha256"], ["blobs.sha256"], name=op.f("fk_hazard_batches_members_sha256_blobs")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_hazard_batches")),
        sa.UniqueConstraint("study_id", "start", name=op.f("uq_hazard_batches_study_id_start")),
        sqlite_autoincrement=True,
    )
    with op.batch_alter_table("jobs", table_kwargs=KEEP_AUTOINCREMENT) as batch:
        batch.add_column(sa.Column("hazard_study_id", sa.Integer(), nullable=True))
        batch.create_index(batch.f("ix_jobs_hazard_study_id"), ["hazard_study_id"])
        batch.create_foreign_key(
            batch.f("fk_jobs_hazard_study_id_hazard_studies"),
            "hazard_studies",
            ["hazard_study_id"],
            ["id"],
            ondelete="CASCADE",
        )
        batch.drop_constraint(op.f("ck_jobs_kind"), type_="check")
        batch.create_check_constraint(op.f("ck_jobs_kind"), NEW_KINDS)


def downgrade() -> None:
    op.execute("DELETE FROM jobs WHERE kind IN ('hazard_prepare', 'hazard_batch', 'hazard_assemble')")
    with op.batch_alter_table("jobs", table_kwargs=KEEP_AUTOINCREMENT) as batch:
        batch.drop_constraint(op.f("ck_jobs_kind"), type_="check")
        batch.create_check_constraint(op.f("ck_jobs_kind"), OLD_KINDS)
        batch.drop_constraint(batch.f("fk_jobs_hazard_study_id_hazard_studies"), type_="foreignkey")
        batch.drop_index(batch.f("ix_jobs_hazard_study_id"))
        batch.drop_column("hazard_study_id")
    op.drop_table("hazard_batches")
    op.drop_index(op.f("ix_hazard_studies_created_at"), table_name="hazard_studies")
    op.drop_index(op.f("ix_hazard_studies_status"), table_name="hazard_studies")
    op.drop_table("hazard_studies")
