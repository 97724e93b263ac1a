"""Job bodies of the ensembles domain: one ``ensemble_batch`` job flies a range of members.

A batch computes outside any transaction, then inserts its members with ``ON CONFLICT
(ensemble_id, member_index) DO NOTHING`` (COPY on PostgreSQL), bumps ``n_done`` by the rows
actually inserted, marks its job done (fenced by the attempt number) and, when it is the
ensemble's probe batch, enqueues the rest of the members in jobs sized from its measured cost,
all in ONE transaction; the summary is refreshed in it for the first and the last members, and
after it (outside the lock) while batches land.
"""

from __future__ import annotations

import logging
import time
from datetime import datetime
from typing import TYPE_CHECKING

import numpy as np
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from services.catalog.aero.models import AeroDatabase
from services.catalog.db import utcnow
from services.catalog.ensembles.members import write_members
from services.catalog.ensembles.models import Ensemble
from services.catalog.ensembles.spec import _science
from services.catalog.ensembles.summaries import (
    SUMMARY_REFRESH_S,
    apply_summary,
    compute_summary,
    refresh_summary,
)
from services.catalog.jobs import slices
from services.catalog.jobs.context import JobCancelled, JobContext
from services.catalog.jobs.models import Job

# fragmodel (geometry: trimesh and scipy; aero: numba; ensemble) is imported inside the functions that
# use it, not here: this module is loaded when every API and worker process starts, and module-level
# science imports measured +3.6 s to `fragcat serve` answering /health (10.3 s instead of 6.7 s) and
# an embedded restart resuming its batches after 18-21 s instead of < 15 s
# (tests/services/test_runner_scale.py). `fragcat --help` loads none of it either way.
if TYPE_CHECKING:  # annotations only
    from fragmodel.ensemble.spec import EnsembleSpec

log = logging.getLogger("fragcat.ensembles")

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


#: this process has flown a batch already (numba's compiled kernel is loaded: a batch's wall time
#: is its computation, not the first call's cache load of ~1-3 s)
_WARM = False
#: seconds of one refresh of a running ensemble's summary, last measured in this process
_REFRESH_COST_S: dict[int, float] = {}
#: a running ensemble's summary is refreshed at most once per this many times its last cost
#: (and at most every SUMMARY_REFRESH_S): the refreshes cost the fleet at most ~2.5 % of a worker
#: (at 10^5 members a refresh takes ~1 s: one every ~40 s)
REFRESH_COST_FACTOR = 40.0


def _plan_rest(ctx: JobContext, session: Session, ensemble: Ensemble, results, wall_s: float) -> list[int]:
    """The probe batch's follow-up: the members ``[plan_from, plan_until)`` in jobs sized from the
    probe's measured cost (:func:`creation.plan_sizes`), enqueued in the probe's own result
    transaction, so they exist exactly when its members do."""
    from services.catalog.ensembles import creation

    p = ctx.payload
    steps = float(np.mean(results["steps"])) if len(results) else 0.0
    per_step = wall_s / max(1.0, steps * len(results)) if _WARM else None
    per_member = creation.member_cost_s(steps_per_member=steps, seconds_per_step=per_step)
    return creation.enqueue_ranges(
        session=session,
        ensemble=ensemble,
        ranges=creation.plan_sizes(
            start=int(p["plan_from"]),
            stop=int(p["plan_until"]),
            member_cost_s=per_member,
            target_s=ctx.settings.ensemble_job_target_s,
            max_members=ctx.settings.ensemble_job_max_members,
        ),
    )


def fly_in_slices(ctx: JobContext, spec: EnsembleSpec, indices: np.ndarray):
    """``run_members`` over ``indices`` in slices (:func:`services.catalog.jobs.slices.fly_in_slices`:
    a deleted ensemble stops its running batches within about a second)."""
    from fragmodel.ensemble.results import MemberResults
    from fragmodel.ensemble.run import run_members

    return slices.fly_in_slices(
        ctx,
        lambda chunk: run_members(spec, indices=chunk, workers=1, progress=False),
        indices,
        MemberResults.concat,
    )


def run_batch(ctx: JobContext) -> list[int]:
    global _WARM

    p = ctx.payload
    with ctx.sessions() as session:
        ensemble = session.get(Ensemble, ctx.ensemble)
        if ensemble is None:
            raise JobCancelled(f"ensemble {ctx.ensemble} was deleted before job {ctx.job_id} ran")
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
    results = fly_in_slices(ctx, spec, np.arange(p["start"], p["stop"]))
    wall = time.perf_counter() - t0
    t_write = time.perf_counter()
    refresh_after = False
    with ctx.sessions.begin() as session:
        # Before anything is written: KEY SHARE on the ensemble row (it does not block the other
        # batches' inserts or their NO KEY UPDATE below, but a DELETE of the ensemble waits for
        # this transaction, whose members it then deletes too). A row already gone: the ensemble
        # was deleted while the members flew; nothing is written (no foreign-key error).
        if session.scalar(
            select(Ensemble.id).where(Ensemble.id == ctx.ensemble).with_for_update(read=True, key_share=True)
        ) is None:
            raise JobCancelled(f"ensemble {ctx.ensemble} was deleted while job {ctx.job_id} ran; "
                               "its members are not stored")
        shas: list[str | None] = [None] * len(results)
        if results.histories is not None:
            shas = [
                ctx.blobs.put_arrays(session=session, arrays={k: np.asarray(v) for k, v in h.items()})
                for h in results.histories
            ]
        # The members go in BEFORE the ensemble row is locked: the unique key and ON CONFLICT need
        # no lock, and the foreign key takes only a KEY SHARE lock on the ensemble row, so batches
        # of one ensemble insert side by side; they serialise only for the counter and the fenced
        # finish below (FOR NO KEY UPDATE does not conflict with KEY SHARE). Before, the whole
        # insert ran under FOR UPDATE: one ensemble landed at most ~1,700 members/s however many
        # workers flew it (docs/benchmarks.md, the fleet).
        inserted = write_members(session, ctx.ensemble, results, shas)
        t_members = time.perf_counter()
        ensemble = session.scalar(
            select(Ensemble).where(Ensemble.id == ctx.ensemble).with_for_update(key_share=True)
        )
        if ensemble is None:  # not after the KEY SHARE lock above; kept for the type checker
            raise JobCancelled(f"ensemble {ctx.ensemble} was deleted while job {ctx.job_id} ran")
        ctx.finish(session)
        follow_ups = _plan_rest(ctx, session, ensemble, results, wall) if p.get("plan_until") else []
        ensemble.n_done = ensemble.n_done + inserted
        ensemble.compute_time_s = (ensemble.compute_time_s or 0.0) + wall
        finished = ensemble.n_done >= ensemble.n_requested
        if finished or ensemble.summary is None:  # the last members, or the first: in this transaction
            refresh_summary(session=session, ensemble=ensemble)
        else:
            last = ensemble.summary.get("refreshed_at")
            every = max(SUMMARY_REFRESH_S, REFRESH_COST_FACTOR * _REFRESH_COST_S.get(ctx.ensemble, 0.0))
            if last is None or (utcnow() - datetime.fromisoformat(last)).total_seconds() > every:
                # claim the refresh: the other batches see it fresh and skip it; computed after
                # this commit, outside the ensemble row's lock (refresh_running_summary)
                ensemble.summary = {**ensemble.summary, "refreshed_at": utcnow().isoformat()}
                refresh_after = True
        if finished:
            ensemble.status = "done"
            ensemble.finished_at = utcnow()
    _WARM = True
    t_done = time.perf_counter()
    if refresh_after:
        refresh_running_summary(ctx.sessions, ctx.ensemble)
    log.info(
        "batch of ensemble %s members %s-%s: fly %.3f s, write and commit %.3f s (%d inserted "
        "in %.3f s), summary after %.3f s",
        ctx.ensemble,
        p["start"],
        p["stop"],
        wall,
        t_done - t_write,
        inserted,
        t_members - t_write,
        time.perf_counter() - t_done,
    )
    return follow_ups


def refresh_running_summary(sessions, ensemble_id: int) -> bool:
    """Recompute a running ensemble's summary from its stored members without holding its row
    lock, then store it in a short locked transaction unless the ensemble finished meanwhile
    (its last batch stored the final summary) or a summary of more members is already stored.
    A failure is logged, never raised: the job is done, and the next claim retries."""
    t0 = time.perf_counter()
    try:
        with sessions() as session:
            ensemble = session.get(Ensemble, ensemble_id)
            summary = None if ensemble is None else compute_summary(session=session, ensemble=ensemble)
        if summary is None:
            return False
        with sessions.begin() as session:
            ensemble = session.scalar(
                select(Ensemble).where(Ensemble.id == ensemble_id).with_for_update(key_share=True)
            )
            stored = (ensemble.summary or {}).get("n", 0) if ensemble is not None else 0
            if ensemble is None or ensemble.status != "running" or stored > summary["n"]:
                return False
            apply_summary(ensemble, summary)
        return True
    except Exception as exc:  # noqa: BLE001 - a summary must not fail a finished job
        log.warning("could not refresh the summary of ensemble %s: %s", ensemble_id, exc)
        return False
    finally:
        _REFRESH_COST_S[ensemble_id] = time.perf_counter() - t0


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
