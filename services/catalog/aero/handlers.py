"""Job bodies of the aero domain: ``aero_chunk`` computes one Mach number's slice of flow
directions, ``aero_assemble`` joins the chunks into the table.

A chunk writes its ``(k, 6)`` result as a blob and bumps ``chunks_done`` in the same
transaction as its job's ``done`` mark (fenced by the attempt number); the chunk that completes
the count enqueues the assemble job (fan-in through the database counter).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from services.catalog.aero.models import AeroDatabase
from services.catalog.aero.service import _store_table
from services.catalog.db import utcnow
from services.catalog.fragments import service as fragments
from services.catalog.fragments.models import Fragment
from services.catalog.hashing import input_hash
from services.catalog.jobs import service as jobs
from services.catalog.jobs.context import JobContext
from services.catalog.jobs.models import Job

if TYPE_CHECKING:  # fragmodel is imported inside the handlers: a worker that runs only batches skips it
    from fragmodel.aero.table import CoefficientTable


@functools.lru_cache(maxsize=4)
def _prepared_body(
    fragment_input_hash: str, plan_method: str, mesh_bytes: bytes, filename: str, unit: str, density: float
):
    """The provider's prepared body of a fragment (cached per process: chunks reuse it)."""
    from fragmodel.aero.build import get_provider
    from fragmodel.geometry import Fragment as ScienceFragment

    loaded = fragments.load_mesh_bytes(mesh_bytes, filename, unit)
    science = ScienceFragment.from_mesh(loaded.mesh, density, name="fragment")
    return get_provider(plan_method).prepare(science.body_mesh())


def _enqueue_assemble(session, db: AeroDatabase) -> list[int]:
    """Fan-in: the job that completes the database's count enqueues its one assembly job."""
    job_id, created = jobs.enqueue(
        session=session,
        kind="aero_assemble",
        input_hash=input_hash("aero/assemble", {"database": db.input_hash}),
        payload={},
        aero_database_id=db.id,
    )
    return [job_id] if created else []


def run_chunk(ctx: JobContext) -> list[int]:
    from fragmodel.aero.build import TablePlan, compute_chunk

    with ctx.sessions() as session:
        db = session.get(AeroDatabase, ctx.aero_database_id)
        if db is None:
            raise ValueError(f"aero database {ctx.aero_database_id} no longer exists")
        fragment = session.get_one(Fragment, db.fragment_id)
        plan = TablePlan.from_dict(db.parameters["plan"])
        if fragment.mesh_sha256 is None:
            raise ValueError(f"fragment {fragment.id} has no mesh to compute coefficients on")
        mesh_bytes = ctx.blobs.get(fragment.mesh_sha256)
        key = (
            fragment.input_hash,
            plan.method,
            mesh_bytes,
            fragment.mesh_filename or "mesh.stl",
            fragment.mesh_length_unit,
            fragment.density_kg_m3,
        )
    with ctx.sessions.begin() as session:  # visible progress: the database is running
        session.execute(
            update(AeroDatabase)
            .where(AeroDatabase.id == ctx.aero_database_id, AeroDatabase.status == "queued")
            .values(status="running")
        )
    prepared = _prepared_body(*key)
    p = ctx.payload
    coefficients, damping = compute_chunk(
        plan, prepared, plan.compute_mach[p["mach_index"]], p["start"], p["stop"]
    )
    arrays = {"coefficients": np.asarray(coefficients)}
    if damping is not None:
        arrays["damping"] = np.asarray(damping)
    follow = []
    with ctx.sessions.begin() as session:
        # Lock order everywhere: parent row (aero database / ensemble) first, then the job row;
        # delete_fragment takes the parents first too, so the two never deadlock.
        db = session.scalar(
            select(AeroDatabase).where(AeroDatabase.id == ctx.aero_database_id).with_for_update()
        )
        if db is None:
            raise ValueError(f"aero database {ctx.aero_database_id} no longer exists")
        sha = ctx.blobs.put_arrays(session=session, arrays=arrays)
        ctx.finish(session, result_sha256=sha)
        db.chunks_done = db.chunks_done + 1
        session.flush()
        done = db.chunks_done
        if done == db.chunks_total:
            follow += _enqueue_assemble(session, db)
    return follow


def run_assemble(ctx: JobContext) -> list[int]:
    from fragmodel.aero.build import TablePlan, assemble_table

    with ctx.sessions() as session:
        db = session.get(AeroDatabase, ctx.aero_database_id)
        if db is None:
            raise ValueError(f"aero database {ctx.aero_database_id} no longer exists")
        if db.method == "openfoam":
            return run_assemble_cfd(ctx)
        plan = TablePlan.from_dict(db.parameters["plan"])
        chunks = list(
            session.execute(
                select(Job.payload, Job.result_sha256).where(
                    Job.aero_database_id == db.id, Job.kind == "aero_chunk", Job.status == "done"
                )
            )
        )
        total = db.chunks_total
    if len(chunks) != total:
        raise ValueError(f"aero database {ctx.aero_database_id}: {len(chunks)} of {total} chunks done")
    k = plan.reduction().n_compute
    nc = len(plan.compute_mach)
    results = np.zeros((nc, k, 6))
    damping = np.zeros((nc, k, 6, 3)) if plan.rate_damping else None
    for payload, sha in chunks:
        arrays = ctx.blobs.get_arrays(sha)
        results[payload["mach_index"], payload["start"] : payload["stop"]] = arrays["coefficients"]
        if damping is not None:
            damping[payload["mach_index"], payload["start"] : payload["stop"]] = arrays["damping"]
    table = assemble_table(plan, results, damping)
    with ctx.sessions.begin() as session:
        db = session.scalar(
            select(AeroDatabase).where(AeroDatabase.id == ctx.aero_database_id).with_for_update()
        )
        if db is None:
            raise ValueError(f"aero database {ctx.aero_database_id} no longer exists")
        _store_table(session=session, blobs=ctx.blobs, row=db, table=table)
        db.status = "ready"
        db.finished_at = utcnow()
        ctx.finish(session)
    return []


def on_failed(session: Session, job: Job) -> None:
    session.execute(
        update(AeroDatabase)
        .where(AeroDatabase.id == job.aero_database_id)
        .values(status="failed", error=f"job {job.id} ({job.kind}) failed: {job.error}", finished_at=utcnow())
    )


# ------------------------------------------------------------------------------ flow solver


def _locked_database(session, database_id: int) -> AeroDatabase:
    db = session.scalar(select(AeroDatabase).where(AeroDatabase.id == database_id).with_for_update())
    if db is None:
        raise ValueError(f"aero database {database_id} no longer exists")
    return db


def _science_of(ctx: JobContext):
    with ctx.sessions() as session:
        db = session.get(AeroDatabase, ctx.aero_database_id)
        if db is None:
            raise ValueError(f"aero database {ctx.aero_database_id} no longer exists")
        fragment = session.get_one(Fragment, db.fragment_id)
        science = fragments.science_fragment(fragment=fragment, blobs=ctx.blobs)
        return db, science


def _require_openfoam() -> None:
    from fragmodel.aero.openfoam import missing_programs

    missing = missing_programs()
    if missing:  # permanent on this worker: say which programs, not a traceback
        raise RuntimeError(f"this worker cannot run method 'openfoam': {', '.join(missing)} not installed")


def run_cfd_mesh(ctx: JobContext) -> list[int]:
    """Mesh the fragment once (or take the mesh of a database with the same plan that has one by
    now), store the polyMesh archive, enqueue one job per orientation not reused from an earlier
    database (:func:`services.catalog.aero.cfd.create_cfd`)."""
    import tempfile
    from pathlib import Path

    from fragmodel.aero.build import TablePlan, resolve_body
    from fragmodel.aero.openfoam import mesh_fragment, mesh_info
    from fragmodel.aero.openfoam.provider import OpenFOAMOptions
    from services.catalog.aero import cfd

    _require_openfoam()
    db, science = _science_of(ctx)
    with ctx.sessions() as session:  # meshed meanwhile by a database with the same plan?
        donor = cfd.mesh_donor(cfd.earlier_databases(session=session, db=db))
        reused = None if donor is None else (donor.id, dict(donor.parameters["cfd"]))
    mesh: dict
    if reused is None:
        plan = TablePlan.from_dict(db.parameters["plan"])
        body, _com, _length, _info = resolve_body(science)
        settings = OpenFOAMOptions.from_dict(plan.options).mesh_settings()
        # A directory on purpose: the external flow solver (OpenFOAM's blockMesh/snappyHexMesh)
        # works in a case directory of files; only its archive (bytes) leaves it.
        with tempfile.TemporaryDirectory(prefix="fragcat-cfd-mesh-") as tmp:
            archive = mesh_fragment(body, plan.reference_length_m, settings, Path(tmp))
        mesh = {"mesh": mesh_info(archive)}
    else:
        mesh = {"mesh": reused[1].get("mesh"), "mesh_reused_from_database": reused[0]}
    follow = []
    with ctx.sessions.begin() as session:
        db = _locked_database(session, ctx.database)
        if reused is None:
            sha = ctx.blobs.put(session=session, data=archive, media_type=cfd.MESH_MEDIA_TYPE)
        else:
            sha = reused[1]["mesh_sha256"]
        ctx.finish(session, result_sha256=sha)
        params = dict(db.parameters)
        params["cfd"] = {**params["cfd"], "mesh_sha256": sha, **mesh}
        db.parameters = params
        db.status = "running"
        # runs reused from earlier databases at creation already have their done jobs (and count)
        follow += cfd.enqueue_orientations(session=session, db=db)
    return follow


def run_cfd_orientation(ctx: JobContext) -> list[int]:
    """One flow-solver run (with its one safer retry); a failure is recorded, not fatal."""
    import json
    import math
    import tempfile
    from pathlib import Path

    from fragmodel.aero.build import TablePlan
    from fragmodel.aero.openfoam import CFDFailure, run_orientation_with_retry
    from fragmodel.aero.openfoam.provider import OpenFOAMOptions
    from fragmodel.frames import alpha_beta_from_direction
    from services.catalog.aero import cfd

    _require_openfoam()
    with ctx.sessions() as session:
        db = session.get(AeroDatabase, ctx.aero_database_id)
        if db is None:
            raise ValueError(f"aero database {ctx.aero_database_id} no longer exists")
        plan = TablePlan.from_dict(db.parameters["plan"])
        mesh_sha = db.parameters["cfd"]["mesh_sha256"]
        p = ctx.payload
        # another database with the same plan may have finished this run while this job waited
        late = cfd.reusable_runs(
            session=session,
            blobs=ctx.blobs,
            donors=cfd.earlier_databases(session=session, db=db),
            wanted={(p["mach_index"], p["node"])},
        )
    if late:
        return _finish_reused(ctx, next(iter(late.values())))
    archive = ctx.blobs.get(mesh_sha)
    mach = plan.compute_mach[p["mach_index"]]
    a, b = (math.degrees(float(x)) for x in alpha_beta_from_direction(plan.directions()[p["node"]]))
    solver = OpenFOAMOptions.from_dict(plan.options).solver_settings()
    record: dict = {"alpha_deg": a, "beta_deg": b, "mach": mach}
    blobs_out: dict[str, tuple[bytes, str]] = {}
    # A directory on purpose: the external flow solver runs in a case directory of files (the
    # unpacked mesh, its dictionaries, its logs); the results leave it as numbers and blobs.
    with tempfile.TemporaryDirectory(prefix="fragcat-cfd-") as tmp:
        try:
            r, failures = run_orientation_with_retry(
                archive, a, b, mach, plan.reference_area_m2, plan.reference_length_m, solver, Path(tmp)
            )
            record.update(
                failed=False,
                coefficients=[float(x) for x in r.coefficients],
                settled=bool(r.settled),
                steps=int(r.steps),
                cells=int(r.cells),
                wall_s=float(r.wall_s),
                flow_throughs=float(r.flow_throughs),
                relative_change=float(r.relative_change),
                retried=bool(failures),
                first_failure=(str(failures[0].message) if failures else None),
                first_failure_log_tail=(failures[0].log_tail if failures else None),
            )
            blobs_out["log_sha256"] = (r.log, cfd.LOG_MEDIA_TYPE)
            blobs_out["history_sha256"] = (r.history_csv, cfd.HISTORY_MEDIA_TYPE)
        except CFDFailure as exc:
            first = exc.__context__ if isinstance(exc.__context__, CFDFailure) else None
            record.update(
                failed=True,
                reason=exc.reason,
                error=exc.message,
                log_tail=exc.log_tail,
                steps=int(exc.steps),
                wall_s=float(exc.wall_s),
                retried=True,
                first_failure=(first.message if first else None),
            )
            if exc.log:
                blobs_out["log_sha256"] = (exc.log, cfd.LOG_MEDIA_TYPE)
            if exc.history_csv:
                blobs_out["history_sha256"] = (exc.history_csv, cfd.HISTORY_MEDIA_TYPE)
    follow = []
    with ctx.sessions.begin() as session:
        db = _locked_database(session, ctx.database)
        for key, (data, media) in blobs_out.items():
            record[key] = ctx.blobs.put(session=session, data=data, media_type=media)
        sha = ctx.blobs.put(
            session=session, data=json.dumps(record).encode(), media_type=cfd.RESULT_MEDIA_TYPE
        )
        ctx.finish(session, result_sha256=sha)
        db.chunks_done = db.chunks_done + 1
        session.flush()
        if db.chunks_done == db.chunks_total:
            follow += _enqueue_assemble(session, db)
    return follow


def _finish_reused(ctx: JobContext, reuse: dict) -> list[int]:
    """Finish an orientation job with another database's result for the same run (recorded in
    the job's payload and ``parameters["cfd"]["reused"]``, counted as done like a run)."""
    follow = []
    with ctx.sessions.begin() as session:
        db = _locked_database(session, ctx.database)
        job = session.get_one(Job, ctx.job_id)
        job.payload = {**(job.payload or {}), **{k: v for k, v in reuse.items() if k != "result_sha256"}}
        ctx.finish(session, result_sha256=reuse["result_sha256"])
        params = dict(db.parameters)
        c = dict(params["cfd"])
        c["reused"] = int(c.get("reused", 0)) + 1
        c["reused_from_databases"] = sorted(
            set(c.get("reused_from_databases", [])) | {reuse["reused_from_database"]}
        )
        params["cfd"] = c
        db.parameters = params
        db.chunks_done = db.chunks_done + 1
        session.flush()
        if db.chunks_done == db.chunks_total:
            follow += _enqueue_assemble(session, db)
    return follow


#: the correction is fitted (and cross-validated) from this many CFD directions per Mach up
MIN_CFD_FOR_FIT = 4


def _cfd_at_nodes(table: CoefficientTable, cfd_by_mach: dict, planes) -> CoefficientTable:
    """Too few CFD directions to fit a correction: the CFD values at their nodes (and mirror
    images), the uncorrected surrogate elsewhere; provenance codes as the corrected table's."""
    import math
    from dataclasses import replace

    from fragmodel.aero.correction import PROVENANCE_CODES, mirror_data

    coefs = table.coefficients.copy()
    prov = np.asarray(table.flags.get("provenance", np.full(coefs.shape[:3], 2)), dtype=int).copy()
    grid = table.directions().reshape(-1, 3)
    cos_tol = math.cos(math.radians(1e-3))
    for mach, (dirs, values) in cfd_by_mach.items():
        im = int(np.flatnonzero(np.abs(table.mach - float(mach)) < 1e-9)[0])
        md, _, (mc,) = mirror_data(dirs, values, planes=planes)
        cosang = grid @ md.T
        hit = cosang.max(axis=1) >= cos_tol
        layer = coefs[im].reshape(-1, 6)
        code = prov[im].reshape(-1)
        layer[hit] = mc[cosang[hit].argmax(axis=1)]
        code[hit] = 1
    flags = {
        **table.flags,
        "provenance": prov.tolist(),
        "provenance_codes": {str(k): v for k, v in PROVENANCE_CODES.items()},
    }
    return replace(table, coefficients=coefs, flags=flags, method=f"{table.method.split('+')[0]}+cfd")


def run_assemble_cfd(ctx: JobContext) -> list[int]:
    """The whole table from the orientations: exact CFD where every node ran, else CFD at its
    directions and the CFD-corrected surrogate elsewhere (provenance per node)."""
    import json

    from fragmodel.aero.build import TablePlan, assemble_table, build_table, resolve_body
    from fragmodel.aero.correction import corrected_table, newtonian_parts

    db, science = _science_of(ctx)
    plan = TablePlan.from_dict(db.parameters["plan"])
    with ctx.sessions() as session:
        rows = list(
            session.execute(
                select(Job.payload, Job.result_sha256).where(
                    Job.aero_database_id == db.id, Job.kind == "cfd_orientation", Job.status == "done"
                )
            )
        )
    d = plan.directions()
    nc, k = len(plan.compute_mach), len(d)
    results = np.full((nc, k, 6), np.nan)
    failed = 0
    for payload, sha in rows:
        record = json.loads(ctx.blobs.get(sha))
        if record.get("failed"):
            failed += 1
            continue
        results[payload["mach_index"], payload["node"]] = record["coefficients"]
    if len(rows) != db.chunks_total:
        raise ValueError(f"aero database {db.id}: {len(rows)} of {db.chunks_total} orientations done")
    if np.all(np.isnan(results[..., 0])):
        raise ValueError(f"aero database {db.id}: every one of its {db.chunks_total} flow-solver runs failed")
    if not np.any(np.isnan(results)):
        table = assemble_table(plan, results)
        table.flags["provenance_summary"] = {"cfd": int(k * nc)}
    else:
        body, _com, _l, _info = resolve_body(science)
        surrogate = build_table(
            science,
            plan.mach,
            plan.step_deg,
            method="newtonian",
            symmetry=list(plan.planes),
            reference_area_m2=plan.reference_area_m2,
            reference_length_m=plan.reference_length_m,
        )
        grid = surrogate.directions().reshape(-1, 3)
        base = surrogate.coefficients.copy()
        for im, m in enumerate(surrogate.mach):
            base[im] = newtonian_parts(
                body, grid, max(float(m), 1.2), plan.reference_area_m2, plan.reference_length_m
            )[1].reshape(base[im].shape)
        from dataclasses import replace

        base_table = replace(surrogate, coefficients=base)
        cfd_by_mach, too_few = {}, {}
        for im, m in enumerate(plan.compute_mach):
            ok = ~np.isnan(results[im, :, 0])
            if ok.sum() >= MIN_CFD_FOR_FIT:
                cfd_by_mach[m] = (d[ok], results[im, ok])
            elif ok.any():
                too_few[m] = (d[ok], results[im, ok])
        table = (
            corrected_table(surrogate, cfd_by_mach, base_table=base_table, symmetry_planes=plan.planes)
            if cfd_by_mach
            else surrogate
        )
        if too_few:
            table = _cfd_at_nodes(table, too_few, plan.planes)
        table.flags["cfd_failed_orientations"] = failed
        table.flags["cfd_not_fitted_mach"] = sorted(too_few)
    with ctx.sessions.begin() as session:
        db = _locked_database(session, ctx.database)
        _store_table(session=session, blobs=ctx.blobs, row=db, table=table)
        extra = []
        if table.flags.get("cfd_not_fitted_mach"):
            extra.append(
                {
                    "kind": "cfd_correction_not_fitted",
                    "count": len(table.flags["cfd_not_fitted_mach"]),
                    "mach": table.flags["cfd_not_fitted_mach"],
                    "message": f"fewer than {MIN_CFD_FOR_FIT} successful CFD directions at Mach "
                    f"{table.flags['cfd_not_fitted_mach']}: CFD values at their nodes, the uncorrected "
                    "surrogate elsewhere (no correction fitted)",
                }
            )
        if extra:
            db.warnings = list(db.warnings or []) + extra
        if failed:
            db.warnings = list(db.warnings or []) + [
                {
                    "kind": "cfd_orientations_failed",
                    "count": failed,
                    "message": f"{failed} of {db.chunks_total} flow-solver runs failed (after one safer "
                    "retry); the corrected surrogate fills their nodes (GET .../orientations has their "
                    "log tails)",
                }
            ]
        db.status = "ready"
        db.finished_at = utcnow()
        ctx.finish(session)
    return []
