"""Job bodies of the hazard studies: prepare (tables), batch (flights), assemble (fan-in).

Each computes outside any transaction, then writes its result and marks its job done (fenced by
the attempt number) in ONE transaction, so a worker killed at any point leaves either nothing
(the job is re-run) or everything; a batch's members are one ``hazard_batches`` row, unique on
``(study_id, start)``, and the study's ``n_done`` counts only rows actually inserted.
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from pathlib import Path

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from services.catalog.db import insert_or_skip, utcnow
from services.catalog.errors import NotFound
from services.catalog.hazard import service as S
from services.catalog.hazard.models import HazardBatch, HazardStudy
from services.catalog.jobs import slices
from services.catalog.jobs.context import JobCancelled, JobContext
from services.catalog.jobs.models import Job

log = logging.getLogger("fragcat.hazard")

#: (study input hash, table blobs) -> (config, source, grid, shape models), per process
_MODELS: dict[tuple, tuple] = {}


def _catalogue_fragment(session: Session, ctx: JobContext, sh, *, mesh: bool):
    from services.catalog.fragments import service as fragments

    row = fragments.get_fragment(session=session, fragment_id=sh.fragment_id)
    return fragments.science_fragment(fragment=row, blobs=ctx.blobs, mesh=mesh and row.source == "mesh")


def run_prepare(ctx: JobContext) -> list[int]:
    """The shapes' fragments and tables (built as ``fragmodel hazard`` builds them, or the
    catalogue's stored table), stored; then the batches of every member requested."""
    from fragmodel.hazard.run import shape_fragment, shape_model, shape_table
    from services.catalog.aero import service as aero

    t0 = time.perf_counter()
    with ctx.sessions() as session:
        study = S.get_study(session=session, study_id=ctx.study)
        config = S.config_of(study)
        built = []
        for sh in config.shapes:
            if sh.kind == "catalogue":
                table = None
                if sh.aero_database_id is not None:
                    db = aero.get_database(
                        session=session, fragment_id=None, aero_database_id=sh.aero_database_id
                    )
                    table = aero.load_table(blobs=ctx.blobs, row=db)
                frag = _catalogue_fragment(
                    session, ctx, sh, mesh=table is None and config.aero.kind == "table"
                )
                if table is None:
                    table = shape_table(sh, frag, config.aero)
            else:
                frag = shape_fragment(sh)
                table = shape_table(sh, frag, config.aero)
            model = shape_model(sh, frag, table, config.aero)
            if sh.kind == "catalogue":  # its density as stored (none for one of mass properties)
                from services.catalog.fragments import service as fragments

                row = fragments.get_fragment(session=session, fragment_id=sh.fragment_id)
                model.info["density_kg_m3"] = row.density_kg_m3
            built.append((sh, frag, table, model))
    wall = time.perf_counter() - t0
    with ctx.sessions.begin() as session:
        shapes = []
        for _sh, _frag, table, model in built:
            sha = None
            if table is not None:
                sha = ctx.blobs.put(session=session, data=table.to_npz_bytes(), media_type=S.TABLE_MEDIA_TYPE)
            shapes.append({"info": model.info, "table_sha256": sha})
        study = S.lock(session, ctx.study)
        ctx.finish(session)
        study.shapes = json.loads(json.dumps(shapes, default=float))
        study.status = "running"
        study.started_at = study.started_at or utcnow()
        study.compute_time_s = (study.compute_time_s or 0.0) + wall
        session.flush()
        return S.enqueue_batches(
            session=session,
            study=study,
            start=0,
            stop=study.n_requested,
            batch=ctx.settings.hazard_batch_size,
        )


def _models(session: Session, ctx: JobContext, study: HazardStudy) -> tuple:
    """The study's configuration, source, grid and shape models, built once per process from
    the stored tables (moved to each fragment as the library does)."""
    from fragmodel.aero.table import CoefficientTable
    from fragmodel.hazard.run import shape_fragment, shape_model

    shapes = study.shapes or []
    key = (study.input_hash, tuple(s.get("table_sha256") for s in shapes))
    hit = _MODELS.get(key)
    if hit is not None:
        return hit
    config = S.config_of(study)
    models = []
    for sh, stored in zip(config.shapes, shapes, strict=True):
        frag = (
            _catalogue_fragment(session, ctx, sh, mesh=False)
            if sh.kind == "catalogue"
            else shape_fragment(sh)
        )
        sha = stored.get("table_sha256")
        table = CoefficientTable.from_npz_bytes(ctx.blobs.get(sha)) if sha else None
        models.append(shape_model(sh, frag, table, config.aero))
    hit = (config, config.source_object(), config.grid_object(), models)
    if len(_MODELS) >= 4:
        _MODELS.pop(next(iter(_MODELS)))
    _MODELS[key] = hit
    return hit


def run_batch(ctx: JobContext) -> list[int]:
    """Fly members ``[start, stop)``; store them once; the batch that completes the study's count
    enqueues its assembly."""
    from fragmodel.hazard.result import HazardMembers
    from fragmodel.hazard.run import fly_members

    p = ctx.payload
    start, stop = int(p["start"]), int(p["stop"])
    with ctx.sessions() as session:
        study = S.get_study(session=session, study_id=ctx.study)
        config, source, grid, models = _models(session, ctx, study)
    t0 = time.perf_counter()
    # in slices of about a second, checking between two that the job still exists: a deleted
    # study stops its running batches (its jobs' rows go with it)
    members = slices.fly_in_slices(
        ctx,
        lambda chunk: fly_members(config, source, models, grid, chunk, workers=1)[0],
        np.arange(start, stop),
        HazardMembers.concat,
    )
    wall = time.perf_counter() - t0
    data = members.to_npz_bytes()
    ctx.check_still_owned()  # a study deleted during the last slice: stop before writing
    with ctx.sessions.begin() as session:
        # the blob (megabytes) is written before the study's row is locked: batches of one study
        # serialise only on the counter below, not on each other's file writes
        sha = ctx.blobs.put(session=session, data=data, media_type=S.MEMBERS_MEDIA_TYPE)
        try:
            study = S.lock(session, ctx.study)
        except NotFound:  # deleted between the check and the lock: nothing is recorded
            raise JobCancelled(f"hazard study {ctx.study} was deleted while job {ctx.job_id} flew") from None
        inserted = session.scalar(
            insert_or_skip(session, HazardBatch, index_elements=["study_id", "start"])
            .values(study_id=study.id, start=start, stop=stop, members_sha256=sha, compute_time_s=wall)
            .returning(HazardBatch.id)
        )
        ctx.finish(session)
        if inserted is not None:
            study.n_done = study.n_done + (stop - start)
            study.compute_time_s = (study.compute_time_s or 0.0) + wall
        follow = []
        if study.n_done >= study.n_requested:
            follow = S.enqueue_assemble(session=session, study=study)
    log.info(
        "hazard study %s members %s-%s: fly %.3f s (%s)",
        ctx.study,
        start,
        stop,
        wall,
        "stored" if inserted is not None else "already stored",
    )
    return follow


def _members(session: Session, ctx: JobContext, study_id: int, n: int):
    """Every member ``[0, n)`` of the study from its batches, in member order."""
    from fragmodel.hazard.result import HazardMembers

    rows = session.execute(
        select(HazardBatch.start, HazardBatch.stop, HazardBatch.members_sha256)
        .where(HazardBatch.study_id == study_id, HazardBatch.start < n)
        .order_by(HazardBatch.start)
    ).all()
    expect = 0
    for r in rows:
        if r.start != expect:
            raise RuntimeError(f"hazard study {study_id}: members {expect}-{r.start} are missing")
        expect = r.stop
    if expect != n:
        raise RuntimeError(f"hazard study {study_id}: {expect} of {n} members are stored")
    return HazardMembers.concat([HazardMembers.from_npz_bytes(ctx.blobs.get(r.members_sha256)) for r in rows])


def run_assemble(ctx: JobContext) -> list[int]:
    """The study of its first ``n`` members (what ``fragmodel hazard`` gives for them) and its
    files; a study extended meanwhile skips this size (its larger size is assembled next)."""
    from fragmodel.hazard.output import write_hazard_outputs
    from fragmodel.hazard.run import assemble_result

    n = int(ctx.payload["n"])
    with ctx.sessions() as session:
        study = S.get_study(session=session, study_id=ctx.study)
        stale = study.n_requested != n
        if not stale:
            config, source, grid, _models_ = _models(session, ctx, study)
            shapes_info = [s["info"] for s in study.shapes or []]
            members = _members(session, ctx, study.id, n)
            flights_s = float(
                session.scalar(
                    select(func.coalesce(func.sum(HazardBatch.compute_time_s), 0.0)).where(
                        HazardBatch.study_id == study.id, HazardBatch.start < n
                    )
                )
                or 0.0
            )
    if stale:
        with ctx.sessions.begin() as session:
            ctx.finish(session)
        return []
    t0 = time.perf_counter()
    # timing_s: the flights' compute summed over the batches (not a wall time: they ran in parallel)
    # the study of n members: an extended study's description is the larger study's
    result = assemble_result(
        config.with_overrides(n=n),
        members,
        shapes_info,
        source=source,
        grid=grid,
        timing={"flights_compute": flights_s},
    )
    with tempfile.TemporaryDirectory(prefix="fragcat-hazard-") as tmp:
        files = write_hazard_outputs(result, Path(tmp))
        blobs = {p.name: p.read_bytes() for p in sorted(Path(tmp).iterdir()) if p.is_file()}
        summary = json.loads(files["json"].read_text(encoding="utf-8"))
    wall = time.perf_counter() - t0
    with ctx.sessions.begin() as session:
        outputs = {
            name: ctx.blobs.put(session=session, data=data, media_type=_media_type(name))
            for name, data in blobs.items()
        }
        study = S.lock(session, ctx.study)
        ctx.finish(session)
        if study.n_requested != n:  # extended while this ran: the larger study comes next
            return []
        study.summary = summary
        study.summary_n = n
        study.outputs = outputs
        hfd = (summary.get("hfd_m") or {}).get("value")
        study.hfd_m = float(hfd) if isinstance(hfd, int | float) and np.isfinite(hfd) else None
        study.warnings = list(summary.get("warnings") or [])
        study.compute_time_s = (study.compute_time_s or 0.0) + wall
        study.status = "done"
        study.finished_at = utcnow()
    log.info("hazard study %s assembled: %d members in %.2f s", ctx.study, n, wall)
    return []


def _media_type(name: str) -> str:
    return S.OUTPUT_MEDIA_TYPES.get(Path(name).suffix, "application/octet-stream")


def on_failed(session: Session, job: Job) -> None:
    what = job.kind.removeprefix("hazard_")
    rng = (
        f" (members {job.payload.get('start')}-{job.payload.get('stop')})"
        if job.kind == "hazard_batch"
        else ""
    )
    session.execute(
        update(HazardStudy)
        .where(HazardStudy.id == job.hazard_study_id)
        .values(status="failed", error=f"{what} job {job.id}{rng} failed: {job.error}", finished_at=utcnow())
    )
