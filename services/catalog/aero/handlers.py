"""Job bodies of the aero domain: ``aero_chunk`` computes one Mach number's slice of flow
directions, ``aero_assemble`` joins the chunks into the table.

A chunk writes its ``(k, 6)`` result as a blob and bumps ``chunks_done`` in the same
transaction as its job's ``done`` mark (fenced by the attempt number); the chunk that completes
the count enqueues the assemble job (fan-in through the database counter).
"""

from __future__ import annotations

import functools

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


def run_chunk(ctx: JobContext) -> list[int]:
    from fragmodel.aero.build import TablePlan, compute_chunk

    with ctx.sessions() as session:
        db = session.get(AeroDatabase, ctx.aero_database_id)
        if db is None:
            raise ValueError(f"aero database {ctx.aero_database_id} no longer exists")
        fragment = session.get(Fragment, db.fragment_id)
        plan = TablePlan.from_dict(db.parameters["plan"])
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
            job_id, created = jobs.enqueue(
                session=session,
                kind="aero_assemble",
                input_hash=input_hash("aero/assemble", {"database": db.input_hash}),
                payload={},
                aero_database_id=db.id,
            )
            if created:
                follow.append(job_id)
    return follow


def run_assemble(ctx: JobContext) -> list[int]:
    from fragmodel.aero.build import TablePlan, assemble_table

    with ctx.sessions() as session:
        db = session.get(AeroDatabase, ctx.aero_database_id)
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
