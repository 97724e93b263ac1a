"""Flow-solver coefficient tables (``method = "openfoam"``): one job per orientation on the aero queue.

Jobs of one database (all on the ``aero`` queue):

* ``cfd_mesh`` (one): meshes the fragment once (:func:`fragmodel.aero.openfoam.mesh_fragment`),
  stores the polyMesh archive as a blob (reused by every orientation and Mach number) and
  enqueues the orientation jobs (fan-out);
* ``cfd_orientation`` (one per flow direction and Mach number):
  :func:`fragmodel.aero.openfoam.run_orientation_with_retry` on the stored mesh (the free stream
  rotated, never the mesh; at most one retry with the documented safer settings); the outcome --
  coefficients, whether they settled, steps, cells, wall time, the solver log and the
  coefficient history as blobs, or the failure with its log tail -- is the job's JSON result
  blob. A failed orientation is recorded, not fatal: the table is completed without it;
* ``aero_assemble`` (one, enqueued by the orientation that completes the count): the whole table.
  The directions run are either every node of the table's grid (``options.directions`` absent:
  a CFD table, provenance ``cfd`` everywhere) or a chosen set of K directions (an integer K,
  spread evenly over the sphere and snapped to grid nodes, or a list of ``[alpha_deg,
  beta_deg]``): then :func:`fragmodel.aero.correction.corrected_table` fits a correction of the
  Newtonian surrogate to them, reports its leave-one-out error on held-out CFD directions, and
  fills the other nodes (provenance per node in the table's flags). Failed orientations are left
  to the corrected surrogate the same way.

The orientations and their logs are listed by ``GET .../aero-databases/{id}/orientations``.
OpenFOAM is optional at install: without it the method is refused with 422 naming the missing
programs, and ``/version`` does not list it.
"""

from __future__ import annotations

import json
import math

import numpy as np
from sqlalchemy import select

from services.catalog.aero.models import AeroDatabase
from services.catalog.blobs.store import BlobStore
from services.catalog.db import add_unless_hashed, utcnow
from services.catalog.errors import Invalid
from services.catalog.fragments import service as fragments
from services.catalog.fragments.models import Fragment
from services.catalog.hashing import input_hash
from services.catalog.jobs import service as jobs
from services.catalog.jobs.models import Job

METHOD = "openfoam"
RESULT_MEDIA_TYPE = "application/x-fragcat-cfd-orientation+json"
LOG_MEDIA_TYPE = "text/plain"
HISTORY_MEDIA_TYPE = "text/csv"
MESH_MEDIA_TYPE = "application/x-openfoam-polymesh+tar.gz"
MAX_ORIENTATIONS = 5000


def missing_programs() -> list[str]:
    from fragmodel.aero.openfoam import missing_programs as missing

    return missing()


def register_if_available() -> bool:
    """Register the provider when OpenFOAM and gmsh are installed; True if available."""
    if missing_programs():
        return False
    from fragmodel.aero.build import providers
    from fragmodel.aero.openfoam.provider import register

    if METHOD not in providers():
        register()
    return True


def choose_directions(plan, spec) -> list[int]:
    """Indices into ``plan.directions()`` of the orientations to run: all (``spec`` None), K
    spread over the sphere (``spec`` an int), or the nodes nearest given ``[alpha, beta]`` pairs
    (degrees). Mirror images are folded by the plan's symmetry (its compute nodes)."""
    from fragmodel.frames import flight_direction

    d = plan.directions()
    if spec is None:
        return list(range(len(d)))
    if isinstance(spec, bool) or not isinstance(spec, int | list):
        raise Invalid(
            "options.directions must be an integer K or a list of [alpha_deg, beta_deg]", field="options"
        )
    if isinstance(spec, int):
        if not 1 <= spec <= len(d):
            raise Invalid(
                f"options.directions={spec}: must be 1..{len(d)} (the grid's computed nodes)", field="options"
            )
        from fragmodel.frames import fibonacci_directions

        targets = fibonacci_directions(spec)
    else:
        try:
            ab = np.asarray(spec, dtype=float)
        except (TypeError, ValueError):
            raise Invalid(
                "options.directions must be a list of [alpha_deg, beta_deg] pairs", field="options"
            ) from None
        if ab.ndim != 2 or ab.shape[1] != 2 or not len(ab) or not np.all(np.isfinite(ab)):
            raise Invalid("options.directions must be a list of [alpha_deg, beta_deg] pairs", field="options")
        if np.any(np.abs(ab[:, 1]) > 90):
            raise Invalid("options.directions: beta_deg must be within [-90, 90]", field="options")
        targets = flight_direction(np.deg2rad(ab[:, 0]), np.deg2rad(ab[:, 1]))
    import itertools

    from fragmodel.aero.symmetry import PLANE_NORMAL_AXIS

    # every mirror image of a target is as good as the target (the plan computes one per orbit)
    flips = []
    for subset in itertools.product((False, True), repeat=len(plan.planes)):
        f = np.ones(3)
        for use, p in zip(subset, plan.planes, strict=True):
            if use:
                f[PLANE_NORMAL_AXIS[p]] *= -1
        flips.append(f)
    chosen: list[int] = []
    for t in np.atleast_2d(targets):
        best = int(np.argmax(np.max(np.stack([d @ (t * f) for f in flips]), axis=0)))
        if best not in chosen:
            chosen.append(best)
    return sorted(chosen)


def create_cfd(
    *,
    session,
    blobs: BlobStore,
    fragment: Fragment,
    mach: list[float],
    step_deg: float,
    symmetry,
    options: dict | None,
    reference_area_m2: float | None,
    reference_length_m: float | None,
) -> tuple[AeroDatabase, bool, list[int]]:
    """Plan a flow-solver table and queue its mesh job (which fans out the orientations)."""
    from fragmodel.aero.build import plan_table

    missing = missing_programs()
    if missing:
        raise Invalid(
            f"method 'openfoam' needs {', '.join(missing)}, not installed on this server "
            "(apt-get install openfoam; pip install gmsh); /version lists the methods available",
            field="method",
        )
    register_if_available()
    options = dict(options or {})
    spec = options.pop("directions", None)
    science = fragments.science_fragment(fragment=fragment, blobs=blobs)
    try:
        plan, _body = plan_table(
            science,
            mach,
            step_deg,
            method=METHOD,
            symmetry=symmetry,
            options=options,
            reference_area_m2=reference_area_m2,
            reference_length_m=reference_length_m,
        )
    except (ValueError, TypeError) as exc:
        raise Invalid(str(exc), field="options") from None
    chosen = choose_directions(plan, spec)
    n = len(chosen) * len(plan.compute_mach)
    if n > MAX_ORIENTATIONS:
        raise Invalid(
            f"{len(chosen)} directions x {len(plan.compute_mach)} Mach numbers = {n} flow-solver runs, above "
            f"{MAX_ORIENTATIONS}; give options.directions = K (e.g. 30) for a CFD-corrected surrogate",
            field="options",
        )
    plan_dict = plan.to_dict()
    cfd = {"directions": chosen, "mode": "full" if spec is None else "corrected"}
    digest = input_hash("aero/openfoam", {"fragment": fragment.input_hash, "plan": plan_dict, "cfd": cfd})
    existing = session.scalar(select(AeroDatabase).where(AeroDatabase.input_hash == digest))
    if existing is not None:
        return existing, False, []
    row = AeroDatabase(
        fragment_id=fragment.id,
        method=METHOD,
        parameters={"plan": plan_dict, "symmetry": symmetry, "options": options, "cfd": cfd},
        mach_list=plan.mach,
        step_deg=plan.step_deg,
        n_alpha=int(plan.grid()[0].size),
        n_beta=int(plan.grid()[1].size),
        reference_area_m2=plan.reference_area_m2,
        reference_length_m=plan.reference_length_m,
        status="queued",
        chunks_total=n,
        chunks_done=0,
        input_hash=digest,
    )
    row, created = add_unless_hashed(session, row, AeroDatabase)
    if not created:
        return row, False, []
    follow = _complete_from_earlier(session=session, blobs=blobs, row=row)
    if follow is not None:
        return row, True, follow
    job_id, _ = jobs.enqueue(
        session=session,
        kind="cfd_mesh",
        input_hash=mesh_input_hash(digest),
        payload={},
        aero_database_id=row.id,
    )
    return row, True, [job_id]


# ------------------------------------------------------------------------------ completion


def completion_key(fragment_hash: str, plan_dict: dict) -> str:
    """What two flow-solver databases must share for one to reuse the other's mesh and runs.

    The fragment and the whole plan (Mach list, grid step, symmetry planes, reference area and
    length, moment centre, the parsed mesh and solver options): everything but
    ``options.directions``, which only chooses which of the plan's ``(Mach, node)`` runs are done.
    Hashed like an input hash (canonical JSON, floats normalised), so a stored plan compares
    equal to a fresh one however its JSON round trip spelled the numbers."""
    return input_hash("aero/openfoam/completion", {"fragment": fragment_hash, "plan": plan_dict})


def mesh_input_hash(database_hash: str) -> str:
    """The input hash of one database's mesh job."""
    return input_hash("aero/openfoam/mesh", {"database": database_hash})


def orientation_input_hash(database_hash: str, index: int) -> str:
    """The input hash of one database's orientation job (one per database and index)."""
    return input_hash("aero/openfoam/orientation", {"database": database_hash, "index": index})


def earlier_databases(*, session, db: AeroDatabase) -> list[AeroDatabase]:
    """The other flow-solver databases of ``db``'s fragment whose plan matches (see
    :func:`completion_key`), oldest first; whatever their status (a failed or unfinished
    database's finished runs are as good as a ready one's)."""
    fragment = session.get_one(Fragment, db.fragment_id)
    key = completion_key(fragment.input_hash, db.parameters["plan"])
    rows = session.scalars(
        select(AeroDatabase)
        .where(
            AeroDatabase.fragment_id == db.fragment_id,
            AeroDatabase.method == METHOD,
            AeroDatabase.id != db.id,
        )
        .order_by(AeroDatabase.id)
    )
    return [
        r for r in rows if completion_key(fragment.input_hash, (r.parameters or {}).get("plan") or {}) == key
    ]


def mesh_donor(donors: list[AeroDatabase]) -> AeroDatabase | None:
    """The first of ``donors`` with a stored mesh (the same plan gives the same mesh: the mesh
    settings and the reference length are part of it)."""
    return next((d for d in donors if ((d.parameters or {}).get("cfd") or {}).get("mesh_sha256")), None)


def reusable_runs(
    *, session, blobs: BlobStore, donors: list[AeroDatabase], wanted
) -> dict[tuple[int, int], dict]:
    """The successful finished runs of ``donors`` at the ``(mach_index, node)`` pairs ``wanted``:
    ``{(mach_index, node): {"result_sha256", "reused_from_database", "reused_from_job",
    "computed_in_database"}}`` (the oldest donor's run when several have one). Failed runs are
    left out (the new database retries them); runs still queued or running are not waited for."""
    wanted = set(wanted)
    if not donors or not wanted:
        return {}
    order = {d.id: i for i, d in enumerate(donors)}
    rows = session.execute(
        select(Job.id, Job.aero_database_id, Job.payload, Job.result_sha256).where(
            Job.aero_database_id.in_(list(order)),
            Job.kind == "cfd_orientation",
            Job.status == "done",
            Job.result_sha256.is_not(None),
        )
    ).all()
    found: dict[tuple[int, int], dict] = {}
    from services.catalog.blobs.store import BlobNotFound

    for job_id, db_id, payload, sha in sorted(rows, key=lambda r: (order[r[1]], r[0])):
        payload = payload or {}
        key = (int(payload.get("mach_index", -1)), int(payload.get("node", -1)))
        if key not in wanted or key in found:
            continue
        try:
            record = json.loads(blobs.get(sha))
        except (BlobNotFound, ValueError):
            continue  # an unreadable result is not reused: the run is done again
        if record.get("failed"):
            continue
        found[key] = {
            "result_sha256": sha,
            "reused_from_database": db_id,
            "reused_from_job": job_id,
            "computed_in_database": payload.get("computed_in_database", db_id),
        }
    return found


def record_reused_run(*, session, db: AeroDatabase, payload: dict, reuse: dict) -> Job:
    """A finished orientation job of ``db`` whose result is an earlier database's run (the same
    result blob: content-addressed, and blobs are never deleted, so deleting the earlier database
    leaves this row and its blobs intact)."""
    return _add_done_job(
        session,
        kind="cfd_orientation",
        input_hash=orientation_input_hash(db.input_hash, payload["index"]),
        payload={**payload, **{k: v for k, v in reuse.items() if k != "result_sha256"}},
        aero_database_id=db.id,
        result_sha256=reuse["result_sha256"],
    )


def _add_done_job(session, *, kind: str, input_hash: str, payload: dict, aero_database_id: int,
                  result_sha256: str) -> Job:
    """A job row that is finished on creation (its result taken from another database; never claimed)."""
    now = utcnow()
    job = Job(kind=kind, input_hash=input_hash, payload=payload, status="done", attempts=0,
              aero_database_id=aero_database_id, result_sha256=result_sha256, started_at=now, finished_at=now)
    session.add(job)
    return job


def enqueue_orientations(*, session, db: AeroDatabase) -> list[int]:
    """Fan-out: one ``cfd_orientation`` job per run of ``db`` not yet recorded (a reused run
    already has its done job under the same input hash); the ids created."""
    follow = []
    for p in orientation_jobs(db):
        job_id, created = jobs.enqueue(
            session=session,
            kind="cfd_orientation",
            input_hash=orientation_input_hash(db.input_hash, p["index"]),
            payload=p,
            aero_database_id=db.id,
        )
        if created:
            follow.append(job_id)
    return follow


def _complete_from_earlier(*, session, blobs: BlobStore, row: AeroDatabase) -> list[int] | None:
    """Reuse what earlier databases with the same plan did: their mesh and every successful run
    at one of ``row``'s ``(Mach, node)`` pairs. Records the reuse (``parameters["cfd"]`` and the
    reused jobs' payloads) and returns the jobs to submit, or None when no mesh is reused (the
    caller queues the mesh job as usual; the reused runs are already counted)."""
    donors = earlier_databases(session=session, db=row)
    if not donors:
        return None
    wanted = {(p["mach_index"], p["node"]): p for p in orientation_jobs(row)}
    reused = reusable_runs(session=session, blobs=blobs, donors=donors, wanted=wanted)
    for key, reuse in reused.items():
        record_reused_run(session=session, db=row, payload=wanted[key], reuse=reuse)
    mesh_from = mesh_donor(donors)
    params = dict(row.parameters)
    cfd = dict(params["cfd"])
    cfd["reused"] = len(reused)
    cfd["reused_from_databases"] = sorted({r["reused_from_database"] for r in reused.values()})
    if mesh_from is not None:
        donor = mesh_from.parameters["cfd"]
        cfd.update(
            mesh_sha256=donor["mesh_sha256"], mesh=donor.get("mesh"), mesh_reused_from_database=mesh_from.id
        )
        # a done mesh job referencing the blob, as a database that meshed has (nothing to run)
        _add_done_job(
            session,
            kind="cfd_mesh",
            input_hash=mesh_input_hash(row.input_hash),
            payload={"reused_from_database": mesh_from.id},
            aero_database_id=row.id,
            result_sha256=donor["mesh_sha256"],
        )
    params["cfd"] = cfd
    row.parameters = params
    row.chunks_done = len(reused)
    session.flush()
    if row.chunks_done == row.chunks_total:  # nothing left to run: assemble at once
        from services.catalog.aero.handlers import _enqueue_assemble

        row.status = "running"
        return _enqueue_assemble(session, row)
    if mesh_from is None:
        return None
    row.status = "running"
    return enqueue_orientations(session=session, db=row)


def orientation_jobs(db: AeroDatabase) -> list[dict]:
    """The payloads of a database's orientation jobs, in order."""
    plan_dirs = db.parameters["cfd"]["directions"]
    compute_mach = db.parameters["plan"]["compute_mach"]
    return [
        {"index": i * len(plan_dirs) + j, "mach_index": i, "node": node}
        for i, _ in enumerate(compute_mach)
        for j, node in enumerate(plan_dirs)
    ]


def orientations(*, session, blobs: BlobStore, db: AeroDatabase) -> list[dict]:
    """Every orientation of a flow-solver database: inputs, state, outcome (``GET .../orientations``)."""
    from fragmodel.aero.build import TablePlan
    from fragmodel.frames import alpha_beta_from_direction

    plan = TablePlan.from_dict(db.parameters["plan"])
    d = plan.directions()
    rows = {
        (j.payload or {}).get("index"): j
        for j in session.scalars(
            select(Job).where(Job.aero_database_id == db.id, Job.kind == "cfd_orientation")
        )
    }
    out = []
    for p in orientation_jobs(db):
        a, b = (math.degrees(float(x)) for x in alpha_beta_from_direction(d[p["node"]]))
        job = rows.get(p["index"])
        item = {
            "index": p["index"],
            "mach": plan.compute_mach[p["mach_index"]],
            "alpha_deg": a,
            "beta_deg": b,
            "status": "pending" if job is None else job.status,
            "attempts": 0 if job is None else job.attempts,
        }
        if job is not None and (job.payload or {}).get("reused_from_database") is not None:
            item["reused_from_database"] = job.payload["reused_from_database"]
            item["computed_in_database"] = job.payload.get("computed_in_database")
        if job is not None and job.result_sha256:
            result = json.loads(blobs.get(job.result_sha256))
            item.update(result)
            item["status"] = "failed" if result.get("failed") else "done"
        elif job is not None and job.error:
            item["error"] = job.error
        out.append(item)
    return out
