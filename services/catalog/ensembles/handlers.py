"""Job bodies of the ensembles domain: one ``ensemble_batch`` job flies a range of members.

A batch computes outside any transaction, then inserts its members with ``ON CONFLICT
(ensemble_id, member_index) DO NOTHING``, bumps ``n_done`` by the rows actually inserted,
refreshes the summary when due and marks its job done (fenced by the attempt number), all in
ONE transaction that holds the ensemble row's lock.
"""

from __future__ import annotations

import time
from datetime import datetime
from typing import TYPE_CHECKING

import numpy as np
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from services.catalog.aero.models import AeroDatabase
from services.catalog.db import insert_or_skip, utcnow
from services.catalog.ensembles.members import INSERT_ROWS, _member_rows
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.ensembles.spec import _science
from services.catalog.ensembles.summaries import SUMMARY_REFRESH_S, refresh_summary
from services.catalog.jobs.context import JobContext
from services.catalog.jobs.models import Job

# fragmodel (geometry: trimesh and scipy; aero: numba; ensemble) is imported inside the functions that
# use it, not here: this module is loaded when every API and worker process starts, and module-level
# science imports measured +3.6 s to `fragcat serve` answering /health (10.3 s instead of 6.7 s) and
# an embedded restart resuming its batches after 18-21 s instead of < 15 s
# (tests/services/test_runner_scale.py). `fragcat --help` loads none of it either way.
if TYPE_CHECKING:  # annotations only
    from fragmodel.ensemble.spec import EnsembleSpec

#: (ensemble input hash, members requested, aero table blob) -> EnsembleSpec, per process
_SPECS: dict[tuple, EnsembleSpec] = {}


def _spec(session: Session, ctx: JobContext, ensemble: Ensemble) -> EnsembleSpec:
    """The ensemble's spec, built once per process (a worker runs many batches of one ensemble;
    extending it changes ``n_requested`` and so the key)."""
    table_sha = None
    if ensemble.aero_database_id is not None:
        db = session.get(AeroDatabase, ensemble.aero_database_id)
        table_sha = db.table_sha256 if db is not None else None
    key = (ensemble.input_hash, ensemble.n_requested, table_sha)
    spec = _SPECS.get(key)
    if spec is None:
        spec = _science(session=session, blobs=ctx.blobs, ensemble=ensemble, mesh=False)
        if len(_SPECS) >= 8:
            _SPECS.pop(next(iter(_SPECS)))
        _SPECS[key] = spec
    return spec


def run_batch(ctx: JobContext) -> list[int]:

    from fragmodel.ensemble.run import run_members

    p = ctx.payload
    with ctx.sessions() as session:
        ensemble = session.get(Ensemble, ctx.ensemble)
        if ensemble is None:
            raise ValueError(f"ensemble {ctx.ensemble} no longer exists")
        spec = _spec(session, ctx, ensemble)
        queued = ensemble.status == "queued"
    if queued:  # visible progress; one transaction fewer for every later batch
        with ctx.sessions.begin() as session:
            session.execute(
                update(Ensemble)
                .where(Ensemble.id == ctx.ensemble, Ensemble.status == "queued")
                .values(status="running", started_at=utcnow())
            )
    t0 = time.perf_counter()
    results = run_members(spec, indices=np.arange(p["start"], p["stop"]), workers=1, progress=False)
    wall = time.perf_counter() - t0
    with ctx.sessions.begin() as session:
        shas: list[str | None] = [None] * len(results)
        if results.histories is not None:
            shas = [
                ctx.blobs.put_arrays(session=session, arrays={k: np.asarray(v) for k, v in h.items()})
                for h in results.histories
            ]
        # The members go in BEFORE the ensemble row is locked: the unique key and ON CONFLICT need
        # no lock, and the foreign key takes only a KEY SHARE lock on the ensemble row, so batches
        # of one ensemble insert side by side; they serialise only for the counter, the summary
        # and the fenced finish below (FOR NO KEY UPDATE does not conflict with KEY SHARE). Before,
        # the whole insert ran under FOR UPDATE: one ensemble landed at most ~1,700 members/s
        # however many workers flew it (docs/benchmarks.md, the fleet).
        values = _member_rows(ctx.ensemble, results, shas)
        # One statement shape for every batch (executemany; SQLAlchemy's insertmanyvalues sends
        # multi-row INSERTs of INSERT_ROWS rows and caches the compiled form: compiling a fresh
        # VALUES list per batch cost ~35 ms a job). Conflicting rows are skipped and not returned.
        stmt = insert_or_skip(
            session, TrajectoryMember, index_elements=["ensemble_id", "member_index"]
        ).returning(TrajectoryMember.member_index)
        inserted = 0
        for k in range(0, len(values), INSERT_ROWS):
            inserted += len(session.execute(stmt, values[k : k + INSERT_ROWS]).all())
        ensemble = session.scalar(
            select(Ensemble).where(Ensemble.id == ctx.ensemble).with_for_update(key_share=True)
        )
        if ensemble is None:
            raise ValueError(f"ensemble {ctx.ensemble} no longer exists")
        ctx.finish(session)
        ensemble.n_done = ensemble.n_done + inserted
        ensemble.compute_time_s = (ensemble.compute_time_s or 0.0) + wall
        finished = ensemble.n_done >= ensemble.n_requested
        last = (ensemble.summary or {}).get("refreshed_at")
        stale = last is None or (utcnow() - datetime.fromisoformat(last)).total_seconds() > SUMMARY_REFRESH_S
        if finished or stale:
            refresh_summary(session=session, ensemble=ensemble)
        if finished:
            ensemble.status = "done"
            ensemble.finished_at = utcnow()
    return []


def on_failed(session: Session, job: Job) -> None:
    session.execute(
        update(Ensemble)
        .where(Ensemble.id == job.ensemble_id)
        .values(
            status="failed",
            error=f"job {job.id} (members {job.payload.get('start')}-"
            f"{job.payload.get('stop')}) failed: {job.error}",
            finished_at=utcnow(),
        )
    )
