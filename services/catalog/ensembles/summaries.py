"""Summary statistics and science warnings of an ensemble, and the catalogue's one-row-per-
fragment summary.

The batch that lands an ensemble's first or last members refreshes the summary
(:func:`refresh_summary`) in the transaction that holds the ensemble row's lock; while batches
land, one batch at a time claims a refresh and computes it after its commit, outside any lock
(:func:`services.catalog.ensembles.handlers.refresh_running_summary`): at 10^5 members a
refresh reads every stored member for about a second, which must not hold up the other
batches' commits.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np
from sqlalchemy import and_, func, select
from sqlalchemy.orm import Session, sessionmaker

from fragmodel.jsonsafe import to_jsonable
from services.catalog.aero.models import AeroDatabase
from services.catalog.db import utcnow
from services.catalog.ensembles.members import fetch_plain, stations_of
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.fragments.models import Fragment

log = logging.getLogger("fragcat.ensembles")

# fragmodel (geometry: trimesh and scipy; aero: numba; ensemble) is imported inside the functions that
# use it, not here: this module is loaded when every API and worker process starts, and module-level
# science imports measured +3.6 s to `fragcat serve` answering /health (10.3 s instead of 6.7 s) and
# an embedded restart resuming its batches after 18-21 s instead of < 15 s
# (tests/services/test_runner_scale.py). `fragcat --help` loads none of it either way.
if TYPE_CHECKING:  # annotations only
    from fragmodel.ensemble.results import MemberResults

SUMMARY_REFRESH_S = 5.0  # refresh the statistics at most this often while batches land (and at the end)


TUMBLING_NEEDS_HISTORIES = (
    "tumbling classification needs member histories: run the ensemble with output.history_every > 0 "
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
    spec : the ensemble's stored spec, the v2 tree (its ``stop``, ``output.drift_stations_m``,
        ``output.history_every``)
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
    output, stop = spec.get("output") or {}, spec.get("stop") or {}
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
    stations = [float(x) for x in output.get("drift_stations_m", []) or []]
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
    distance = stop.get("distance_m")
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
        histories = int(output.get("history_every", 0) or 0) > 0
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


#: The member columns the summary and the warnings read, straight from the table (no ORM rows).
_SUMMARY_SELECT = (
    TrajectoryMember.member_index,
    TrajectoryMember.distance_m,
    TrajectoryMember.time_s,
    TrajectoryMember.final_speed_m_s,
    TrajectoryMember.final_angular_speed_rad_s,
    TrajectoryMember.final_drift_m,
    TrajectoryMember.stop_reason,
    TrajectoryMember.tumbling,
    TrajectoryMember.tumbling_alignment_max_axis,
    TrajectoryMember.tumbling_alignment_mid_axis,
    TrajectoryMember.tumbling_alignment_min_axis,
    # the drift per station as JSON text (one decode for all rows below, not one per row: the
    # per-row decode of the whole ``stations`` object was 3.6 of 5.8 s at 10^5 members)
    TrajectoryMember.stations["drift_m"].as_string(),
    TrajectoryMember.mach_clamped_evaluations,
)


def _drift_rows(texts: list[str | None], k: int) -> np.ndarray:
    """``(n, k)`` drifts from each row's ``stations.drift_m`` JSON text (None: not stored, NaN),
    decoded in one ``json.loads`` of them all; null (a station not reached) is NaN."""
    import json

    missing = "[" + ", ".join(["null"] * k) + "]"
    values = json.loads("[" + ",".join(missing if t is None else t for t in texts) + "]")
    if k == 0:
        return np.zeros((len(texts), 0))
    return np.array(values, dtype=float).reshape(len(texts), k)


def _stored_members(session: Session, ensemble: Ensemble) -> MemberResults | None:
    """The stored members' columns that :func:`fragmodel.ensemble.summary.summarize` and
    :func:`warnings_of` read, as a ``MemberResults`` (None when there is no member yet)."""

    from fragmodel.ensemble.results import MemberResults

    query = (
        select(*_SUMMARY_SELECT)
        .where(TrajectoryMember.ensemble_id == ensemble.id)
        .order_by(TrajectoryMember.member_index)
    )
    cols = list(zip(*fetch_plain(session, query), strict=True))
    if not cols:
        return None
    n, stations = len(cols[0]), stations_of(ensemble)

    def floats(j: int) -> np.ndarray:
        return np.array(cols[j], dtype=float)  # None (SQL NULL) becomes NaN

    columns = {
        "member_index": np.array(cols[0], dtype=np.int64),
        "distance_m": floats(1),
        "time_s": floats(2),
        "final_speed_m_s": floats(3),
        "final_angular_speed_rad_s": floats(4),
        "final_drift_m": floats(5),
        "stop_reason": np.array(cols[6], dtype=object),
        "tumbling": np.array([x or "" for x in cols[7]], dtype=object),
        "tumbling_alignment": np.stack([floats(8), floats(9), floats(10)], axis=1),
        "station_drift_m": _drift_rows(list(cols[11]), len(stations)),
        "mach_clamped_evaluations": np.array([x or 0 for x in cols[12]], dtype=np.int64),
    }
    assert all(len(c) == n for c in columns.values())
    return MemberResults(columns, np.array(stations, dtype=float))


def compute_summary(*, session: Session, ensemble: Ensemble) -> dict | None:
    """The ensemble's summary from every stored member (None when there is none yet): exactly the
    block of :func:`fragmodel.ensemble.summary.summarize` (the study's summary, one set of keys),
    plus the catalogue's own ``refreshed_at``, ``warnings`` (:func:`warnings_of`) and, when no
    member has a tumbling class, ``tumbling.reason``; and, under the private key
    ``_omega_rad_s``, the rad/s quantiles of the two angular-speed query columns (removed by
    :func:`apply_summary`). Reads only: no row is locked or written."""

    from fragmodel.ensemble.stats import quantile_block
    from fragmodel.ensemble.summary import SummaryOptions, summarize

    members = _stored_members(session, ensemble)
    if members is None:
        return None
    summary = summarize(members, stations_m=members.stations_m, options=SummaryOptions())
    summary["refreshed_at"] = utcnow().isoformat()
    if summary["tumbling"] and not summary["tumbling"]["classified"]:
        histories = int(ensemble.spec.get("output", {}).get("history_every", 0) or 0) > 0
        summary["tumbling"]["reason"] = (
            TUMBLING_NEEDS_HISTORIES if not histories else "no member history is long enough"
        )
    table_mach, table_warn = None, None
    if ensemble.aero_database_id is not None:
        db = session.get(AeroDatabase, ensemble.aero_database_id)
        if db is not None:
            table_mach, table_warn = db.mach_list, db.warnings
    summary["warnings"] = warnings_of(
        members, spec=ensemble.spec, table_mach=table_mach, table_warnings=table_warn
    )
    summary = to_jsonable(summary, nonfinite="null")
    # The summary gives the angular speed in deg/s (the report's unit); the two query columns
    # (and EnsemblePublic's fields of the same names) stay in rad/s, as quantiles of the stored
    # rad/s values, bit for bit what they were (radians() of the deg/s quantile may differ in the
    # last bit).
    omega = quantile_block(members["final_angular_speed_rad_s"])
    summary["_omega_rad_s"] = to_jsonable([omega["median"], omega["p95"]])
    return summary


def apply_summary(ensemble: Ensemble, summary: dict) -> None:
    """Store a summary of :func:`compute_summary` on the ensemble row and its query columns."""
    summary = dict(summary)
    omega = summary.pop("_omega_rad_s")
    ensemble.summary = summary
    ensemble.warnings = summary["warnings"]
    ensemble.distance_p05_m = summary["distance_m"]["p05"]
    ensemble.distance_p50_m = summary["distance_m"]["median"]
    ensemble.distance_p95_m = summary["distance_m"]["p95"]
    ensemble.distance_max_m = summary["distance_m"]["max"]
    ensemble.final_angular_speed_p50_rad_s = omega[0]
    ensemble.final_angular_speed_p95_rad_s = omega[1]


def refresh_summary(*, session: Session, ensemble: Ensemble) -> None:
    """Recompute the stored summary from every stored member (:func:`compute_summary`) and store
    it (:func:`apply_summary`), in the caller's transaction."""
    summary = compute_summary(session=session, ensemble=ensemble)
    if summary is not None:
        apply_summary(ensemble, summary)


#: Finished ensembles whose summary is missing get it back this many at a time per reaper sweep.
STALE_SUMMARIES_PER_SWEEP = 10


def refresh_missing_summaries(
    *, sessions: sessionmaker[Session], limit: int = STALE_SUMMARIES_PER_SWEEP
) -> list[int]:
    """Recompute the summary of finished ensembles (done or failed, with members) that have none:
    those stored before the one summary builder (migration 0005 cleared their old-format blocks,
    whose keys today's readers do not know). Running ensembles are left to their own batches.
    One transaction per ensemble, the row locked (``SKIP LOCKED``: a batch or another sweeper
    holding it wins); returns the ids refreshed."""
    with sessions() as session:
        ids = session.scalars(
            select(Ensemble.id)
            .where(Ensemble.summary.is_(None), Ensemble.n_done > 0, Ensemble.status.in_(("done", "failed")))
            .order_by(Ensemble.id)
            .limit(limit)
        ).all()
    refreshed = []
    for ensemble_id in ids:
        with sessions.begin() as session:
            ensemble = session.scalar(
                select(Ensemble)
                .where(Ensemble.id == ensemble_id, Ensemble.summary.is_(None))
                .with_for_update(skip_locked=True)
            )
            if ensemble is None:
                continue
            refresh_summary(session=session, ensemble=ensemble)
            refreshed.append(ensemble_id)
    if refreshed:
        log.info("summaries refreshed for ensemble(s) %s (stored before the one summary builder)", refreshed)
    return refreshed


def catalogue_summary(
    *,
    session: Session,
    distance_p95_min_m: float | None = None,
    distance_p95_max_m: float | None = None,
    mass_min_kg: float | None = None,
    mass_max_kg: float | None = None,
    tag: str | None = None,
    material: str | None = None,
    scenario: str | None = None,
    offset: int = 0,
    limit: int = 50,
) -> tuple[list[tuple[Fragment, Ensemble | None]], int]:
    """One row per fragment with its latest ensemble that has members (or None).

    ``scenario``: a key of :func:`services.catalog.scenarios.scenario_key`; each fragment's latest
    ensemble *of that scenario* (launch, stop, environment, aero kind), and only the fragments that
    have one, so that a ranking compares like with like. The key is computed from each stored spec
    (one pass over the ensembles with members, their ``spec`` column only: no stored key column)."""
    from services.catalog.fragments.models import FragmentTag

    with_members = [Ensemble.n_done > 0]
    if scenario is not None:
        from services.catalog.scenarios import scenario_key

        ids = [
            eid
            for eid, spec in session.execute(select(Ensemble.id, Ensemble.spec).where(Ensemble.n_done > 0))
            if scenario_key(spec) == scenario
        ]
        with_members.append(Ensemble.id.in_(ids))
    latest = (
        select(Ensemble.fragment_id, func.max(Ensemble.id).label("ensemble_id"))
        .where(*with_members)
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
    if scenario is not None:
        cond.append(Ensemble.id.is_not(None))
    q = q.where(*cond)
    count = session.scalar(select(func.count()).select_from(q.subquery()))
    rows = session.execute(q.order_by(Fragment.id).offset(offset).limit(limit)).all()
    return [(r[0], r[1]) for r in rows], int(count or 0)
