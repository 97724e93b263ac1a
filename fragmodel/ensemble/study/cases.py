"""The study's cases: flying them (:func:`_fly`, :func:`_run_cases`), their labels and history decimation.

Cases and reuse: the orientation ensemble is the ``[ensemble]`` as given (with histories, for
the trajectory, velocity-distance and body-rate figures and the tumbling classification); each
spin case replaces the angular speed by a fixed value; each size case scales the fragment to the
length L (s = L / L0) and stops at ``stop_distance_m``. All cases use the same root seed, so
member i has the same orientation (and spin axis) in every case. A spin case identical to the
orientation ensemble (same spin, same n) reuses its members instead of flying them again.
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np

from fragmodel.aero.table import MachClampWarning
from fragmodel.ensemble.results import MemberResults
from fragmodel.ensemble.spec import EnsembleSpec
from fragmodel.ensemble.study import policy as policy_mod
from fragmodel.ensemble.study.policy import POLICY, ParallelPolicy
from fragmodel.ensemble.tumbling import TumblingOptions


def _decimate(h: dict, points: int) -> dict:
    m = h["time_s"].size
    if m <= points:
        return h
    keep = np.unique(np.concatenate([np.linspace(0, m - 1, points).round().astype(int), [m - 1]]))
    return {k: v[keep] for k, v in h.items()}


#: Flight time assumed for the history decimation when no stop condition gives an estimate (s).
_FALLBACK_FLIGHT_S = 1.0


def _history_every(integrator, stops, mass_kg: float, drag_b: float, v0: float, points: int) -> int:
    """History decimation (record every k-th step) for about ``points`` samples per flight.

    Fixed step: k from the 1DOF flight-time estimate (eq. C.7-C.9 with ``b = 0.5 C_D rho A`` of
    the mean drag: ``t = (m/b)(1/v1 - 1/v0)`` to a speed v1, ``(m/b)(exp(b d/m) - 1)/v0`` to a
    distance d, ``d/v0`` without drag) or the time stop, whichever is shortest; without any of
    these :data:`_FALLBACK_FLIGHT_S`. Adaptive: 1 (its steps are few; decimated after the run).
    """
    if integrator.method != "rk4":
        return 1
    times = []
    if drag_b > 0:
        k = mass_kg / drag_b
        for v1 in (stops.horizontal_speed_m_s, stops.speed_m_s):
            if v1 is not None and v1 < v0:
                times.append(k * (1.0 / v1 - 1.0 / v0))
        if stops.distance_m is not None:
            times.append(k * math.expm1(min(stops.distance_m / k, 50.0)) / v0)
    elif stops.distance_m is not None:
        times.append(stops.distance_m / v0)
    if stops.time_s is not None:
        times.append(stops.time_s)
    t = min(times) if times else _FALLBACK_FLIGHT_S
    return max(1, round(t / integrator.dt_s / points))


def _case_label(kind: str, value: float) -> str:
    if kind == "spin":
        return f"spin {value:g} deg/s"
    return f"size {value * 100:g} cm"


def _fly(
    body,
    aero,
    states,
    config,
    scale,
    workers,
    progress,
    info,
    decisions: list,
    label: str,
    policy: ParallelPolicy = POLICY,
):
    """:func:`fragmodel.flight.fly_batch` with the study's choice of workers (see ParallelPolicy)."""
    from fragmodel.flight import fly_batch

    n = len(states)
    t0 = time.perf_counter()

    # cores() is looked up at call time (tests patch it)
    cores = policy_mod.cores()
    if workers is not None or n <= policy.one_core_up_to or cores == 1:
        w = workers if workers is not None else 1
        reason = "given" if workers is not None else ("small" if n <= policy.one_core_up_to else "one core")
    else:
        # fly_batch runs a parallel batch on threads of this process: no pool to start
        w, reason = cores, "threads"
    with warnings.catch_warnings():
        # counted below and warned once with the batch's label
        warnings.simplefilter("ignore", MachClampWarning)
        res = fly_batch(body, aero, states, config, scale=scale, workers=w, progress=progress)
    decisions.append({"batch": label, "members": n, "workers": w, "reason": reason})
    info.add(time.perf_counter() - t0, n, int(np.sum(res.steps)))
    clamped = int(np.count_nonzero(res.mach_clamped_evaluations))
    if clamped:
        warnings.warn(
            f"{label}: {clamped} of {n} trajectories evaluated the coefficient table outside its "
            "Mach range (the table's end values were used)",
            MachClampWarning,
            stacklevel=2,
        )
    return res


def _run_cases(
    specs,
    orient_spec,
    orient,
    workers,
    progress,
    info,
    say,
    decisions: list,
    tumbling: TumblingOptions | None = None,
) -> list[MemberResults]:
    """Fly the cases, reusing the orientation ensemble for a case identical to it, and batching
    the rest through one integration (cases share body, model and configuration; they differ
    only in initial states or scale), so each set of cases is one parallel batch."""
    from fragmodel.ensemble.run import _to_member_results
    from fragmodel.ensemble.spec import sample_members
    from fragmodel.flight import Body

    out: list = [None] * len(specs)
    todo = []
    for k, s in enumerate(specs):
        if orient_spec is not None and _same_members(s, orient_spec):
            say(f"{s.label}: same members as the orientation ensemble (reused)")
            res = orient.take(np.arange(len(orient)))
            res.histories = None
            out[k] = res
        else:
            todo.append(k)
    if not todo:
        return out
    states, scales, idx = [], [], []
    for k in todo:
        i = np.arange(specs[k].n)
        st, sc = sample_members(specs[k], i)
        states.append(st)
        scales.append(sc)
        idx.append(i)
    allst, allsc = np.concatenate(states), np.concatenate(scales)
    label = ", ".join(specs[k].label for k in todo)
    say(f"{label}: {len(allst)} trajectories ...")
    s0 = specs[todo[0]]
    body = Body.from_mass_properties(s0.fragment.mass)
    res = _fly(
        body,
        s0.aero,
        allst,
        s0.config,
        None if np.all(allsc == 1.0) else allsc,
        workers,
        progress,
        info,
        decisions,
        label,
    )
    a = 0
    for k, i, st, sc in zip(todo, idx, states, scales, strict=True):
        b = a + len(i)
        out[k] = _to_member_results(specs[k], i, st, sc, res.slice(a, b), tumbling)
        a = b
    return out


def _same_members(a: EnsembleSpec, b: EnsembleSpec) -> bool:
    """Whether two specs give identical final results (everything but label, history and stations)."""
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):
        d.pop("label")
        d["output"].pop("history_every")
        d["output"].pop("drift_stations_m")
    return da == db and a.aero is b.aero and a.fragment is b.fragment
