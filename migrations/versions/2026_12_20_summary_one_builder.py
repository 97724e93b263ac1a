"""Ensemble summaries stored before the one summary builder are cleared, to be recomputed (issue 11).

The stored ``ensembles.summary`` is now exactly ``fragmodel.ensemble.summary.summarize`` of the
members (plus ``refreshed_at``, ``warnings``): the block the study writes, one set of keys.
Blocks stored before it have other keys (``drift`` for ``lateral_drift``,
``final_angular_speed_rad_s`` for ``final_angular_speed_deg_s``, no ``final_drift_m`` or
histograms) that today's readers (API, web page, query) do not know. The summary is derived data:
upgrade sets it to NULL on those rows, and the reaper's sweep
(``services.catalog.ensembles.summaries.refresh_missing_summaries``, a few per sweep) recomputes
it from the stored members with today's builder. The query columns (``distance_p*_m``,
``final_angular_speed_p*_rad_s``) are left as they are: the same numbers either way.

Downgrade does nothing: a recomputed summary is left in the new form (the older service reads it
as a dict and rewrites it at its next refresh).

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-20 19:00:00+00:00
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

log = logging.getLogger("alembic.runtime.migration")

_ensembles = sa.table("ensembles", sa.column("id", sa.Integer), sa.column("summary", sa.JSON))
#: Keys only the summaries stored before the one builder have.
OLD_KEYS = ("drift", "final_angular_speed_rad_s")


def old_format(summary) -> bool:
    return (isinstance(summary, dict) and "lateral_drift" not in summary
            and any(k in summary for k in OLD_KEYS))


def upgrade() -> None:
    conn = op.get_bind()
    stale = [row.id for row in conn.execute(sa.select(_ensembles.c.id, _ensembles.c.summary))
             if old_format(row.summary)]
    for i in range(0, len(stale), 500):
        conn.execute(sa.update(_ensembles).where(_ensembles.c.id.in_(stale[i:i + 500]))
                     .values(summary=sa.null()))
    if stale:
        log.info("cleared %d summaries of the old format; the reaper recomputes them", len(stale))


def downgrade() -> None:
    pass
