"""Ownership and the audit log (issue 25, item 10).

- ``api_keys.is_admin``: an admin key may rename and delete every key's data.
- ``owner_key`` on ``fragments``, ``aero_databases``, ``ensembles`` and ``hazard_studies``: the
  name of the key that created the row (NULL for rows stored before this revision: only an admin
  key may rename or delete those).
- ``audit_log``: one row per write request (key name, method, path, status, created location).

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-21 22:00:00+00:00
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

KEEP_AUTOINCREMENT = {"sqlite_autoincrement": True}
OWNED = ("fragments", "aero_databases", "ensembles", "hazard_studies")


def upgrade() -> None:
    with op.batch_alter_table("api_keys", table_kwargs=KEEP_AUTOINCREMENT) as batch:
        batch.add_column(sa.Column("is_admin", sa.Boolean(), server_default=sa.false(), nullable=False))
    for table in OWNED:
        with op.batch_alter_table(table, table_kwargs=KEEP_AUTOINCREMENT) as batch:
            batch.add_column(sa.Column("owner_key", sa.String(length=100), nullable=True))
    op.create_table(
        "audit_log",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("at", sa.DateTime(timezone=True), server_default=sa.func.now(), nullable=False),
        sa.Column("key_name", sa.String(length=100), nullable=True),
        sa.Column("method", sa.String(length=8), nullable=False),
        sa.Column("path", sa.String(length=500), nullable=False),
        sa.Column("status_code", sa.Integer(), nullable=False),
        sa.Column("location", sa.String(length=500), nullable=True),
        sa.Column("client", sa.String(length=100), nullable=True),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_audit_log")),
    )
    op.create_index("ix_audit_log_key_name_at", "audit_log", ["key_name", "at"])


def downgrade() -> None:
    op.drop_index("ix_audit_log_key_name_at", table_name="audit_log")
    op.drop_table("audit_log")
    for table in OWNED:
        with op.batch_alter_table(table, table_kwargs=KEEP_AUTOINCREMENT) as batch:
            batch.drop_column("owner_key")
    with op.batch_alter_table("api_keys", table_kwargs=KEEP_AUTOINCREMENT) as batch:
        batch.drop_column("is_admin")
