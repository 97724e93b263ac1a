"""Creating, extending, reading, listing and deleting hazard studies, and queueing their jobs.

A study runs as three kinds of jobs (the jobs seam of the ensembles):

1. ``hazard_prepare`` (aero queue): the shapes' fragments and coefficient tables (built with the
   Newtonian surrogate when a shape has none, exactly as ``fragmodel hazard`` builds them), stored
   as blobs; then the batches of members ``[0, n_requested)``, in the same transaction;
2. ``hazard_batch`` (trajectories queue): members ``[start, stop)`` flown by
   :func:`fragmodel.hazard.run.fly_members`, stored once (``hazard_batches``, unique on
   ``(study_id, start)``); the batch that completes the count enqueues
3. ``hazard_assemble`` (trajectories queue): every batch's members, in member order, through
   :func:`fragmodel.hazard.run.assemble_result` (what ``run_hazard`` ends with), and the files of
   ``fragmodel hazard`` (hazard.json, hazard.nc, members.parquet, crossings.parquet, the figures,
   report.html) stored as blobs.

Member ``i`` of a study draws from its own random streams (``SeedSequence(seed, spawn_key=(i,))``
and ``(i, 1)``), so batches may run in any order on any worker, and ``extend`` (members
``N..N+K-1``) keeps the first N: the study extended to 4n is the study of 4n.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.catalog.blobs.store import BlobStore
from services.catalog.db import add_unless_hashed
from services.catalog.errors import Conflict, Invalid, NotFound
from services.catalog.hashing import input_hash
from services.catalog.hazard.models import HazardStudy
from services.catalog.jobs import service as jobs

#: media type of a batch's members (``HazardMembers.to_npz_bytes``)
MEMBERS_MEDIA_TYPE = "application/x-fragcat-hazard-members+npz"
#: media type of a shape's coefficient table (``CoefficientTable.to_npz_bytes``)
TABLE_MEDIA_TYPE = "application/x-fragmodel-table+npz"
#: the files of ``fragmodel hazard`` that a study stores, by name -> media type
OUTPUT_MEDIA_TYPES = {
    ".json": "application/json",
    ".nc": "application/x-netcdf",
    ".parquet": "application/vnd.apache.parquet",
    ".png": "image/png",
    ".html": "text/html; charset=utf-8",
}
#: keys of the TOML tree that name files on the submitter's machine: the catalogue takes none
_PATH_KEYS = {"mesh": "shapes[{i}].mesh", "table": "shapes[{i}].table"}


def _refuse_paths(tree: dict) -> None:
    """The catalogue reads no file named in a request: a mesh is a stored fragment, a table a
    stored aero database, and the zones CSV is not taken yet."""
    src = tree.get("source")
    if isinstance(src, dict) and src.get("csv") is not None:
        raise Invalid(
            "source.csv: the catalogue takes no file paths, and a zones source is not taken yet: "
            "run it with `fragmodel hazard`, or give a cylinder or isotropic source",
            field="source.csv",
        )
    shapes = tree.get("shapes")
    for i, sh in enumerate(shapes if isinstance(shapes, list) else []):
        if not isinstance(sh, dict):
            continue
        if sh.get("kind") == "mesh" or sh.get("mesh") is not None:
            raise Invalid(
                f"shapes[{i}].mesh: the catalogue takes no file paths: upload the mesh (POST /fragments "
                "or `fragcat fragment add`) and give kind = 'catalogue' with its fragment_id",
                field=f"shapes[{i}].mesh",
            )
        if sh.get("table") is not None:
            raise Invalid(
                f"shapes[{i}].table: the catalogue takes no file paths: import the table (POST "
                "/fragments/{id}/aero-databases) and give its aero_database_id",
                field=f"shapes[{i}].table",
            )


def decode(tree: Any):
    """The :class:`fragmodel.hazard.config.HazardConfig` of a request's tree (the ``fragmodel
    hazard`` TOML as JSON), by the library's own codec; Invalid (422) naming the key path."""
    from fragmodel.hazard.config import parse_hazard
    from fragmodel.schema import SchemaError

    if not isinstance(tree, dict):
        raise Invalid("a hazard study is a JSON object (the sections of the hazard TOML)")
    _refuse_paths(tree)
    try:
        return parse_hazard(tree, None)
    except SchemaError as exc:
        raise Invalid(str(exc), field=exc.path or None) from None
    except ValueError as exc:
        msg = str(exc)
        head = msg.split(":", 1)[0]
        raise Invalid(msg, field=head if head and " " not in head else None) from None


def config_of(study: HazardStudy):
    """The stored study's configuration (its canonical tree decoded again)."""
    from fragmodel.hazard.config import parse_hazard

    return parse_hazard(study.spec, None)


def _check_n(n: int, max_members: int, field: str) -> None:
    if n > max_members:
        raise Invalid(
            f"{field}={n} is above this service's maximum of {max_members} members "
            "(FRAGCAT_MAX_HAZARD_MEMBERS)",
            field=field,
        )


def _references(session: Session, config) -> dict:
    """The identity of every catalogue shape's fragment and table (part of the input hash);
    NotFound for a missing fragment or table, Invalid for a table of another fragment,
    Conflict (409) for a table not ready yet."""
    from services.catalog.aero import service as aero
    from services.catalog.fragments import service as fragments

    refs: dict[str, Any] = {}
    for i, sh in enumerate(config.shapes):
        if sh.kind != "catalogue":
            continue
        frag = fragments.get_fragment(session=session, fragment_id=sh.fragment_id)
        ref = {"fragment": frag.input_hash, "table": None}
        if sh.aero_database_id is not None:
            db = aero.get_database(session=session, fragment_id=None, aero_database_id=sh.aero_database_id)
            if db.fragment_id != frag.id:
                raise Invalid(
                    f"shapes[{i}].aero_database_id: aero database {db.id} belongs to fragment "
                    f"{db.fragment_id}, not {frag.id}",
                    field=f"shapes[{i}].aero_database_id",
                )
            if db.status != "ready":
                raise Conflict(
                    f"shapes[{i}].aero_database_id: aero database {db.id} is {db.status}, not ready"
                )
            ref["table"] = db.table_sha256
        elif frag.source != "mesh" and config.aero.kind == "table":
            raise Invalid(
                f"shapes[{i}].aero_database_id: fragment {frag.id} has mass properties only (no mesh), so "
                "no table can be built for it: give one of its aero databases",
                field=f"shapes[{i}].aero_database_id",
            )
        refs[str(i)] = ref
    return refs


def create_study(*, session: Session, tree: Any, max_members: int) -> tuple[HazardStudy, bool, list[int]]:
    """Validate and store a hazard study and queue its first job; ``(study, created, job_ids)``.
    The same description (and the same stored fragments and tables) finds the same study."""
    config = decode(tree)
    n = int(config.ensemble.n)
    _check_n(n, max_members, "ensemble.n")
    spec = config.to_dict()
    digest = input_hash("hazard_study", {"tree": spec, "references": _references(session, config)})
    existing = session.scalar(select(HazardStudy).where(HazardStudy.input_hash == digest))
    if existing is not None:
        return existing, False, []
    row = HazardStudy(
        spec=spec,
        seed=int(config.ensemble.seed),
        n_requested=n,
        n_done=0,
        status="queued",
        input_hash=digest,
        compute_time_s=0.0,
    )
    row, created = add_unless_hashed(session, row, HazardStudy)
    if not created:
        return row, False, []
    job_id, _ = jobs.enqueue(
        session=session,
        kind="hazard_prepare",
        input_hash=input_hash("hazard/prepare", {"study": row.input_hash}),
        payload={},
        hazard_study_id=row.id,
    )
    return row, True, [job_id]


def enqueue_batches(*, session: Session, study: HazardStudy, start: int, stop: int, batch: int) -> list[int]:
    """One ``hazard_batch`` job per ``batch`` members of ``[start, stop)`` (the ranges of a
    study never overlap: creation tiles ``[0, n)``, each extension tiles what it adds)."""
    items = [
        (
            input_hash("hazard/batch", {"study": study.input_hash, "start": s, "stop": min(stop, s + batch)}),
            {"start": s, "stop": min(stop, s + batch)},
        )
        for s in range(start, stop, batch)
    ]
    return jobs.enqueue_many(session=session, kind="hazard_batch", jobs=items, hazard_study_id=study.id)


def enqueue_assemble(*, session: Session, study: HazardStudy) -> list[int]:
    """The study's fan-in job for its current size (one per size: enqueued twice, it is one job)."""
    job_id, created = jobs.enqueue(
        session=session,
        kind="hazard_assemble",
        input_hash=input_hash("hazard/assemble", {"study": study.input_hash, "n": study.n_requested}),
        payload={"n": study.n_requested},
        hazard_study_id=study.id,
    )
    return [job_id] if created else []


def lock(session: Session, study_id: int) -> HazardStudy:
    """The study's row, locked against other writers of its counters (FOR NO KEY UPDATE)."""
    row = session.scalar(
        select(HazardStudy).where(HazardStudy.id == study_id).with_for_update(key_share=True)
    )
    if row is None:
        raise NotFound(f"hazard study {study_id} not found")
    session.refresh(row)
    return row


def extend_study(
    *, session: Session, study: HazardStudy, additional: int, max_members: int, batch: int
) -> list[int]:
    """Grow the study by ``additional`` members (N..N+K-1); returns the job ids. The summary
    stored for N members stays readable until the study of N+K is assembled."""
    locked = lock(session, study.id)
    if locked.status == "failed":
        raise Conflict(f"hazard study {locked.id} failed ({locked.error}); create a new one")
    start = locked.n_requested
    _check_n(start + additional, max_members, "n_requested + additional")
    locked.n_requested = start + additional
    locked.status = "running" if locked.shapes is not None else "queued"
    locked.finished_at = None
    session.flush()
    if locked.shapes is None:  # not prepared yet: the prepare job queues [0, n_requested) itself
        return []
    return enqueue_batches(session=session, study=locked, start=start, stop=start + additional, batch=batch)


def get_study(*, session: Session, study_id: int) -> HazardStudy:
    row = session.get(HazardStudy, study_id)
    if row is None:
        raise NotFound(f"hazard study {study_id} not found")
    return row


def delete_study(*, session: Session, study: HazardStudy) -> None:
    """Delete a study with its batches and jobs (a batch still running finds it gone and stops).
    The blobs stay: they are content-addressed and may be shared."""
    session.scalar(select(HazardStudy.id).where(HazardStudy.id == study.id).with_for_update())
    session.delete(study)
    session.flush()


def list_studies(
    *, session: Session, status: str | None, offset: int, limit: int, newest_first: bool = False
) -> tuple[list[HazardStudy], int]:
    cond = [] if status is None else [HazardStudy.status == status]
    count = session.scalar(select(func.count()).select_from(HazardStudy).where(*cond))
    order = HazardStudy.id.desc() if newest_first else HazardStudy.id
    rows = session.scalars(select(HazardStudy).where(*cond).order_by(order).offset(offset).limit(limit))
    return list(rows), int(count or 0)


def require_assembled(study: HazardStudy) -> dict:
    """The study's files by name; Conflict (409) before it is first assembled."""
    if not study.outputs or study.summary is None:
        raise Conflict(
            f"hazard study {study.id} is {study.status} ({study.n_done} of {study.n_requested} members "
            "flown): its summary and files are written when the last batch lands"
        )
    return study.outputs


def output(*, blobs: BlobStore, study: HazardStudy, name: str) -> bytes:
    """One of the study's files (``hazard.json``, ``hazard.nc``, ``members.parquet``, a figure);
    Conflict (409) before the study is assembled, NotFound for a name it does not have."""
    outputs = require_assembled(study)
    sha = outputs.get(name)
    if sha is None:
        raise NotFound(f"hazard study {study.id} has no file {name!r}; it has {', '.join(sorted(outputs))}")
    return blobs.get(sha)
