"""Bounds on the compute and the output of one ensemble request, checked at submission.

An ensemble's cost is its members times the steps each may take. A member stops at the first
stop condition it reaches, so the only bound the request itself gives is ``stop.time_s / dt_s``
(a fixed RK4 step with a time stop) and, always, ``integrator.max_steps``: the estimate below is
that worst case (``members x min(max_steps, ceil(time_s / dt_s))``), the cost of a request whose
members never reach their other stop conditions. Typical flights take far fewer steps (the
report's case ~8,000 at 1e-5 s); the limits are set so that every bundled example and the
default request of up to 25,000 members pass.

Every limit is a setting (``FRAGCAT_*``, :class:`services.catalog.settings.Settings`); a request
past one is refused with 422 naming the field, the estimate, the limit and what to change.
``docs/service.md`` ("Limits") lists them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from services.catalog.errors import Invalid

if TYPE_CHECKING:
    from services.catalog.settings import Settings


@dataclass(frozen=True)
class EnsembleLimits:
    """The bounds of one ensemble request (defaults = the settings' defaults).

    Attributes
    ----------
    min_dt_s : float, s, smallest RK4 step (``FRAGCAT_MIN_DT_S``; the report uses 1e-5 s)
    max_member_steps : int, largest ``integrator.max_steps`` (``FRAGCAT_MAX_MEMBER_STEPS``)
    max_ensemble_steps : int, largest estimated member-steps of an ensemble, extensions included
        (``FRAGCAT_MAX_ENSEMBLE_STEPS``; 5e11 is ~35 core-hours at the lane kernel's 0.25 us per
        member-step)
    max_drift_stations : int, most drift stations (``FRAGCAT_MAX_DRIFT_STATIONS``)
    max_history_samples : int, most history samples a member may record, estimated as its step
        bound / ``history_every`` (``FRAGCAT_MAX_HISTORY_SAMPLES``)
    """

    min_dt_s: float = 1e-7
    max_member_steps: int = 100_000_000
    max_ensemble_steps: int = 500_000_000_000
    max_drift_stations: int = 200
    max_history_samples: int = 5_000_000

    @classmethod
    def of(cls, settings: Settings) -> EnsembleLimits:
        return cls(
            min_dt_s=settings.min_dt_s,
            max_member_steps=settings.max_member_steps,
            max_ensemble_steps=settings.max_ensemble_steps,
            max_drift_stations=settings.max_drift_stations,
            max_history_samples=settings.max_history_samples,
        )


def steps_per_member(tree: dict[str, Any]) -> tuple[int, str]:
    """The most steps one member of the canonical ensemble tree ``tree`` (``fragmodel.schema``,
    defaults filled in) can take, and where that bound comes from."""
    integ = tree["integrator"]
    bound, why = int(integ["max_steps"]), "integrator.max_steps"
    time_s = tree["stop"].get("time_s")
    if integ["method"] == "rk4" and time_s is not None:
        by_time = math.ceil(float(time_s) / float(integ["dt_s"]))
        if by_time < bound:
            bound, why = by_time, "stop.time_s / integrator.dt_s"
    return max(1, bound), why


def _fix(why: str) -> str:
    if why == "integrator.max_steps":
        return "lower integrator.max_steps or give stop.time_s (a bound on each flight)"
    return "shorten stop.time_s or raise integrator.dt_s"


def check_request(tree: dict[str, Any], limits: EnsembleLimits) -> None:
    """Refuse (Invalid: 422 naming the field) a canonical ensemble tree past ``limits``: the step
    size, the step limit, the drift stations and the history samples per member. The total cost
    is :func:`check_cost` (also run by ``extend``)."""
    integ = tree["integrator"]
    dt_s, max_steps = float(integ["dt_s"]), int(integ["max_steps"])
    if integ["method"] == "rk4" and dt_s < limits.min_dt_s:
        raise Invalid(
            f"integrator.dt_s={dt_s:g} s is below the smallest accepted step {limits.min_dt_s:g} s "
            "(FRAGCAT_MIN_DT_S; the report uses 1e-5 s)",
            field="integrator.dt_s",
        )
    if max_steps > limits.max_member_steps:
        raise Invalid(
            f"integrator.max_steps={max_steps} is above this service's limit of "
            f"{limits.max_member_steps} steps per member (FRAGCAT_MAX_MEMBER_STEPS)",
            field="integrator.max_steps",
        )
    stations = len(tree["output"]["drift_stations_m"])
    if stations > limits.max_drift_stations:
        raise Invalid(
            f"output.drift_stations_m has {stations} stations; at most {limits.max_drift_stations} "
            "(FRAGCAT_MAX_DRIFT_STATIONS): space them further apart",
            field="output.drift_stations_m",
        )
    every = int(tree["output"]["history_every"])
    if every > 0:
        steps, why = steps_per_member(tree)
        samples = math.ceil(steps / every) + 1
        if samples > limits.max_history_samples:
            need = math.ceil(steps / max(1, limits.max_history_samples - 1))
            raise Invalid(
                f"output.history_every={every} records up to {samples} samples per member ({steps} steps "
                f"from {why}); at most {limits.max_history_samples} (FRAGCAT_MAX_HISTORY_SAMPLES): raise "
                f"output.history_every to at least {need}, or {_fix(why)}",
                field="output.history_every",
            )


def check_cost(tree: dict[str, Any], members: int, limits: EnsembleLimits, field: str = "n") -> int:
    """The estimated member-steps of ``members`` members of the canonical tree ``tree`` (returned),
    refused past ``limits.max_ensemble_steps`` with a message giving the estimate, the limit and
    what to change."""
    steps, why = steps_per_member(tree)
    total = members * steps
    if total > limits.max_ensemble_steps:
        most = max(0, limits.max_ensemble_steps // steps)
        raise Invalid(
            f"estimated cost {total:.3g} member-steps ({members} members x {steps} steps each, from {why}) "
            f"is above this service's limit of {limits.max_ensemble_steps:.3g} member-steps per ensemble "
            f"(FRAGCAT_MAX_ENSEMBLE_STEPS): ask for at most {most} members, or {_fix(why)}",
            field=field,
        )
    return total
