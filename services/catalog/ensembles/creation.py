"""Creating, extending, reading, listing and deleting ensembles, and queueing their batches.

Member ``i`` of an ensemble draws from ``SeedSequence(root_seed, spawn_key=(i,))``
(:func:`fragmodel.ensemble.spec.member_rng`), so batches may run in any order on any worker and
``extend`` (members N..N+K-1) leaves the first N untouched. The members' jobs are sized from the
measured cost of a probe job (:func:`_enqueue_batches`), or ``FRAGCAT_ENSEMBLE_BATCH_SIZE``
members each when that is set.
"""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from services.catalog.aero import service as aero
from services.catalog.blobs.store import BlobStore
from services.catalog.db import add_unless_hashed
from services.catalog.ensembles.limits import EnsembleLimits, check_cost, check_request
from services.catalog.ensembles.models import Ensemble
from services.catalog.ensembles.spec import build_spec, stored_tree
from services.catalog.errors import Conflict, Invalid, NotFound
from services.catalog.fragments import service as fragments
from services.catalog.hashing import ensemble_input_hash, input_hash
from services.catalog.jobs import service as jobs

#: members of an ensemble's first job (the probe, whose measured cost sizes the rest) and of the
#: second, flown beside it; the smallest job the plan makes (two lane groups of the kernel)
PROBE_MEMBERS = 64
#: seconds per member-step assumed when the probe ran in a cold process (its wall time then
#: includes loading the compiled kernel): the lane kernel's one-core rate on the orientation
#: study is 4-5 M member-steps/s (docs/benchmarks.md, issue 13)
DEFAULT_SECONDS_PER_STEP = 0.25e-6
#: the plan's last jobs shrink by this factor of what is left (guided self-scheduling): the
#: workers run out of work within ~one small job of each other
TAIL_SHARE = 4


def member_cost_s(*, steps_per_member: float, seconds_per_step: float | None) -> float:
    """Predicted seconds to fly one member: its steps (from the probe, exact: a member's steps
    do not depend on the machine) times the seconds per member-step the probe measured, or
    :data:`DEFAULT_SECONDS_PER_STEP` when that measurement was not clean."""
    per_step = seconds_per_step if seconds_per_step and seconds_per_step > 0 else DEFAULT_SECONDS_PER_STEP
    return max(1.0, steps_per_member) * per_step


def plan_sizes(
    *, start: int, stop: int, member_cost_s: float, target_s: float, max_members: int
) -> list[tuple[int, int]]:
    """Split the members ``[start, stop)`` into job ranges of about ``target_s`` seconds of
    computation each (at ``member_cost_s`` a member), at least :data:`PROBE_MEMBERS` and at most
    ``max_members`` members, and none above an eighth of the members (so that a small ensemble
    still spreads over the workers); the last ranges shrink to a quarter of what is left, down
    to :data:`PROBE_MEMBERS`, so that the workers finish together."""
    total = stop - start
    if total <= 0:
        return []
    size = int(round(target_s / max(member_cost_s, 1e-9)))
    size = max(PROBE_MEMBERS, min(size, max_members, -(-total // 8)))
    out, s = [], start
    while s < stop:
        left = stop - s
        k = min(left, size, max(PROBE_MEMBERS, -(-left // TAIL_SHARE)))
        out.append((s, s + k))
        s += k
    return out


def enqueue_ranges(
    *,
    session: Session,
    ensemble: Ensemble,
    ranges,
    plan_from: int | None = None,
    plan_until: int | None = None,
) -> list[int]:
    """Enqueue one ``ensemble_batch`` job per member range ``(start, stop)``; the first one, with
    ``plan_until``, plans the members ``[plan_from, plan_until)`` when it lands. Returns the ids of
    the jobs created."""
    items = []
    for j, (s, e) in enumerate(ranges):
        payload: dict = {"start": s, "stop": e}
        if j == 0 and plan_until is not None:
            payload.update(plan_from=plan_from, plan_until=plan_until)
        items.append(
            (input_hash("ensemble/batch", {"ensemble": ensemble.input_hash, "start": s, "stop": e}), payload)
        )
    return jobs.enqueue_many(session=session, kind="ensemble_batch", jobs=items, ensemble_id=ensemble.id)


def _enqueue_batches(
    *, session: Session, ensemble: Ensemble, start: int, stop: int, batch: int | None
) -> list[int]:
    """The jobs of members ``[start, stop)``: ``batch`` members each when it is given
    (``FRAGCAT_ENSEMBLE_BATCH_SIZE``); otherwise (the default) a probe job of
    :data:`PROBE_MEMBERS` members, a second one beside it, and the rest planned by the probe
    from its measured cost (:func:`plan_sizes`, about ``FRAGCAT_ENSEMBLE_JOB_TARGET_S`` each)."""
    if batch is not None:
        return enqueue_ranges(
            session=session,
            ensemble=ensemble,
            ranges=[(s, min(stop, s + batch)) for s in range(start, stop, batch)],
        )
    first = (start, min(stop, start + PROBE_MEMBERS))
    second = (first[1], min(stop, first[1] + PROBE_MEMBERS))
    ranges = [first] + ([second] if second[1] > second[0] else [])
    rest = ranges[-1][1]
    if rest >= stop:
        return enqueue_ranges(session=session, ensemble=ensemble, ranges=ranges)
    return enqueue_ranges(session=session, ensemble=ensemble, ranges=ranges, plan_from=rest, plan_until=stop)


def _check_n(n: object, max_members: int, field: str) -> None:
    if isinstance(n, bool) or not isinstance(n, int) or n <= 0:
        raise Invalid(f"{field} must be a positive integer, got {n!r}", field=field)
    if n > max_members:
        raise Invalid(
            f"{field}={n} is above this service's maximum of {max_members} members "
            "(FRAGCAT_MAX_ENSEMBLE_MEMBERS)",
            field=field,
        )


def create_ensemble(
    *,
    session: Session,
    blobs: BlobStore,
    fragment_id: int,
    aero_database_id: int | None,
    tree: dict,
    max_members: int,
    batch_size: int | None,
    limits: EnsembleLimits | None = None,
) -> tuple[Ensemble, bool, list[int]]:
    """Validate and store an ensemble and queue its batches; ``(ensemble, created, job_ids)``.

    ``tree``: the ensemble tree of ``fragmodel.schema`` (the ``POST /ensembles`` body without the
    ids; the codec fills in the defaults). With ``aero_database_id`` its ``aero`` is omitted or
    ``{"kind": "table", "rate_damping": ...}``; without, an analytic model. ``limits``: the
    bounds of one request (:mod:`services.catalog.ensembles.limits`; None: their defaults).
    """

    from fragmodel.aero import table_for_fragment

    tree = dict(tree)
    n = tree.get("n")
    _check_n(n, max_members, "n")
    aero_model = tree.get("aero")
    kind = aero_model.get("kind") if isinstance(aero_model, dict) else None
    if aero_database_id is not None and aero_model is not None and kind != "table":
        raise Invalid(
            "give aero_database_id (a coefficient table) or an analytic aero model, not both",
            field="aero",
        )
    fragment = fragments.get_fragment(session=session, fragment_id=fragment_id)
    table, aero_hash = None, None
    if aero_database_id is not None:
        db = aero.get_database(session=session, fragment_id=None, aero_database_id=aero_database_id)
        if db.fragment_id != fragment.id:
            raise Invalid(
                f"aero database {db.id} belongs to fragment {db.fragment_id}, not {fragment.id}",
                field="aero_database_id",
            )
        table = aero.load_table(blobs=blobs, row=db)  # Conflict (409) while not ready
        aero_hash = db.input_hash
        tree["aero"] = {"kind": "table", **(aero_model or {})}
    elif aero_model is None or kind == "table":
        raise Invalid(
            "give aero_database_id (a coefficient table) or an analytic aero model "
            "({'kind': 'constant_drag', 'cd': ..., 'reference_area_m2': ...} or {'kind': 'none'})",
            field="aero_database_id",
        )
    # The spec's canonical form needs only the mass properties: the stored mesh is not read and
    # re-validated here (a repeat submission finds its row by the hash below, in milliseconds);
    # the batch jobs fly the full fragment.
    science = fragments.science_fragment(fragment=fragment, blobs=blobs, mesh=False)
    moved_from = None
    if table is not None:
        table = table_for_fragment(table, science, warn=False)
        # Flown with its moments moved to the centre of mass (issue 9): not the same computation
        # as an ensemble stored before, which flew the file's moments as they were.
        moved_from = table.flags.get("moments_transferred_from_m")
    spec = build_spec(science_fragment=science, table=table, tree=tree)  # Invalid naming the field
    spec_dict = spec.to_dict()  # the canonical v2 tree: what is stored and hashed
    limits = limits or EnsembleLimits()
    check_request(spec_dict, limits)
    check_cost(spec_dict, spec.n, limits)
    digest = ensemble_input_hash(
        fragment_hash=fragment.input_hash,
        aero_hash=aero_hash,
        tree=spec_dict,
        moments_transferred_from_m=moved_from,
    )
    existing = session.scalar(select(Ensemble).where(Ensemble.input_hash == digest))
    if existing is not None:
        return existing, False, []
    row = Ensemble(
        fragment_id=fragment.id,
        aero_database_id=aero_database_id,
        spec=spec_dict,
        root_seed=spec.seed,
        n_requested=spec.n,
        n_done=0,
        status="queued",
        input_hash=digest,
        compute_time_s=0.0,
    )
    row, created = add_unless_hashed(session, row, Ensemble)
    if not created:
        return row, False, []
    return row, True, _enqueue_batches(session=session, ensemble=row, start=0, stop=spec.n, batch=batch_size)


def extend_ensemble(
    *,
    session: Session,
    ensemble: Ensemble,
    additional: int,
    max_members: int,
    batch_size: int | None,
    limits: EnsembleLimits | None = None,
) -> list[int]:
    """Grow the ensemble by ``additional`` members (N..N+K-1, same root seed); returns job ids.
    The grown ensemble's estimated cost is bounded as a new one's (``limits``)."""
    if isinstance(additional, bool) or not isinstance(additional, int) or additional <= 0:
        raise Invalid(f"additional must be a positive integer, got {additional!r}", field="additional")
    # Lock the row: two concurrent extensions get consecutive, non-overlapping index ranges.
    locked = session.scalar(select(Ensemble).where(Ensemble.id == ensemble.id).with_for_update())
    if locked is None:  # deleted since the request read it
        raise NotFound(f"ensemble {ensemble.id} not found")
    session.refresh(locked)
    if locked.status == "failed":
        raise Conflict(f"ensemble {locked.id} failed ({locked.error}); create a new one")
    start = locked.n_requested
    _check_n(start + additional, max_members, "n_requested + additional")
    from fragmodel import schema

    check_cost(schema.decode_ensemble(stored_tree(locked), where=""), start + additional,
               limits or EnsembleLimits(), field="additional")
    locked.n_requested = start + additional
    locked.status = "running"
    locked.finished_at = None
    session.flush()
    return _enqueue_batches(
        session=session, ensemble=locked, start=start, stop=start + additional, batch=batch_size
    )


def get_ensemble(*, session: Session, ensemble_id: int) -> Ensemble:
    row = session.get(Ensemble, ensemble_id)
    if row is None:
        raise NotFound(f"ensemble {ensemble_id} not found")
    return row


def delete_ensemble(*, session: Session, ensemble: Ensemble) -> None:
    """Delete an ensemble with its members and jobs (a batch still running finds it gone and
    stops). Blobs (histories) stay: they are content-addressed and may be shared."""
    session.scalar(select(Ensemble.id).where(Ensemble.id == ensemble.id).with_for_update())
    session.delete(ensemble)
    session.flush()


def list_ensembles(
    *, session: Session, fragment_id: int | None, status: str | None, offset: int, limit: int
) -> tuple[list[Ensemble], int]:
    cond = []
    if fragment_id is not None:
        cond.append(Ensemble.fragment_id == fragment_id)
    if status is not None:
        cond.append(Ensemble.status == status)
    count = session.scalar(select(func.count()).select_from(Ensemble).where(*cond))
    rows = session.scalars(select(Ensemble).where(*cond).order_by(Ensemble.id).offset(offset).limit(limit))
    return list(rows), int(count or 0)
