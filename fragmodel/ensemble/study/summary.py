"""The study's summary blocks: orientation ensemble, spin and size cases, convergence, bootstrap."""

from __future__ import annotations

import math

import numpy as np

from fragmodel.ensemble.results import MemberResults
from fragmodel.ensemble.stats import (
    bootstrap_quantiles,
    drift_statistics,
    histogram,
    quantile_block,
)
from fragmodel.ensemble.tumbling import TumblingOptions, tumbling_fractions

RAD_S_TO_DEG_S = 180.0 / math.pi


def _deg_block(rad_s) -> dict:
    return quantile_block(np.asarray(rad_s, dtype=float) * RAD_S_TO_DEG_S)


def _orientation_summary(cfg, res: MemberResults, one, st_opt) -> dict:
    dist = res["distance_m"]
    wdeg = res["final_angular_speed_rad_s"] * RAD_S_TO_DEG_S
    s = {
        "n": len(res),
        "distance_m": quantile_block(dist),
        "final_angular_speed_deg_s": quantile_block(wdeg),
        "final_speed_m_s": quantile_block(res["final_speed_m_s"]),
        "time_s": quantile_block(res["time_s"]),
        "lateral_drift": drift_statistics(res["station_drift_m"], res.stations_m),
        "one_dof": one,
        "stop_reasons": _reasons(res),
        "histogram": {
            "distance_m": histogram(dist, st_opt.histogram_bins),
            "final_angular_speed_deg_s": histogram(wdeg, st_opt.histogram_bins, log=True),
        },
    }
    labels = [x for x in res["tumbling"] if x]
    s["tumbling"] = tumbling_fractions(labels) if cfg.tumbling else None
    if cfg.tumbling:
        s["tumbling"]["options"] = {
            "window_fraction": TumblingOptions().window_fraction,
            "max_cone_deg": TumblingOptions().max_cone_deg,
            "sign_fraction": TumblingOptions().sign_fraction,
        }
        # a softer measure beside the classification: the principal axis omega stays closest to
        # on average over the late window (largest mean |cos|), and the mean alignments
        al = np.asarray(res["tumbling_alignment"], dtype=float)
        ok = np.all(np.isfinite(al), axis=1)
        near = np.argmax(al[ok], axis=1) if np.any(ok) else np.zeros(0, dtype=int)
        m = max(int(np.count_nonzero(ok)), 1)
        s["tumbling"]["nearest_axis_fraction"] = {
            "max": float(np.count_nonzero(near == 0) / m),
            "mid": float(np.count_nonzero(near == 1) / m),
            "min": float(np.count_nonzero(near == 2) / m),
        }
        s["tumbling"]["mean_alignment"] = {
            k: float(np.mean(al[ok, j])) if np.any(ok) else None for j, k in enumerate(("max", "mid", "min"))
        }
    if cfg.bootstrap is not None:
        bs = cfg.bootstrap
        s["bootstrap"] = {
            "distance_m": bootstrap_quantiles(dist, bs["seed"], bs["resamples"], bs["confidence"]),
            "final_angular_speed_deg_s": bootstrap_quantiles(
                wdeg, bs["seed"], bs["resamples"], bs["confidence"]
            ),
        }
        s["convergence"] = _convergence(dist, bs)
    return s


def _spin_row(cfg, w: float, res: MemberResults) -> dict:
    """One row of ``spin_study``: the case with initial angular speed ``w`` (deg/s)."""
    return {
        "initial_angular_speed_deg_s": w,
        "n": len(res),
        "distance_m": quantile_block(res["distance_m"]),
        "final_angular_speed_deg_s": _deg_block(res["final_angular_speed_rad_s"]),
        "stop_reasons": _reasons(res),
        "bootstrap": _bootstrap(
            cfg,
            {
                "distance_m": res["distance_m"],
                "final_angular_speed_deg_s": res["final_angular_speed_rad_s"] * RAD_S_TO_DEG_S,
            },
        ),
    }


def _size_row(cfg, L: float, L0: float, mass_kg: float, res: MemberResults, sd: dict | None, k: int) -> dict:
    """One row of ``size_study``: the case scaled to length ``L`` (m) from ``L0``; ``sd`` is the
    1DOF estimate over all lengths (:func:`fragmodel.ensemble.analyses.size_one_dof`), ``k`` this
    case's index in it."""
    d = cfg.size_stop_distance_m
    tag = f"{d:g}m"
    reached = res["stop_reason"] == "distance"
    return {
        "length_m": L,
        "scale": L / L0,
        "mass_kg": mass_kg * (L / L0) ** 3,
        "n": len(res),
        "stop_distance_m": d,
        "n_reached": int(np.count_nonzero(reached)),
        f"speed_at_{tag}_m_s": quantile_block(np.where(reached, res["final_speed_m_s"], np.nan)),
        f"lateral_drift_at_{tag}_m": quantile_block(np.where(reached, res["final_drift_m"], np.nan)),
        f"angular_speed_at_{tag}_deg_s": _deg_block(
            np.where(reached, res["final_angular_speed_rad_s"], np.nan)
        ),
        f"one_dof_speed_at_{tag}_m_s": None if sd is None else float(sd["speed_m_s"][k]),
        "one_dof_C_m": None if sd is None else float(sd["C_m"][k]),
        "stop_reasons": _reasons(res),
        "bootstrap": _bootstrap(
            cfg, {f"speed_at_{tag}_m_s": np.where(reached, res["final_speed_m_s"], np.nan)}
        ),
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


def _bootstrap(cfg, values: dict) -> dict | None:
    """Bootstrap intervals of the quantile blocks of the given samples (None when switched off)."""
    bs = cfg.bootstrap
    if bs is None:
        return None
    return {
        k: bootstrap_quantiles(v, bs["seed"], bs["resamples"], bs["confidence"]) for k, v in values.items()
    }


def _reasons(res: MemberResults) -> dict:
    r, c = np.unique(np.asarray(res["stop_reason"]).astype(str), return_counts=True)
    return {str(a): int(b) for a, b in zip(r, c, strict=True)}


def _aero_summary(aero) -> dict:
    from fragmodel.ensemble._flightio import aero_to_dict

    d = aero_to_dict(aero)
    for k in ("method", "parameters", "fragment", "flags"):
        if hasattr(aero, k):
            d[k] = getattr(aero, k)
    return d
