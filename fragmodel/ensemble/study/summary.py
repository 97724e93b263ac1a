"""The study's summary blocks: orientation ensemble, spin and size cases, convergence, bootstrap.

Every block is :func:`fragmodel.ensemble.summary.summarize` of the case's members (one set of
keys, the catalogue's too) plus what only the study has: the orientation ensemble's 1DOF
comparison (``one_dof``) and convergence table; a spin case's initial angular speed; a size
case's length, scale, mass, stop distance and 1DOF speed, with the summary of the members that
reached the stop distance under ``at_stop_distance`` (their ``final_*`` values are the values
at that distance).
"""

from __future__ import annotations

import numpy as np

from fragmodel.ensemble.results import MemberResults
from fragmodel.ensemble.stats import bootstrap_quantiles, quantile_block
from fragmodel.ensemble.summary import RAD_S_TO_DEG_S, SummaryOptions, summarize
from fragmodel.ensemble.tumbling import TumblingOptions

__all__ = ["RAD_S_TO_DEG_S"]


def _options(cfg, tumbling: TumblingOptions | None = None,
             keys: tuple[str, ...] = ("distance_m", "final_angular_speed_deg_s")) -> SummaryOptions:
    """The summary options of a study case: its [analyses] bootstrap, no tumbling block unless
    the case was classified with ``tumbling``."""
    bs = cfg.bootstrap
    if bs is None:
        return SummaryOptions(tumbling=tumbling)
    return SummaryOptions(bootstrap_seed=bs["seed"], bootstrap_resamples=bs["resamples"],
                          bootstrap_confidence=bs["confidence"], bootstrap_keys=keys, tumbling=tumbling)


def _orientation_summary(cfg, res: MemberResults, one, tumbling: TumblingOptions) -> dict:
    """The orientation ensemble: the summary (a tumbling block when [analyses] tumbling is on),
    the 1DOF comparison ``one_dof`` and, with the bootstrap, the ``convergence`` table."""
    s = summarize(res, options=_options(cfg, tumbling if cfg.tumbling else None))
    s["one_dof"] = one
    if cfg.bootstrap is not None:
        s["convergence"] = _convergence(res["distance_m"], cfg.bootstrap)
    return s


def _spin_row(cfg, w: float, res: MemberResults) -> dict:
    """One row of ``spin_study``: the case with initial angular speed ``w`` (deg/s)."""
    return {"initial_angular_speed_deg_s": w, **summarize(res, options=_options(cfg))}


def _size_row(cfg, L: float, L0: float, mass_kg: float, res: MemberResults, sd: dict | None, k: int) -> dict:
    """One row of ``size_study``: the case scaled to length ``L`` (m) from ``L0``; ``sd`` is the
    1DOF estimate over all lengths (:func:`fragmodel.ensemble.analyses.size_one_dof`), ``k`` this
    case's index in it."""
    reached = np.asarray(res["stop_reason"]) == "distance"
    return {
        "length_m": L,
        "scale": L / L0,
        "mass_kg": mass_kg * (L / L0) ** 3,
        "n": len(res),
        "stop_distance_m": cfg.size_stop_distance_m,
        "n_reached": int(np.count_nonzero(reached)),
        "stop_reasons": _reasons(res),
        "one_dof_final_speed_m_s": None if sd is None else float(sd["speed_m_s"][k]),
        "one_dof_C_m": None if sd is None else float(sd["C_m"][k]),
        "at_stop_distance": summarize(res.take(reached), options=_options(cfg, keys=("final_speed_m_s",))),
    }


def _convergence(values, bs) -> list[dict]:
    """Quantiles of the first N members with bootstrap intervals, N = 10, 20, 50, 100, 200, ..."""
    n = len(values)
    ns = [k for k in (10, 20, 50, 100, 200, 500, 1000, 2000, 5000) if k < n] + [n]
    rows = []
    for k in ns:
        ci = bootstrap_quantiles(values[:k], bs["seed"], bs["resamples"], bs["confidence"])
        q = quantile_block(values[:k])
        rows.append(
            {
                "n": k,
                **{
                    key: {"value": q[key], "low": ci[key]["low"], "high": ci[key]["high"]}
                    for key in ("p05", "median", "p95")
                },
            }
        )
    return rows


def _reasons(res: MemberResults) -> dict:
    r, c = np.unique(np.asarray(res["stop_reason"]).astype(str), return_counts=True)
    return {str(a): int(b) for a, b in zip(r, c, strict=True)}


def _aero_summary(aero) -> dict:
    """summary.json ``aero``: the model's tree (:func:`fragmodel.schema.aero_tree`) and, for a
    coefficient table, its method, parameters, fragment and flags."""
    from fragmodel.schema import aero_tree

    d = aero_tree(aero)
    for k in ("method", "parameters", "fragment", "flags"):
        if hasattr(aero, k):
            d[k] = getattr(aero, k)
    return d
