"""The one summary of an ensemble's members: the block the catalogue stores per ensemble and the
study writes per case (orientation ensemble, spin and size cases).

:func:`summarize` ``(results, *, stations_m=None, options=None) -> dict`` (JSON-ready: plain Python
values, NaN as ``None``). Its keys, one set everywhere, units in the names:

``n``
    members summarised.
``stop_reasons``
    ``{reason: count}`` (``fragmodel.flight.STOP_REASONS``).
``distance_m``, ``time_s``, ``final_speed_m_s``, ``final_angular_speed_deg_s``, ``final_drift_m``
    quantile blocks (:func:`fragmodel.ensemble.stats.quantile_block`: ``min, p05, p25, median,
    p75, p95, max, mean, skewness, n``) of the distance to the stop (m), the flight time (s), the
    final speed (m/s), the final angular speed in **deg/s** (the report's unit; computed from the
    samples in deg/s, ``rad/s * 180/pi``, never by scaling a rad/s block) and the final lateral
    drift ``sqrt(y^2 + z^2)`` (m).
``lateral_drift``
    per drift station (``[]`` without stations): ``x_m, mean_m, max_m, mean_ratio, max_ratio,
    n_reached`` and the quantile block ``drift_m`` (:func:`~fragmodel.ensemble.stats.drift_statistics`).
``histogram``
    ``{"distance_m": {edges, counts}, "final_angular_speed_deg_s": {edges, counts}}`` (the
    angular speed on log-spaced edges).
``tumbling``
    ``None`` with ``options.tumbling = None``; else, when some member has a tumbling class,
    ``fraction_max_axis, fraction_min_axis, fraction_other, n`` (classified members),
    ``classified: true``, ``n_unclassified``, ``options`` (the classification's
    ``window_fraction, max_cone_deg, sign_fraction``), ``nearest_axis_fraction {max, mid, min}``
    (the principal axis omega stays closest to on average over the late window) and
    ``mean_alignment {max, mid, min}`` (mean |cos| to each axis); when none has a class,
    ``{"classified": false, "n_unclassified": n}``.
``bootstrap``
    ``None`` without ``options.bootstrap_seed``; else for each of ``options.bootstrap_keys`` the
    percentile-bootstrap intervals of its quantile block
    (:func:`~fragmodel.ensemble.stats.bootstrap_quantiles`).

A caller adds its own keys beside these (the study: ``one_dof``, ``convergence``; the catalogue:
``refreshed_at``, ``warnings``), never other names for the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fragmodel.ensemble.stats import bootstrap_quantiles, drift_statistics, histogram, quantile_block
from fragmodel.ensemble.tumbling import TumblingOptions, tumbling_fractions
from fragmodel.jsonsafe import to_jsonable

__all__ = ["SummaryOptions", "summarize", "QUANTITIES", "RAD_S_TO_DEG_S"]

RAD_S_TO_DEG_S = 180.0 / math.pi

#: The quantile blocks of a summary (also the keys ``bootstrap_keys`` may name).
QUANTITIES = ("distance_m", "time_s", "final_speed_m_s", "final_angular_speed_deg_s", "final_drift_m")


@dataclass(frozen=True)
class SummaryOptions:
    """What :func:`summarize` computes besides the quantile blocks.

    Attributes
    ----------
    histogram_bins : int, bins of the two histograms (the report's Figures 5-4 and 5-6 use
        10-15 bins for 100 members)
    bootstrap_seed : int or None, root seed of the bootstrap resampling (None = no ``bootstrap``)
    bootstrap_resamples : int (>= 10); bootstrap_confidence : float in (0, 1)
    bootstrap_keys : the quantities (of :data:`QUANTITIES`) given bootstrap intervals
    tumbling : the :class:`TumblingOptions` the members were classified with (recorded in the
        block), or None for no ``tumbling`` block (``null``)
    """

    histogram_bins: int = 15
    bootstrap_seed: int | None = None
    bootstrap_resamples: int = 1000
    bootstrap_confidence: float = 0.95
    bootstrap_keys: tuple[str, ...] = ("distance_m", "final_angular_speed_deg_s")
    tumbling: TumblingOptions | None = TumblingOptions()

    def __post_init__(self) -> None:
        if isinstance(self.histogram_bins, bool) or not isinstance(self.histogram_bins, int) \
                or self.histogram_bins < 1:
            raise ValueError(f"histogram_bins must be a positive integer, got {self.histogram_bins!r}")
        unknown = [k for k in self.bootstrap_keys if k not in QUANTITIES]
        if unknown:
            raise ValueError(f"bootstrap_keys: unknown {unknown}; expected some of {list(QUANTITIES)}")
        if self.bootstrap_seed is not None:
            if not 0.0 < self.bootstrap_confidence < 1.0:
                raise ValueError(f"bootstrap_confidence must be in (0, 1), got {self.bootstrap_confidence}")
            if int(self.bootstrap_resamples) < 10:
                raise ValueError(f"bootstrap_resamples must be at least 10, got {self.bootstrap_resamples}")


def summarize(results, *, stations_m=None, options: SummaryOptions | None = None) -> dict:
    """The summary block of a set of members (keys: the module docstring).

    Parameters
    ----------
    results : :class:`~fragmodel.ensemble.results.MemberResults` (any mapping-like with its
        columns ``distance_m (n,)``, ``time_s (n,)``, ``final_speed_m_s (n,)``,
        ``final_angular_speed_rad_s (n,)`` rad/s, ``final_drift_m (n,)``, ``stop_reason (n,)``,
        ``station_drift_m (n, k)``, ``tumbling (n,)`` ("" = not classified) and
        ``tumbling_alignment (n, 3)``)
    stations_m : (k,) float, m, the drift stations of ``station_drift_m`` (default:
        ``results.stations_m``)
    options : SummaryOptions (default: no bootstrap, a tumbling block)

    Returns
    -------
    dict of plain JSON values (NaN -> None).
    """
    opt = options or SummaryOptions()
    if stations_m is None:
        stations_m = results.stations_m
    stations = np.asarray(stations_m, dtype=float).reshape(-1)
    n = len(results)
    dist = np.asarray(results["distance_m"], dtype=float)
    wdeg = np.asarray(results["final_angular_speed_rad_s"], dtype=float) * RAD_S_TO_DEG_S
    samples = {
        "distance_m": dist,
        "time_s": np.asarray(results["time_s"], dtype=float),
        "final_speed_m_s": np.asarray(results["final_speed_m_s"], dtype=float),
        "final_angular_speed_deg_s": wdeg,
        "final_drift_m": np.asarray(results["final_drift_m"], dtype=float),
    }
    reasons, counts = np.unique(np.asarray(results["stop_reason"]).astype(str), return_counts=True)
    out: dict = {"n": n, "stop_reasons": {str(r): int(c) for r, c in zip(reasons, counts, strict=True)}}
    for key in QUANTITIES:
        out[key] = quantile_block(samples[key])
    out["lateral_drift"] = []
    if stations.size:
        drift = np.asarray(results["station_drift_m"], dtype=float).reshape(n, stations.size)
        out["lateral_drift"] = drift_statistics(drift, stations)
    out["histogram"] = {
        "distance_m": histogram(dist, opt.histogram_bins),
        "final_angular_speed_deg_s": histogram(wdeg, opt.histogram_bins, log=True),
    }
    out["tumbling"] = None if opt.tumbling is None else _tumbling(results, n, opt.tumbling)
    out["bootstrap"] = None
    if opt.bootstrap_seed is not None:
        out["bootstrap"] = {
            k: bootstrap_quantiles(samples[k], opt.bootstrap_seed, opt.bootstrap_resamples,
                                   opt.bootstrap_confidence)
            for k in opt.bootstrap_keys
        }
    return to_jsonable(out)


def _tumbling(results, n: int, options: TumblingOptions) -> dict:
    labels = [x for x in results["tumbling"] if x]
    if not labels:
        return {"classified": False, "n_unclassified": n}
    t = tumbling_fractions(labels)
    t["classified"] = True
    t["n_unclassified"] = n - len(labels)
    t["options"] = {
        "window_fraction": options.window_fraction,
        "max_cone_deg": options.max_cone_deg,
        "sign_fraction": options.sign_fraction,
    }
    # a softer measure beside the classification: the principal axis omega stays closest to on
    # average over the late window (largest mean |cos|), and the mean alignments
    al = np.asarray(results["tumbling_alignment"], dtype=float).reshape(n, 3)
    ok = np.all(np.isfinite(al), axis=1)
    near = np.argmax(al[ok], axis=1) if np.any(ok) else np.zeros(0, dtype=int)
    m = max(int(np.count_nonzero(ok)), 1)
    t["nearest_axis_fraction"] = {
        "max": float(np.count_nonzero(near == 0) / m),
        "mid": float(np.count_nonzero(near == 1) / m),
        "min": float(np.count_nonzero(near == 2) / m),
    }
    t["mean_alignment"] = {
        k: float(np.mean(al[ok, j])) if np.any(ok) else None for j, k in enumerate(("max", "mid", "min"))
    }
    return t
