"""Ensembles: validate a spec with ``fragmodel.ensemble``, queue member batches, store results.

Member ``i`` of an ensemble draws from ``SeedSequence(root_seed, spawn_key=(i,))``
(:func:`fragmodel.ensemble.spec.member_rng`), so batches may run in any order on any worker and
``extend`` (members N..N+K-1) leaves the first N untouched. One ``ensemble_batch`` job per
``FRAGCAT_ENSEMBLE_BATCH_SIZE`` members; a batch inserts its members with
``ON CONFLICT (ensemble_id, member_index) DO NOTHING``, bumps ``n_done`` by the rows actually
inserted and refreshes the summary statistics, in one transaction that holds the ensemble row's
lock (so concurrent batches serialise their summaries and none is lost).
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
from sqlalchemy import and_, func, select
from sqlalchemy.orm import Session

from services.catalog.aero import service as aero
from services.catalog.aero.models import AeroDatabase
from services.catalog.blobs.store import BlobStore
from services.catalog.db import add_unless_hashed, utcnow
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.errors import Conflict, Invalid, NotAvailable, NotFound
from services.catalog.fragments import service as fragments
from services.catalog.fragments.models import Fragment
from services.catalog.hashing import input_hash
from services.catalog.jobs import service as jobs

INSERT_ROWS = 500  # members per INSERT statement (~25 parameters each)
SUMMARY_REFRESH_S = 5.0  # refresh the statistics at most this often while batches land (and at the end)
MEMBER_FILTERS = ("stop_reason", "tumbling")
#: Values of the member filter ``tumbling`` (``fragmodel.ensemble.tumbling`` classes; unclassified
#: members, e.g. of an ensemble without histories, have an empty class).
TUMBLING_FILTER = {"max": "max", "min": "min", "other": "other", "unclassified": ""}
MEMBER_SORTABLE = (
    "member_index",
    "distance_m",
    "time_s",
    "final_speed_m_s",
    "final_angular_speed_rad_s",
    "final_drift_m",
    "initial_angular_speed_rad_s",
)
FIGURES = (
    "distance_histogram",
    "angular_speed_histogram",
    "drift_boxplots",
    "trajectories",
    "velocity_distance",
)


#: Keys accepted in the API's ``options`` (FlightConfig), ``sampling`` and ``sampling.initial``.
OPTION_KEYS = ("environment", "integrator", "rate_damping", "drift_stations_m", "history_every")
SAMPLING_KEYS = (
    "initial",
    "attitude",
    "angular_speed_deg_s",
    "speed_sigma_m_s",
    "direction_cone_deg",
    "scale",
)
INITIAL_KEYS = ("position_m", "velocity_m_s", "quaternion", "omega_body_rad_s")


def _check_keys(d, allowed: tuple, where: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be an object")
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise ValueError(f"unknown {where} key(s) {unknown}; allowed: {', '.join(allowed)}")


def _deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def build_spec(
    *,
    science_fragment,
    table,
    n: int,
    seed: int,
    stop: dict,
    options: dict | None = None,
    sampling: dict | None = None,
    aero_model: dict | None = None,
    label: str = "ensemble",
):
    """A validated ``fragmodel.ensemble.EnsembleSpec`` from the API's pieces.

    ``stop`` are the StopConditions fields, ``options`` the rest of the FlightConfig (environment,
    integrator, rate_damping, drift_stations_m, history_every) merged over the defaults,
    ``sampling`` the initial-condition distributions (initial, attitude, angular_speed_deg_s,
    speed_sigma_m_s, direction_cone_deg, scale) merged over the spec's defaults, ``aero_model``
    an analytic model dict when there is no table. A ValueError names what is wrong.
    """
    from fragmodel.ensemble.spec import EnsembleSpec
    from fragmodel.flight.api import ConstantDrag, FlightConfig, NoAero, StopConditions

    if not isinstance(stop, dict):
        raise ValueError("stop must be an object of stop conditions")
    _check_keys(options or {}, OPTION_KEYS, "options")
    _check_keys(sampling or {}, SAMPLING_KEYS, "sampling")
    if isinstance((sampling or {}).get("initial"), dict):
        _check_keys(sampling["initial"], INITIAL_KEYS, "sampling.initial")
    _check_keys(stop, tuple(f.name for f in dataclasses.fields(StopConditions)), "stop")
    for key, value in stop.items():  # strict: "10" or true is not a speed
        if key == "ground":
            ok = isinstance(value, bool)
        else:
            ok = value is None or (isinstance(value, int | float) and not isinstance(value, bool))
        if not ok:
            want = "true or false" if key == "ground" else "a number (or null)"
            raise Invalid(f"stop.{key} must be {want}, got {value!r}", field=f"stop.{key}")
    try:
        stops = StopConditions(**stop)
    except TypeError as exc:
        raise ValueError(f"stop: {exc}") from None
    if table is None:
        am = aero_model or {"kind": "none"}
        aero_obj = (
            ConstantDrag(am.get("cd"), am.get("reference_area_m2"))
            if am.get("kind") == "constant_drag"
            else NoAero()
        )
    else:
        aero_obj = table
    default = EnsembleSpec(
        fragment=science_fragment, aero=aero_obj, config=FlightConfig(stops=stops), n=n, seed=seed
    ).to_dict()
    d = _deep_merge(default, sampling or {})
    d["config"] = _deep_merge(default["config"], options or {})
    d["config"]["stops"] = {**default["config"]["stops"], **stop}
    if table is None and aero_model is not None:
        d["aero"] = aero_model
    d.update({"n": n, "seed": seed, "label": label})
    spec = EnsembleSpec.from_dict(d, science_fragment, table)
    check_flight(spec)
    return spec


#: Largest fixed RK4 step accepted (s): 100 times the report's 1e-5 s. A 2.5 km/s fragment moves
#: 2.5 m in it; any larger step integrates nothing useful (every member of a dt_s = 1e9 request
#: "failed" and the ensemble still ended done).
MAX_RK4_DT_S = 1e-3


def check_flight(spec) -> None:
    """Refuse flights that are valid numbers but cannot give a useful answer (Invalid, naming the
    field): a stop speed at or above the initial speed (every member stops at distance 0), an RK4
    step above :data:`MAX_RK4_DT_S` or longer than the stop time."""
    stops = spec.config.stops
    v0 = np.asarray(spec.velocity_m_s, dtype=float)
    speed0 = float(np.linalg.norm(v0))
    if stops.speed_m_s is not None and stops.speed_m_s >= speed0:
        raise Invalid(
            f"stop.speed_m_s={stops.speed_m_s:g} m/s is not below the initial speed {speed0:g} m/s "
            "(sampling.initial.velocity_m_s): every member would stop at once",
            field="stop.speed_m_s",
        )
    if stops.horizontal_speed_m_s is not None and stops.horizontal_speed_m_s >= v0[0]:
        raise Invalid(
            f"stop.horizontal_speed_m_s={stops.horizontal_speed_m_s:g} m/s is not below the initial "
            f"horizontal (x) speed {v0[0]:g} m/s (sampling.initial.velocity_m_s): every member would "
            "stop at once",
            field="stop.horizontal_speed_m_s",
        )
    integ = spec.config.integrator
    if integ.method == "rk4":
        if integ.dt_s > MAX_RK4_DT_S:
            raise Invalid(
                f"options.integrator.dt_s={integ.dt_s:g} s is above the largest accepted RK4 step "
                f"{MAX_RK4_DT_S:g} s (the report uses 1e-5 s)",
                field="options.integrator.dt_s",
            )
        if stops.time_s is not None and integ.dt_s > stops.time_s:
            raise Invalid(
                f"options.integrator.dt_s={integ.dt_s:g} s is longer than the whole flight "
                f"(stop.time_s={stops.time_s:g} s)",
                field="options.integrator.dt_s",
            )


def _science(
    *, session: Session, blobs: BlobStore, ensemble: Ensemble, n: int | None = None, mesh: bool = True
):
    """The ``EnsembleSpec`` of a stored ensemble. ``mesh=False`` builds the fragment from its
    stored mass properties (the same floats the mesh gave) without reading and re-validating the
    mesh: what a batch needs to fly (re-validating cost ~0.3 s a job on the example fragment)."""
    from fragmodel.aero import table_for_fragment
    from fragmodel.ensemble.spec import EnsembleSpec

    fragment = session.get(Fragment, ensemble.fragment_id)
    science = fragments.science_fragment(fragment=fragment, blobs=blobs, mesh=mesh)
    table = None
    if ensemble.aero_database_id is not None:
        table = aero.load_table(blobs=blobs, row=session.get(AeroDatabase, ensemble.aero_database_id))
        # moments about this fragment's centre of mass, as `fragmodel fly` flies a table (a no-op
        # for computed tables and for imports stored since issue 9, which are moved at import)
        table = table_for_fragment(table, science, warn=False)
    d = dict(ensemble.spec)
    d["n"] = int(n or ensemble.n_requested)
    return EnsembleSpec.from_dict(d, science, table)


def _enqueue_batches(*, session: Session, ensemble: Ensemble, start: int, stop: int, batch: int) -> list[int]:
    ids = []
    for s in range(start, stop, batch):
        e = min(stop, s + batch)
        job_id, created = jobs.enqueue(
            session=session,
            kind="ensemble_batch",
            input_hash=input_hash("ensemble/batch", {"ensemble": ensemble.input_hash, "start": s, "stop": e}),
            payload={"start": s, "stop": e},
            ensemble_id=ensemble.id,
        )
        if created:
            ids.append(job_id)
    return ids


def _check_n(n: int, max_members: int, field: str) -> None:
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
    n: int,
    seed: int,
    stop: dict,
    options: dict | None,
    sampling: dict | None,
    aero_model: dict | None,
    label: str,
    max_members: int,
    batch_size: int,
) -> tuple[Ensemble, bool, list[int]]:
    """Validate and store an ensemble and queue its batches; ``(ensemble, created, job_ids)``."""
    _check_n(n, max_members, "n")
    if aero_database_id is not None and aero_model is not None:
        raise Invalid(
            "give aero_database_id (a coefficient table) or aero (an analytic model), not both",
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
    elif aero_model is None:
        raise Invalid(
            "give aero_database_id (a coefficient table) or an analytic aero model "
            "({'kind': 'constant_drag', 'cd': ..., 'reference_area_m2': ...} or {'kind': 'none'})",
            field="aero_database_id",
        )
    # The spec's canonical form needs only the mass properties: the stored mesh is not read and
    # re-validated here (a repeat submission finds its row by the hash below, in milliseconds);
    # the batch jobs fly the full fragment.
    science = fragments.science_fragment(fragment=fragment, blobs=blobs, mesh=False)
    hashed = {"fragment": fragment.input_hash, "aero": aero_hash}
    if table is not None:
        from fragmodel.aero import table_for_fragment

        table = table_for_fragment(table, science, warn=False)
        moved_from = table.flags.get("moments_transferred_from_m")
        if moved_from is not None:
            # Flown with its moments moved to the centre of mass (issue 9): not the same computation
            # as an ensemble stored before, which flew the file's moments as they were.
            hashed["moments_transferred_from_m"] = moved_from
    try:
        spec = build_spec(
            science_fragment=science,
            table=table,
            n=n,
            seed=seed,
            stop=stop,
            options=options,
            sampling=sampling,
            aero_model=aero_model,
            label=label,
        )
    except (ValueError, TypeError) as exc:  # TypeError: a field of the wrong type
        raise Invalid(str(exc), field="spec") from None
    spec_dict = spec.to_dict()
    digest = input_hash("ensemble", {**hashed, "spec": spec_dict})
    existing = session.scalar(select(Ensemble).where(Ensemble.input_hash == digest))
    if existing is not None:
        return existing, False, []
    row = Ensemble(
        fragment_id=fragment.id,
        aero_database_id=aero_database_id,
        spec=spec_dict,
        root_seed=seed,
        n_requested=n,
        n_done=0,
        status="queued",
        input_hash=digest,
        compute_time_s=0.0,
    )
    row, created = add_unless_hashed(session, row, Ensemble)
    if not created:
        return row, False, []
    return row, True, _enqueue_batches(session=session, ensemble=row, start=0, stop=n, batch=batch_size)


def extend_ensemble(
    *, session: Session, ensemble: Ensemble, additional: int, max_members: int, batch_size: int
) -> list[int]:
    """Grow the ensemble by ``additional`` members (N..N+K-1, same root seed); returns job ids."""
    if isinstance(additional, bool) or not isinstance(additional, int) or additional <= 0:
        raise Invalid(f"additional must be a positive integer, got {additional!r}", field="additional")
    # Lock the row: two concurrent extensions get consecutive, non-overlapping index ranges.
    locked = session.scalar(select(Ensemble).where(Ensemble.id == ensemble.id).with_for_update())
    session.refresh(locked)
    if locked.status == "failed":
        raise Conflict(f"ensemble {locked.id} failed ({locked.error}); create a new one")
    start = locked.n_requested
    _check_n(start + additional, max_members, "n_requested + additional")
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


# ------------------------------------------------------------------------------ members


def member_conditions(
    *,
    ensemble_id: int,
    stop_reason: str | None = None,
    tumbling: str | None = None,
    distance_min_m: float | None = None,
    distance_max_m: float | None = None,
    index_min: int | None = None,
    index_max: int | None = None,
) -> list:
    cond = [TrajectoryMember.ensemble_id == ensemble_id]
    if stop_reason is not None:
        cond.append(TrajectoryMember.stop_reason == stop_reason)
    if tumbling is not None:
        if tumbling not in TUMBLING_FILTER:
            raise Invalid(
                f"unknown tumbling class {tumbling!r}; use one of {', '.join(TUMBLING_FILTER)}",
                field="tumbling",
            )
        cond.append(TrajectoryMember.tumbling == TUMBLING_FILTER[tumbling])
    if distance_min_m is not None:
        cond.append(TrajectoryMember.distance_m >= distance_min_m)
    if distance_max_m is not None:
        cond.append(TrajectoryMember.distance_m <= distance_max_m)
    if index_min is not None:
        cond.append(TrajectoryMember.member_index >= index_min)
    if index_max is not None:
        cond.append(TrajectoryMember.member_index <= index_max)
    return cond


def list_members(
    *, session: Session, conditions: list, sort: str = "member_index", offset: int = 0, limit: int | None = 50
) -> tuple[list[TrajectoryMember], int]:
    key = sort.lstrip("-")
    if key not in MEMBER_SORTABLE:
        raise Invalid(
            f"cannot sort members by {sort!r}; use one of {', '.join(MEMBER_SORTABLE)}", field="sort"
        )
    column = getattr(TrajectoryMember, key)
    order = column.desc() if sort.startswith("-") else column.asc()
    count = session.scalar(select(func.count()).select_from(TrajectoryMember).where(*conditions))
    q = (
        select(TrajectoryMember)
        .where(*conditions)
        .order_by(order, TrajectoryMember.member_index)
        .offset(offset)
    )
    if limit is not None:
        q = q.limit(limit)
    return list(session.scalars(q)), int(count or 0)


def get_member(*, session: Session, ensemble_id: int, member_index: int) -> TrajectoryMember:
    row = session.scalar(
        select(TrajectoryMember).where(
            TrajectoryMember.ensemble_id == ensemble_id, TrajectoryMember.member_index == member_index
        )
    )
    if row is None:
        raise NotFound(
            f"member {member_index} of ensemble {ensemble_id} not found (not computed yet, or beyond n)"
        )
    return row


def stations_of(ensemble: Ensemble) -> list[float]:
    return [float(x) for x in ensemble.spec.get("config", {}).get("drift_stations_m", [])]


#: Where each vector column of ``fragmodel.ensemble.results.MEMBER_COLUMNS`` is stored in a
#: member row: a JSON object and its key, or the row's own columns.
_STORED_VECTORS = {
    "initial_position_m": ("initial_state", "position_m"),
    "initial_velocity_m_s": ("initial_state", "velocity_m_s"),
    "initial_quaternion": ("initial_state", "quaternion"),
    "initial_omega_body_rad_s": ("initial_state", "omega_body_rad_s"),
    "final_position_m": ("final_x_m", "final_y_m", "final_z_m"),
    "final_velocity_m_s": ("final_state", "velocity_m_s"),
    "final_quaternion": ("final_state", "quaternion"),
    "final_omega_body_rad_s": ("final_state", "omega_body_rad_s"),
    "tumbling_alignment": (
        "tumbling_alignment_max_axis",
        "tumbling_alignment_mid_axis",
        "tumbling_alignment_min_axis",
    ),
}
_STORED_STATIONS = {
    "station_drift_m": "drift_m",
    "station_speed_m_s": "speed_m_s",
    "station_angular_speed_rad_s": "angular_speed_rad_s",
    "station_time_s": "time_s",
}
_INTEGER_COLUMNS = ("member_index", "steps", "mach_clamped_evaluations")
_TEXT_COLUMNS = ("case", "stop_reason", "tumbling")


def member_results(*, ensemble: Ensemble, rows: list[TrajectoryMember]):
    """The stored rows as a ``fragmodel.ensemble.results.MemberResults`` (for CSV/Parquet export).

    Built column by column from the library's one list, ``MEMBER_COLUMNS``, so the export has
    every column ``fragmodel study`` writes; a library column this catalogue does not store is a
    RuntimeError here, not a silently shorter file.
    """
    from fragmodel.ensemble.results import MEMBER_COLUMNS, STATION_COLUMNS, VECTOR_COLUMNS, MemberResults

    n = len(rows)
    k = len(stations_of(ensemble))

    def column(name: str) -> np.ndarray:
        if name == "case":
            return np.array([ensemble.spec.get("label", "ensemble")] * n, dtype=object)
        if name in VECTOR_COLUMNS:
            where = _STORED_VECTORS[name]
            if len(where) == 2:
                values = [getattr(r, where[0])[where[1]] for r in rows]
            else:
                values = [[getattr(r, c) for c in where] for r in rows]
            return np.array(values, dtype=float).reshape(n, VECTOR_COLUMNS[name])
        if name in STATION_COLUMNS:
            key = _STORED_STATIONS[name]
            return np.array([r.stations.get(key, [math.nan] * k) for r in rows], dtype=float).reshape(n, k)
        values = [getattr(r, name) for r in rows]
        if name in _INTEGER_COLUMNS:
            return np.array([0 if v is None else v for v in values], dtype=np.int64)
        if name in _TEXT_COLUMNS:
            return np.array(values, dtype=object)
        return np.array(values, dtype=float)

    cols = {}
    for name in MEMBER_COLUMNS:
        try:
            cols[name] = column(name)
        except (KeyError, AttributeError):
            raise RuntimeError(
                f"member column {name!r} of fragmodel.ensemble.results.MEMBER_COLUMNS is not stored "
                "by the catalogue (TrajectoryMember and _member_rows need it)"
            ) from None
    return MemberResults(cols, np.array(stations_of(ensemble), dtype=float))


def history(*, blobs: BlobStore, member: TrajectoryMember) -> dict:
    if not member.history_sha256:
        raise NotFound(
            f"member {member.member_index} has no stored history (the ensemble was run with "
            "options.history_every = 0)"
        )
    return blobs.get_arrays(member.history_sha256)


# ------------------------------------------------------------------------------ statistics


def _clean(x):
    """JSON-safe: NaN and infinities become None (PostgreSQL's JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


TUMBLING_NEEDS_HISTORIES = (
    "tumbling classification needs member histories: run the ensemble with options.history_every > 0 "
    "(the late-time body rates are classified from the recorded history)"
)


def _count(n: int, total: int) -> str:
    return f"{n} of {total} member{'s' if total != 1 else ''}"


def warnings_of(
    columns,
    *,
    spec: dict,
    table_mach: list[float] | None = None,
    table_warnings: list[dict] | None = None,
) -> list[dict]:
    """The science warnings of a set of members, counted per kind.

    Parameters
    ----------
    columns : mapping with ``stop_reason (n,)``, ``mach_clamped_evaluations (n,)``,
        ``station_drift_m (n, k)`` (NaN where a member stopped before the station) and
        ``tumbling (n,)`` ("" when not classified): a ``MemberResults`` or its ``columns``
    spec : the ensemble's stored spec (its ``config``: stops, drift stations, history_every)
    table_mach : the coefficient table's Mach numbers (for the clamp message)
    table_warnings : the table's own warnings (``table_warnings``), repeated with ``source``

    Returns
    -------
    list of ``{"kind", "count", "message", ...}``, one per kind that occurred; ``count`` is in
    members (``mach_clamped`` adds ``evaluations``, ``station_not_reached`` its ``stations``).
    Kinds: ``mach_clamped``, ``members_failed``, ``max_steps``, ``station_not_reached``,
    ``stop_distance_not_reached``, ``tumbling_not_classified``, and the table's kinds.
    """
    reasons = np.asarray(columns["stop_reason"], dtype=object).astype(str)
    n = int(reasons.size)
    out: list[dict] = []
    if n == 0:
        return out
    config = spec.get("config", {}) or {}
    clamps = np.asarray(columns["mach_clamped_evaluations"], dtype=np.int64)
    clamped = int(np.count_nonzero(clamps))
    if clamped:
        rng = f" [{min(table_mach):g}, {max(table_mach):g}]" if table_mach else ""
        out.append(
            {
                "kind": "mach_clamped",
                "count": clamped,
                "evaluations": int(clamps.sum()),
                "message": f"{_count(clamped, n)} evaluated the coefficient table outside its Mach "
                f"range{rng} ({int(clamps.sum())} load evaluations); the table's end values were "
                "used there, so those loads are extrapolated, not computed",
            }
        )
    for reason, kind, what in (
        (
            "failed",
            "members_failed",
            "failed numerically (a non-finite state or a step below the "
            "integrator's minimum); their results are where they stopped",
        ),
        (
            "max_steps",
            "max_steps",
            "reached the integrator's step limit (integrator.max_steps) before any stop condition",
        ),
    ):
        k = int(np.count_nonzero(reasons == reason))
        if k:
            out.append({"kind": kind, "count": k, "message": f"{_count(k, n)} {what}"})
    stations = [float(x) for x in config.get("drift_stations_m", []) or []]
    if stations:
        drift = np.asarray(columns["station_drift_m"], dtype=float).reshape(n, len(stations))
        missing = [int(v) for v in np.count_nonzero(~np.isfinite(drift), axis=0)]
        if any(missing):
            worst = int(np.count_nonzero(~np.all(np.isfinite(drift), axis=1)))
            first = next(j for j, m in enumerate(missing) if m)
            out.append(
                {
                    "kind": "station_not_reached",
                    "count": worst,
                    "stations": [{"x_m": x, "members": m} for x, m in zip(stations, missing, strict=True)],
                    "message": f"{_count(worst, n)} stopped before a drift station (first missed: "
                    f"{stations[first]:g} m by {missing[first]}); their drift there is null and "
                    "left out of that station's statistics",
                }
            )
    distance = (config.get("stops") or {}).get("distance_m")
    if distance is not None:
        short = reasons != "distance"
        k = int(np.count_nonzero(short))
        if k:
            why = {r: int(c) for r, c in zip(*np.unique(reasons[short], return_counts=True), strict=True)}
            out.append(
                {
                    "kind": "stop_distance_not_reached",
                    "count": k,
                    "stop_reasons": why,
                    "message": f"{_count(k, n)} stopped before the stop distance {float(distance):g} m "
                    f"(stop reasons {why})",
                }
            )
    labels = np.asarray(columns["tumbling"], dtype=object)
    unclassified = int(sum(1 for x in labels if not x))
    if unclassified:
        histories = int(config.get("history_every", 0) or 0) > 0
        out.append(
            {
                "kind": "tumbling_not_classified",
                "count": unclassified,
                "message": f"{_count(unclassified, n)} have no tumbling class: "
                + (
                    "their histories are too short to classify (fewer than 2 recorded points)"
                    if histories
                    else TUMBLING_NEEDS_HISTORIES
                ),
            }
        )
    for w in table_warnings or []:
        out.append({**w, "source": "aero_database"})
    return out


def refresh_summary(*, session: Session, ensemble: Ensemble) -> None:
    """Recompute the summary statistics and the warnings from every stored member
    (``fragmodel.ensemble.stats``; :func:`warnings_of`)."""
    from fragmodel.ensemble.stats import drift_statistics, quantile_block
    from fragmodel.ensemble.tumbling import tumbling_fractions

    rows = session.execute(
        select(
            TrajectoryMember.distance_m,
            TrajectoryMember.final_angular_speed_rad_s,
            TrajectoryMember.final_speed_m_s,
            TrajectoryMember.time_s,
            TrajectoryMember.stop_reason,
            TrajectoryMember.tumbling,
            TrajectoryMember.stations,
            TrajectoryMember.mach_clamped_evaluations,
        ).where(TrajectoryMember.ensemble_id == ensemble.id)
    ).all()
    if not rows:
        return
    n = len(rows)
    dist = np.array([r[0] for r in rows], dtype=float)
    omega = np.array([r[1] for r in rows], dtype=float)
    stations = stations_of(ensemble)
    summary = {
        "n": n,
        "distance_m": quantile_block(dist),
        "final_angular_speed_rad_s": quantile_block(omega),
        "final_speed_m_s": quantile_block(np.array([r[2] for r in rows], dtype=float)),
        "time_s": quantile_block(np.array([r[3] for r in rows], dtype=float)),
        "stop_reasons": {
            k: int(v) for k, v in zip(*np.unique([r[4] for r in rows], return_counts=True), strict=True)
        },
        "refreshed_at": utcnow().isoformat(),
    }
    labels = [r[5] for r in rows if r[5]]
    if labels:
        summary["tumbling"] = {
            **tumbling_fractions(labels),
            "classified": True,
            "n_unclassified": n - len(labels),
        }
    else:
        histories = int(ensemble.spec.get("config", {}).get("history_every", 0) or 0) > 0
        summary["tumbling"] = {
            "classified": False,
            "reason": TUMBLING_NEEDS_HISTORIES if not histories else "no member history is long enough",
        }
    drift = np.array(
        [(r[6] or {}).get("drift_m", [math.nan] * len(stations)) for r in rows], dtype=float
    ).reshape(n, len(stations))
    if stations:
        summary["drift"] = drift_statistics(drift, stations)
    table_mach, table_warn = None, None
    if ensemble.aero_database_id is not None:
        db = session.get(AeroDatabase, ensemble.aero_database_id)
        if db is not None:
            table_mach, table_warn = db.mach_list, db.warnings
    warnings = warnings_of(
        {
            "stop_reason": [r[4] for r in rows],
            "mach_clamped_evaluations": [r[7] or 0 for r in rows],
            "station_drift_m": drift,
            "tumbling": [r[5] for r in rows],
        },
        spec=ensemble.spec,
        table_mach=table_mach,
        table_warnings=table_warn,
    )
    summary["warnings"] = warnings
    summary = _clean(summary)
    ensemble.summary = summary
    ensemble.warnings = summary["warnings"]
    ensemble.distance_p05_m = summary["distance_m"]["p05"]
    ensemble.distance_p50_m = summary["distance_m"]["median"]
    ensemble.distance_p95_m = summary["distance_m"]["p95"]
    ensemble.distance_max_m = summary["distance_m"]["max"]
    ensemble.final_angular_speed_p50_rad_s = summary["final_angular_speed_rad_s"]["median"]
    ensemble.final_angular_speed_p95_rad_s = summary["final_angular_speed_rad_s"]["p95"]


def _member_rows(ensemble_id: int, results, history_shas: list[str | None]) -> list[dict]:
    """The ``trajectory_members`` rows of a ``MemberResults`` (every column of ``MEMBER_COLUMNS``
    that is not the ensemble's own: ``case`` is its label)."""
    c = results.columns
    n = len(results)
    align = np.asarray(c["tumbling_alignment"], dtype=float).reshape(n, 3)
    out = []
    for i in range(len(results)):
        fp = np.asarray(c["final_position_m"][i], dtype=float)
        out.append(
            _clean(
                {
                    "ensemble_id": ensemble_id,
                    "member_index": int(c["member_index"][i]),
                    "scale": c["scale"][i],
                    "initial_speed_m_s": c["initial_speed_m_s"][i],
                    "initial_angular_speed_rad_s": c["initial_angular_speed_rad_s"][i],
                    "stop_reason": str(c["stop_reason"][i]),
                    "time_s": c["time_s"][i],
                    "distance_m": c["distance_m"][i],
                    "steps": int(c["steps"][i]),
                    "mach_clamped_evaluations": int(c["mach_clamped_evaluations"][i]),
                    "tumbling_alignment_max_axis": align[i, 0],
                    "tumbling_alignment_mid_axis": align[i, 1],
                    "tumbling_alignment_min_axis": align[i, 2],
                    "final_speed_m_s": c["final_speed_m_s"][i],
                    "final_horizontal_speed_m_s": c["final_horizontal_speed_m_s"][i],
                    "final_angular_speed_rad_s": c["final_angular_speed_rad_s"][i],
                    "final_drift_m": c["final_drift_m"][i],
                    "tumbling": str(c["tumbling"][i] or ""),
                    "final_x_m": fp[0],
                    "final_y_m": fp[1],
                    "final_z_m": fp[2],
                    "initial_state": {
                        "position_m": c["initial_position_m"][i].tolist(),
                        "velocity_m_s": c["initial_velocity_m_s"][i].tolist(),
                        "quaternion": c["initial_quaternion"][i].tolist(),
                        "omega_body_rad_s": c["initial_omega_body_rad_s"][i].tolist(),
                    },
                    "final_state": {
                        "velocity_m_s": c["final_velocity_m_s"][i].tolist(),
                        "quaternion": c["final_quaternion"][i].tolist(),
                        "omega_body_rad_s": c["final_omega_body_rad_s"][i].tolist(),
                    },
                    "stations": {
                        "drift_m": c["station_drift_m"][i].tolist(),
                        "speed_m_s": c["station_speed_m_s"][i].tolist(),
                        "angular_speed_rad_s": c["station_angular_speed_rad_s"][i].tolist(),
                        "time_s": c["station_time_s"][i].tolist(),
                    },
                    "history_sha256": history_shas[i],
                }
            )
        )
    return out


# ------------------------------------------------------------------------------ figures


def figure_png(*, session: Session, blobs: BlobStore, ensemble: Ensemble, name: str) -> bytes:
    """A study figure of the ensemble's members (``fragmodel.plots.ensemble``) as PNG bytes."""
    import tempfile
    from pathlib import Path

    if name not in FIGURES:
        raise NotFound(f"no figure named {name!r}; available: {', '.join(FIGURES)}")
    rows, _ = list_members(session=session, conditions=member_conditions(ensemble_id=ensemble.id), limit=None)
    if not rows:
        raise Conflict(f"ensemble {ensemble.id} has no members yet ({ensemble.status})")
    try:
        from fragmodel.plots import ensemble as plots
    except ImportError as exc:  # pragma: no cover - plots are part of the package
        raise NotAvailable(f"figures are not available: {exc}") from None
    results = member_results(ensemble=ensemble, rows=rows)
    title = f"ensemble {ensemble.id} ({len(rows)} members)"
    with tempfile.TemporaryDirectory(prefix="fragcat-fig-") as tmp:
        path = Path(tmp) / f"{name}.png"
        try:
            if name == "distance_histogram":
                plots.plot_distance_histogram(
                    path,
                    results["distance_m"],
                    quantiles=(ensemble.summary or {}).get("distance_m"),
                    title=title,
                )
            elif name == "angular_speed_histogram":
                plots.plot_angular_speed_histogram(path, results["final_angular_speed_rad_s"], title=title)
            elif name == "drift_boxplots":
                if not stations_of(ensemble):
                    raise Conflict("this ensemble has no drift stations (options.drift_stations_m)")
                plots.plot_drift_boxplots(path, results["station_drift_m"], results.stations_m, title=title)
            else:
                hist = [history(blobs=blobs, member=r) for r in rows[:200] if r.history_sha256]
                if not hist:
                    raise Conflict(
                        f"the {name} figure needs member histories; run the ensemble with "
                        "options.history_every > 0"
                    )
                if name == "trajectories":
                    plots.plot_trajectories(path, [h["position_m"] for h in hist], title=title)
                else:
                    plots.plot_velocity_distance(
                        path,
                        [h["position_m"][:, 0] for h in hist],
                        [h["velocity_m_s"][:, 0] for h in hist],
                        title=title,
                    )
        except ValueError as exc:  # data the figure cannot show (e.g. no member reached a station)
            raise Conflict(f"cannot draw {name} for ensemble {ensemble.id}: {exc}") from None
        return path.read_bytes()


# ------------------------------------------------------------------------------ catalogue


def catalogue_summary(
    *,
    session: Session,
    distance_p95_min_m: float | None = None,
    distance_p95_max_m: float | None = None,
    mass_min_kg: float | None = None,
    mass_max_kg: float | None = None,
    tag: str | None = None,
    material: str | None = None,
    offset: int = 0,
    limit: int = 50,
) -> tuple[list[tuple[Fragment, Ensemble | None]], int]:
    """One row per fragment with its latest ensemble that has members (or None)."""
    from services.catalog.fragments.models import FragmentTag

    latest = (
        select(Ensemble.fragment_id, func.max(Ensemble.id).label("ensemble_id"))
        .where(Ensemble.n_done > 0)
        .group_by(Ensemble.fragment_id)
        .subquery()
    )
    q = (
        select(Fragment, Ensemble)
        .outerjoin(latest, latest.c.fragment_id == Fragment.id)
        .outerjoin(Ensemble, and_(Ensemble.id == latest.c.ensemble_id))
    )
    cond = []
    if distance_p95_min_m is not None:
        cond.append(Ensemble.distance_p95_m >= distance_p95_min_m)
    if distance_p95_max_m is not None:
        cond.append(Ensemble.distance_p95_m <= distance_p95_max_m)
    if mass_min_kg is not None:
        cond.append(Fragment.mass_kg >= mass_min_kg)
    if mass_max_kg is not None:
        cond.append(Fragment.mass_kg <= mass_max_kg)
    if material is not None:
        cond.append(func.lower(Fragment.material) == material.lower())
    if tag is not None:
        cond.append(Fragment.id.in_(select(FragmentTag.fragment_id).where(FragmentTag.tag == tag)))
    q = q.where(*cond)
    count = session.scalar(select(func.count()).select_from(q.subquery()))
    rows = session.execute(q.order_by(Fragment.id).offset(offset).limit(limit)).all()
    return [(r[0], r[1]) for r in rows], int(count or 0)
