"""Ensemble statistics: quantile blocks, histograms, bootstrap intervals, lateral drift.

One function, :func:`quantile_block`, makes every distribution summary in the study output, so
the keys are the same everywhere: ``min, p05, p25, median, p75, p95, max, mean, skewness``.

Definitions
-----------
* Quantiles: numpy's default (linear interpolation between order statistics, Hyndman-Fan
  type 7), so ``median`` of ``[1, 2, 3, 4]`` is 2.5 and ``p25`` is 1.75.
* Skewness: the moment coefficient ``g1 = m3 / m2**1.5`` with the biased central moments
  ``m_k = mean((x - mean)**k)`` (scipy's ``skew(bias=True)``). Negative = left skew (a longer
  tail towards small values, as the report's Figure 5-4). Zero for fewer than 3 values or a
  constant sample.
* Bootstrap: the percentile bootstrap (Efron) with ``n_resamples`` resamples of the same size
  drawn with replacement from a seeded generator; the interval of each statistic is the
  ``(1-c)/2`` and ``(1+c)/2`` quantiles of its resampled values.
* Lateral drift (eq. 5.1): ``delta(x) = sqrt(y(x)^2 + z(x)^2)`` at downrange stations ``x``;
  ``mean_ratio = mean(delta) / x`` and ``max_ratio = max(delta) / x`` (the report's "drift
  ratio": 0.8 % at 20 m to 1.5 % at 100 m for the mean).

Members that did not reach a quantity (NaN, e.g. a station beyond where they stopped) are left
out of its statistics and counted in ``n``.

The summary of an ensemble built from these blocks (one set of keys for the study and the
catalogue) is :func:`fragmodel.ensemble.summary.summarize`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "QUANTILE_KEYS",
    "quantile_block",
    "histogram",
    "bootstrap_quantiles",
    "drift_statistics",
    "skewness",
]

#: Keys of every quantile block, in order.
QUANTILE_KEYS = ("min", "p05", "p25", "median", "p75", "p95", "max", "mean", "skewness")
_Q = {"p05": 0.05, "p25": 0.25, "median": 0.5, "p75": 0.75, "p95": 0.95}


def _clean(values, name: str) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"{name} must have shape (n,), got {x.shape}")
    return x[np.isfinite(x)]


def skewness(values) -> float:
    """Moment skewness ``g1 = m3 / m2**1.5`` of the finite values (0 if undefined).

    Parameters
    ----------
    values : (n,) float
    """
    x = _clean(values, "values")
    if x.size < 3:
        return 0.0
    d = x - x.mean()
    m2 = float(np.mean(d * d))
    if m2 <= 0.0 or m2 <= (1e-14 * max(abs(float(x.mean())), 1e-300)) ** 2:
        return 0.0
    return float(np.mean(d * d * d) / m2 ** 1.5)


def quantile_block(values) -> dict:
    """Distribution summary with the keys of :data:`QUANTILE_KEYS` plus ``n``.

    Parameters
    ----------
    values : (n,) float, in the unit the caller names in the key (NaN entries are skipped).

    Returns
    -------
    dict with ``min, p05, p25, median, p75, p95, max, mean, skewness`` (floats; NaN when no
    finite value) and ``n`` (number of finite values).
    """
    x = _clean(values, "values")
    out: dict = {}
    if x.size == 0:
        out.update({k: float("nan") for k in QUANTILE_KEYS})
        out["n"] = 0
        return out
    qs = np.quantile(x, [_Q[k] for k in ("p05", "p25", "median", "p75", "p95")])
    out["min"] = float(x.min())
    for k, v in zip(("p05", "p25", "median", "p75", "p95"), qs, strict=True):
        out[k] = float(v)
    out["max"] = float(x.max())
    out["mean"] = float(x.mean())
    out["skewness"] = skewness(x)
    out["n"] = int(x.size)
    return out


def histogram(values, bins: int | np.ndarray = 15, range_: tuple[float, float] | None = None,
              log: bool = False) -> dict:
    """Histogram of the finite values.

    Parameters
    ----------
    values : (n,) float
    bins : int or (k+1,) float edges
    range_ : (low, high) or None
    log : bool
        Logarithmically spaced edges (for angular speeds spanning decades); values <= 0 are
        left out.

    Returns
    -------
    dict with ``edges`` (k+1,) list and ``counts`` (k,) list of int.
    """
    x = _clean(values, "values")
    if log:
        x = x[x > 0]
        if x.size and isinstance(bins, int | np.integer):
            lo, hi = (np.log10(range_[0]), np.log10(range_[1])) if range_ else \
                (np.log10(x.min()), np.log10(x.max()))
            if hi <= lo:
                hi = lo + 1e-9
            bins = np.logspace(lo, hi, int(bins) + 1)
    if x.size == 0:
        return {"edges": [], "counts": []}
    rng = range_ if not log else None
    try:
        counts, edges = np.histogram(x, bins=bins, range=rng)
    except ValueError:
        if rng is not None or not isinstance(bins, int | np.integer):
            raise
        # values a few ulps apart (every member stopped at the stop distance): numpy cannot make
        # finite bins over that span; widen it as numpy itself does for equal values
        counts, edges = np.histogram(x, bins=bins, range=(float(x.min()) - 0.5, float(x.max()) + 0.5))
    return {"edges": [float(e) for e in edges], "counts": [int(c) for c in counts]}


def bootstrap_quantiles(values, seed: int = 0, n_resamples: int = 1000,
                        confidence: float = 0.95) -> dict:
    """Percentile-bootstrap confidence intervals of every quantile-block statistic.

    Parameters
    ----------
    values : (n,) float
    seed : int
        Root seed of the resampling generator (recorded in the output).
    n_resamples : int
    confidence : float in (0, 1)

    Returns
    -------
    dict: for each key of :data:`QUANTILE_KEYS` a ``{"low", "high"}`` interval, plus
    ``confidence``, ``n_resamples``, ``seed`` and ``n``.
    """
    if not (0.0 < confidence < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if int(n_resamples) < 10:
        raise ValueError(f"n_resamples must be at least 10, got {n_resamples}")
    x = _clean(values, "values")
    out: dict = {"confidence": float(confidence), "n_resamples": int(n_resamples), "seed": int(seed),
                 "n": int(x.size)}
    if x.size < 2:
        for k in QUANTILE_KEYS:
            out[k] = {"low": float("nan"), "high": float("nan")}
        return out
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)))
    idx = rng.integers(0, x.size, size=(int(n_resamples), x.size))
    s = np.sort(x[idx], axis=1)
    stats = {
        "min": s[:, 0],
        "max": s[:, -1],
        "mean": s.mean(axis=1),
    }
    qs = np.quantile(s, [_Q[k] for k in ("p05", "p25", "median", "p75", "p95")], axis=1)
    for k, v in zip(("p05", "p25", "median", "p75", "p95"), qs, strict=True):
        stats[k] = v
    d = s - s.mean(axis=1, keepdims=True)
    m2 = np.mean(d * d, axis=1)
    m3 = np.mean(d * d * d, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        stats["skewness"] = np.where(m2 > 0, m3 / np.where(m2 > 0, m2, 1.0) ** 1.5, 0.0)
    lo, hi = (1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0
    for k in QUANTILE_KEYS:
        a, b = np.quantile(stats[k], [lo, hi])
        out[k] = {"low": float(a), "high": float(b)}
    return out


def drift_statistics(station_drift_m, stations_m) -> list[dict]:
    """Lateral drift statistics per downrange station (Figure 5-5, eq. 5.1).

    Parameters
    ----------
    station_drift_m : (n, k) float
        Drift ``sqrt(y^2 + z^2)`` of each member at each station, m; NaN where a member
        stopped before the station.
    stations_m : (k,) float, station positions x, m (> 0)

    Returns
    -------
    list of k dicts with ``x_m, mean_m, max_m, mean_ratio, max_ratio, n_reached`` and the
    quantile block ``drift_m``.
    """
    d = np.asarray(station_drift_m, dtype=float)
    x = np.asarray(stations_m, dtype=float).reshape(-1)
    if d.ndim != 2 or d.shape[1] != x.size:
        raise ValueError(f"station_drift_m must have shape (n, {x.size}) for {x.size} stations, "
                         f"got {d.shape}")
    if np.any(~(x > 0)):
        raise ValueError(f"drift stations must be positive distances in m, got {x.tolist()}")
    out = []
    for j, xj in enumerate(x):
        col = d[:, j][np.isfinite(d[:, j])]
        mean = float(col.mean()) if col.size else float("nan")
        mx = float(col.max()) if col.size else float("nan")
        out.append({"x_m": float(xj), "mean_m": mean, "max_m": mx, "mean_ratio": mean / float(xj),
                    "max_ratio": mx / float(xj), "n_reached": int(col.size),
                    "drift_m": quantile_block(col)})
    return out
