"""Summary statistics and science warnings of an ensemble, and the catalogue's one-row-per-
fragment summary.

A batch refreshes the summary (:func:`refresh_summary`) in the transaction that holds the
ensemble row's lock, so concurrent batches serialise their summaries and none is lost.
"""

from __future__ import annotations

import math

import numpy as np
from sqlalchemy import and_, func, select
from sqlalchemy.orm import Session

from services.catalog.aero.models import AeroDatabase
from services.catalog.db import utcnow
from services.catalog.ensembles.members import _clean, stations_of
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.fragments.models import Fragment

SUMMARY_REFRESH_S = 5.0  # refresh the statistics at most this often while batches land (and at the end)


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
        histories = int(ensemble.spec.get("output", {}).get("history_every", 0) or 0) > 0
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
