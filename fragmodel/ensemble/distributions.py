"""Scalar distributions of ensemble inputs (angular speed magnitude, size scale factor).

Every distribution is sampled by its inverse cumulative distribution function from one uniform
number ``u`` in (0, 1), so each member consumes the same random numbers whatever the
distribution (see :mod:`fragmodel.ensemble.spec` for the draw order).

Kinds (the ``kind`` key of the dict form)
-----------------------------------------
* ``fixed``: ``{"kind": "fixed", "value": x}``
* ``uniform``: ``{"kind": "uniform", "low": a, "high": b}`` (a <= b)
* ``loguniform``: ``{"kind": "loguniform", "low": a, "high": b}`` (0 < a <= b)
* ``lognormal``: ``{"kind": "lognormal", "median": m, "sigma": s}``: ``ln x`` normal with mean
  ``ln m`` and standard deviation ``s`` (> 0).
* ``normal``: ``{"kind": "normal", "mean": m, "sigma": s}``
* ``list``: ``{"kind": "list", "values": [...]}``: one of the values, each equally likely.

A plain number in a configuration file means ``fixed``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.special import ndtri

__all__ = ["Distribution", "open_uniform"]

_KEYS = {
    "fixed": ("value",),
    "uniform": ("low", "high"),
    "loguniform": ("low", "high"),
    "lognormal": ("median", "sigma"),
    "normal": ("mean", "sigma"),
    "list": ("values",),
}


def open_uniform(rng: np.random.Generator) -> float:
    """One uniform number strictly inside (0, 1) (53 random bits, offset by half a step)."""
    return (float(rng.integers(0, 2 ** 53)) + 0.5) / 2.0 ** 53


@dataclass(frozen=True)
class Distribution:
    """A scalar distribution sampled by inverse CDF.

    Attributes
    ----------
    kind : str, one of ``fixed, uniform, loguniform, lognormal, normal, list``
    params : tuple of (name, value) pairs, see the module docstring
    """

    kind: str
    params: tuple

    @classmethod
    def fixed(cls, value: float) -> Distribution:
        return cls.from_dict({"kind": "fixed", "value": value})

    @classmethod
    def from_dict(cls, d, name: str = "distribution") -> Distribution:
        """Build from the dict form (or a plain number = fixed); ``name`` is used in errors."""
        if isinstance(d, bool):
            raise ValueError(f"{name}: expected a number or a table with 'kind', got {d!r}")
        if isinstance(d, int | float):
            d = {"kind": "fixed", "value": d}
        if not isinstance(d, dict):
            raise ValueError(f"{name}: expected a number or a table with 'kind', got {d!r}")
        kind = d.get("kind")
        if kind not in _KEYS:
            raise ValueError(f"{name}: kind must be one of {sorted(_KEYS)}, got {kind!r}")
        extra = set(d) - set(_KEYS[kind]) - {"kind"}
        if extra:
            raise ValueError(f"{name}: unknown key(s) {sorted(extra)} for kind {kind!r} "
                             f"(expected {list(_KEYS[kind])})")
        missing = [k for k in _KEYS[kind] if k not in d]
        if missing:
            raise ValueError(f"{name}: kind {kind!r} needs {missing}")
        params: list[tuple[str, Any]] = []
        for k in _KEYS[kind]:
            v = d[k]
            if k == "values":
                if not isinstance(v, list | tuple) or not v:
                    raise ValueError(f"{name}: values must be a non-empty list of numbers")
                try:
                    vals = tuple(float(x) for x in v)
                except (TypeError, ValueError):
                    raise ValueError(f"{name}: values must be numbers, got {v!r}") from None
                if not all(math.isfinite(x) for x in vals):
                    raise ValueError(f"{name}: values must be finite")
                params.append((k, vals))
            else:
                if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                    raise ValueError(f"{name}: {k} must be a finite number, got {v!r}")
                params.append((k, float(v)))
        p = dict(params)
        if kind in ("uniform", "loguniform") and p["low"] > p["high"]:
            raise ValueError(f"{name}: low must not exceed high ({p['low']} > {p['high']})")
        if kind == "loguniform" and p["low"] <= 0:
            raise ValueError(f"{name}: loguniform needs low > 0, got {p['low']}")
        if kind == "lognormal" and (p["median"] <= 0 or p["sigma"] < 0):
            raise ValueError(f"{name}: lognormal needs median > 0 and sigma >= 0")
        if kind == "normal" and p["sigma"] < 0:
            raise ValueError(f"{name}: normal needs sigma >= 0, got {p['sigma']}")
        return cls(kind, tuple(params))

    def to_dict(self) -> dict:
        out: dict = {"kind": self.kind}
        for k, v in self.params:
            out[k] = list(v) if isinstance(v, tuple) else v
        return out

    def ppf(self, u: float) -> float:
        """Inverse CDF at ``u`` in (0, 1)."""
        p = dict(self.params)
        if self.kind == "fixed":
            return p["value"]
        if self.kind == "uniform":
            return p["low"] + u * (p["high"] - p["low"])
        if self.kind == "loguniform":
            return math.exp(math.log(p["low"]) + u * (math.log(p["high"]) - math.log(p["low"])))
        if self.kind == "lognormal":
            return p["median"] * math.exp(p["sigma"] * float(ndtri(u)))
        if self.kind == "normal":
            return p["mean"] + p["sigma"] * float(ndtri(u))
        vals = p["values"]
        return vals[min(int(u * len(vals)), len(vals) - 1)]

    @property
    def is_fixed(self) -> bool:
        return self.kind == "fixed"

    def support_min(self) -> float:
        """Smallest value the distribution can give (-inf for normal)."""
        p = dict(self.params)
        return {"fixed": lambda: p.get("value"), "uniform": lambda: p.get("low"),
                "loguniform": lambda: p.get("low"), "lognormal": lambda: 0.0,
                "normal": lambda: -math.inf, "list": lambda: min(p.get("values", (0.0,)))}[self.kind]()

    def describe(self, unit: str = "") -> str:
        """Short human-readable form, e.g. ``fixed 1000 deg/s``."""
        u = f" {unit}" if unit else ""
        p = dict(self.params)
        if self.kind == "fixed":
            return f"{p['value']:g}{u}"
        if self.kind in ("uniform", "loguniform"):
            return f"{self.kind} {p['low']:g}..{p['high']:g}{u}"
        if self.kind == "lognormal":
            return f"lognormal median {p['median']:g}{u}, sigma(ln) {p['sigma']:g}"
        if self.kind == "normal":
            return f"normal {p['mean']:g} +- {p['sigma']:g}{u}"
        return f"one of {list(p['values'])}{u}"
