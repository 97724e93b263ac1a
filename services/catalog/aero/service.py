"""Aero databases: plan a coefficient table, split it into orientation-chunk jobs, assemble it.

``fragmodel.aero.build`` does the science in three steps (``plan_table``, ``compute_chunk``,
``assemble_table``); this module maps them onto jobs:

* ``create_computed`` plans the table (grid, symmetry, reference quantities) in the request,
  stores the plan in ``parameters["plan"]`` and enqueues one ``aero_chunk`` job per Mach number
  and slice of ``FRAGCAT_AERO_CHUNK_DIRECTIONS`` independent directions;
* each chunk job writes its ``(k, 6)`` result as a blob and bumps ``chunks_done`` in the same
  transaction; the job that completes the last chunk enqueues the ``aero_assemble`` job
  (fan-in through the database counter);
* the assemble job joins the chunk results, stores the table (``to_npz_bytes``) and the summary
  (mean/min/max C_D at the first Mach number) and marks the database ready.
"""

from __future__ import annotations

import functools
import hashlib
from typing import TYPE_CHECKING, Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.catalog.aero.models import AeroDatabase
from services.catalog.blobs.store import BlobStore
from services.catalog.db import add_unless_hashed, utcnow
from services.catalog.errors import Conflict, Invalid, NotFound
from services.catalog.fragments import service as fragments
from services.catalog.fragments.models import Fragment
from services.catalog.hashing import input_hash
from services.catalog.jobs import service as jobs

# fragmodel (geometry: trimesh and scipy; aero: numba; ensemble) is imported inside the functions that
# use it, not here: this module is loaded when every API and worker process starts, and module-level
# science imports measured +3.6 s to `fragcat serve` answering /health (10.3 s instead of 6.7 s) and
# an embedded restart resuming its batches after 18-21 s instead of < 15 s
# (tests/services/test_runner_scale.py). `fragcat --help` loads none of it either way.
if TYPE_CHECKING:  # annotations only
    from fragmodel.aero import CoefficientTable

TABLE_MEDIA_TYPE = "application/x-fragmodel-coefficient-table+npz"


def available_methods() -> list[str]:
    """Methods this server can compute: the surrogate, and ``openfoam`` where it is installed."""

    from fragmodel.aero import providers
    from services.catalog.aero.cfd import register_if_available

    register_if_available()
    return providers()


def create_computed(
    *,
    session: Session,
    blobs: BlobStore,
    fragment: Fragment,
    method: str,
    mach: list[float],
    step_deg: float,
    symmetry: str | list = "auto",
    options: dict | None = None,
    reference_area_m2: float | None = None,
    reference_length_m: float | None = None,
    chunk_directions: int = 2048,
    max_points: int | None = None,
) -> tuple[AeroDatabase, bool, list[int]]:
    """Plan a table and queue its chunk jobs.

    Returns ``(database, created, job_ids)``: ``created`` is False (and ``job_ids`` empty) when
    the same input was submitted before. Submit ``job_ids`` to the runner after the commit.
    ``max_points`` bounds the grid (directions x Mach numbers, ``FRAGCAT_MAX_TABLE_POINTS``): it
    is checked before planning, since a 0.01-degree grid (648 million directions) would exhaust
    the server's memory in the request.
    """

    from fragmodel.aero.build import plan_table
    from fragmodel.aero.table import direction_grid

    if method == "openfoam":  # one flow-solver job per orientation (services/catalog/aero/cfd.py)
        return _create_cfd_checked(**locals())
    if method not in available_methods():
        raise Invalid(
            f"unknown method {method!r}; available: {', '.join(available_methods())} (or import a CSV table)",
            field="method",
        )
    if not mach:
        raise Invalid("mach must list at least one Mach number", field="mach")
    if fragment.source != "mesh":
        raise Invalid(
            f"fragment {fragment.id} has no mesh (it was given by its mass properties); "
            f"a computed coefficient table needs a surface mesh, import a table instead",
            field="fragment_id",
        )
    try:
        n_alpha, n_beta = (g.size for g in direction_grid(step_deg))
    except ValueError as exc:
        raise Invalid(str(exc), field="step_deg") from None
    points = n_alpha * n_beta * len(mach)
    if max_points is not None and points > max_points:
        raise Invalid(
            f"step_deg={step_deg:g} with {len(mach)} Mach number(s) is {n_alpha} x {n_beta} x {len(mach)} = "
            f"{points:,} grid points, above this service's limit of {max_points:,} "
            "(FRAGCAT_MAX_TABLE_POINTS); use a coarser step or fewer Mach numbers",
            field="step_deg",
        )
    science = fragments.science_fragment(fragment=fragment, blobs=blobs)
    try:
        plan, _body = plan_table(
            science,
            mach,
            step_deg,
            method=method,
            symmetry=symmetry,
            options=options,
            reference_area_m2=reference_area_m2,
            reference_length_m=reference_length_m,
        )
    except (ValueError, TypeError) as exc:  # TypeError: an option of the wrong type
        raise Invalid(str(exc)) from None
    plan_dict = plan.to_dict()
    digest = input_hash("aero/computed", {"fragment": fragment.input_hash, "plan": plan_dict})
    existing = session.scalar(select(AeroDatabase).where(AeroDatabase.input_hash == digest))
    if existing is not None:
        return existing, False, []
    a, b = plan.grid()
    k = plan.reduction().n_compute
    chunks = [
        (im, s, min(k, s + chunk_directions))
        for im in range(len(plan.compute_mach))
        for s in range(0, k, chunk_directions)
    ]
    row = AeroDatabase(
        fragment_id=fragment.id,
        method=method,
        parameters={"plan": plan_dict, "symmetry": symmetry, "options": options or {}},
        mach_list=plan.mach,
        step_deg=plan.step_deg,
        n_alpha=int(a.size),
        n_beta=int(b.size),
        reference_area_m2=plan.reference_area_m2,
        reference_length_m=plan.reference_length_m,
        status="queued",
        chunks_total=len(chunks),
        chunks_done=0,
        input_hash=digest,
    )
    row, created = add_unless_hashed(session, row, AeroDatabase)
    if not created:
        return row, False, []
    ids = []
    for index, (im, start, stop) in enumerate(chunks):
        job_id, _ = jobs.enqueue(
            session=session,
            kind="aero_chunk",
            input_hash=input_hash("aero/chunk", {"database": digest, "chunk": index}),
            payload={"chunk": index, "mach_index": im, "start": start, "stop": stop},
            aero_database_id=row.id,
        )
        ids.append(job_id)
    return row, True, ids


def _create_cfd_checked(
    *,
    session: Session,
    blobs: BlobStore,
    fragment: Fragment,
    method: str,
    mach: list[float],
    step_deg: float,
    symmetry: str | list,
    options: dict | None,
    reference_area_m2: float | None,
    reference_length_m: float | None,
    chunk_directions: int,
    max_points: int | None,
    **_: object,  # the rest of create_computed's locals()
) -> tuple[AeroDatabase, bool, list[int]]:
    from services.catalog.aero.cfd import create_cfd

    if not mach:
        raise Invalid("mach must list at least one Mach number", field="mach")
    if fragment.source != "mesh":
        raise Invalid(
            f"fragment {fragment.id} has no mesh (it was given by its mass properties); "
            "a flow-solver table needs a surface mesh",
            field="fragment_id",
        )
    return create_cfd(
        session=session,
        blobs=blobs,
        fragment=fragment,
        mach=mach,
        step_deg=step_deg,
        symmetry=symmetry,
        options=options,
        reference_area_m2=reference_area_m2,
        reference_length_m=reference_length_m,
    )


def import_csv(
    *,
    session: Session,
    blobs: BlobStore,
    fragment: Fragment,
    data: bytes,
    filename: str = "table.csv",
    mach: float | None = None,
    reference_area_m2: float | None = None,
    reference_length_m: float | None = None,
) -> tuple[AeroDatabase, bool]:
    """Validate a CSV table (``fragmodel.aero.csvio`` format) and store it as a ready database.

    ``mach`` is needed when the file has no mach column; the reference values override the file's.
    The same bytes (and overrides) for the same fragment return the existing database. The
    stored table has its moments about the fragment's centre of mass
    (``fragmodel.aero.table_for_fragment``: a file's ``moment_center_m``, or the mesh origin when
    the file gives none, is moved there), as ``fragmodel fly`` flies the same file.
    """

    from fragmodel.aero import CoefficientTable, table_for_fragment

    if not data:
        raise Invalid(f"{filename}: empty file", field="file")
    try:  # read from the uploaded bytes; messages name the uploaded file
        table = CoefficientTable.from_csv(
            data,
            name=filename,
            mach=mach,
            reference_area_m2=reference_area_m2,
            reference_length_m=reference_length_m,
        )
    except (ValueError, KeyError, UnicodeDecodeError) as exc:
        raise Invalid(str(exc), field="file") from None
    masses = fragments.science_fragment(fragment=fragment, blobs=None, mesh=False)
    table = table_for_fragment(table, masses, warn=False)  # the warning goes into row.warnings
    digest = input_hash(
        "aero/import",
        {
            "fragment": fragment.input_hash,
            "csv_sha256": hashlib.sha256(data).hexdigest(),
            "mach": mach,
            "reference_area_m2": reference_area_m2,
            "reference_length_m": reference_length_m,
        },
    )
    existing = session.scalar(select(AeroDatabase).where(AeroDatabase.input_hash == digest))
    if existing is not None:
        return existing, False
    row = AeroDatabase(
        fragment_id=fragment.id,
        method="import",
        parameters={"source_filename": filename, "source_method": table.method},
        mach_list=[float(m) for m in table.mach],
        step_deg=360.0 / table.alpha_deg.size,
        n_alpha=int(table.alpha_deg.size),
        n_beta=int(table.beta_deg.size),
        reference_area_m2=table.reference_area_m2,
        reference_length_m=table.reference_length_m,
        status="ready",
        chunks_total=0,
        chunks_done=0,
        input_hash=digest,
        finished_at=utcnow(),
    )
    _store_table(session=session, blobs=blobs, row=row, table=table)
    # add_unless_hashed (services.catalog.db, unannotated) returns (row or the existing one, created)
    stored: tuple[AeroDatabase, bool] = add_unless_hashed(session, row, AeroDatabase)
    return stored


def table_warnings(table: CoefficientTable) -> list[dict[str, Any]]:
    """What a user of the table should know, from its ``flags``, counted per kind:
    ``subsonic_extrapolated`` (Mach numbers scaled by the blunt-body drag law instead of computed),
    ``pole_rows_averaged`` (a file's values along a pole row disagreed and were averaged),
    ``moment_center_assumed`` (a CSV without a moment centre, read as the mesh origin, which is not
    the centre of mass: its moments were transferred on that assumption)."""
    flags = table.flags or {}
    out = []
    extrapolated = [float(m) for m in flags.get("subsonic_extrapolated_mach", []) or []]
    if extrapolated:
        ref = flags.get("subsonic_reference_mach")
        out.append(
            {
                "kind": "subsonic_extrapolated",
                "count": len(extrapolated),
                "mach": extrapolated,
                "message": f"Mach {', '.join(f'{m:g}' for m in extrapolated)} "
                f"{'is' if len(extrapolated) == 1 else 'are'} below the method's range: scaled from Mach "
                f"{ref:g} by the empirical blunt-body drag law ({flags.get('subsonic_law', 'subsonic law')}),"
                " not computed",
            }
        )
    spread = flags.get("pole_rows_averaged_max_spread")
    if spread:
        out.append(
            {
                "kind": "pole_rows_averaged",
                "count": 1,
                "max_spread": float(spread),
                "message": f"the values given along a pole row (one flow direction, beta = +-90 deg) "
                f"disagreed by up to {float(spread):.3g} and were averaged",
            }
        )
    moved = flags.get("moments_transferred_from_m")
    if moved is not None and flags.get("moment_center_defaulted"):
        com = [round(float(x), 9) for x in table.moment_center_m]
        out.append(
            {
                "kind": "moment_center_assumed",
                "count": 1,
                "from_m": [float(x) for x in moved],
                "to_m": [float(x) for x in table.moment_center_m],
                "message": "the CSV has no '# moment_center_m' line, which means the mesh origin "
                f"{[round(float(x), 9) for x in moved]} m; that is not the fragment's centre of mass "
                f"{com} m, so the moments were transferred from the origin (add the line if the solver "
                "used another point)",
            }
        )
    return out


def _store_table(*, session: Session, blobs: BlobStore, row: AeroDatabase, table: CoefficientTable) -> None:
    row.table_sha256 = blobs.put(session=session, data=table.to_npz_bytes(), media_type=TABLE_MEDIA_TYPE)
    row.warnings = table_warnings(table)
    summary = table.summary(0)
    row.cd_mean, row.cd_min, row.cd_max = (
        float(summary["mean_cd"]),
        float(summary["min_cd"]),
        float(summary["max_cd"]),
    )


def get_database(*, session: Session, fragment_id: int | None, aero_database_id: int) -> AeroDatabase:
    row = session.get(AeroDatabase, aero_database_id)
    if row is None or (fragment_id is not None and row.fragment_id != fragment_id):
        where = f" of fragment {fragment_id}" if fragment_id is not None else ""
        raise NotFound(f"aero database {aero_database_id}{where} not found")
    return row


def delete_database(*, session: Session, row: AeroDatabase, force: bool = False) -> None:
    """Delete an aero database (its jobs go with it); refused (Conflict) while ensembles use it,
    unless ``force`` (then they are deleted too). Locks the database row, then its ensembles (the
    order the job handlers and ``delete_fragment`` use)."""
    from services.catalog.ensembles.models import Ensemble

    session.scalar(select(AeroDatabase.id).where(AeroDatabase.id == row.id).with_for_update())
    users = session.scalars(
        select(Ensemble.id).where(Ensemble.aero_database_id == row.id).order_by(Ensemble.id).with_for_update()
    ).all()
    if users and not force:
        shown = ", ".join(str(i) for i in users[:10]) + (" ..." if len(users) > 10 else "")
        raise Conflict(
            f"aero database {row.id} is used by {len(users)} ensemble(s) ({shown}); delete them first "
            "(DELETE /ensembles/{id}) or pass force=true"
        )
    session.delete(row)
    session.flush()


def list_databases(*, session: Session, fragment_id: int, offset: int, limit: int) -> tuple[list, int]:
    cond = AeroDatabase.fragment_id == fragment_id
    count = session.scalar(select(func.count()).select_from(AeroDatabase).where(cond))
    rows = session.scalars(
        select(AeroDatabase).where(cond).order_by(AeroDatabase.id).offset(offset).limit(limit)
    )
    return list(rows), int(count or 0)


def load_table(*, blobs: BlobStore, row: AeroDatabase) -> CoefficientTable:
    """The coefficient table (``CoefficientTable``) of a ready aero database (Conflict if it is
    not ready), as stored: fly it through ``fragmodel.aero.table_for_fragment`` (the ensembles
    service does)."""
    if row.status != "ready" or not row.table_sha256:
        raise Conflict(
            f"aero database {row.id} is {row.status}, not ready" + (f": {row.error}" if row.error else "")
        )
    return _table_from_blob(blobs, row.table_sha256)


@functools.lru_cache(maxsize=16)
def _cached_table(sha: str, data: bytes) -> CoefficientTable:
    from fragmodel.aero import CoefficientTable

    return CoefficientTable.from_npz_bytes(data)


def _table_from_blob(blobs: BlobStore, sha: str) -> CoefficientTable:
    return _cached_table(sha, blobs.get(sha))
