"""The polar grid of a hazard study: geometric rings x azimuth sectors, exact areas, binning,
and the distance at which a radial density profile falls to a criterion.

Rings: edges ``e_k = r_min (1 + growth)^k``, ``k = 0..nr``, up to the first edge ``>= r_max``
(so a distance is resolved to ``growth`` at any range); the ring centres are the geometric
means ``R_k = sqrt(e_k e_{k+1})`` and are the radii of the range spheres the flights record.
Sectors: ``n_sectors`` equal azimuth sectors from 0 deg (east), counter-clockwise.

Areas (exact):

* ground cell ``(k, j)``: ``(dphi / 2) (e_{k+1}^2 - e_k^2)``, ``dphi`` the sector width in rad;
  summed over all cells ``pi (e_nr^2 - e_0^2)``;
* in-flight cell ``(k, j)``: the part of the sphere ``|r| = R_k`` in sector ``j`` and in the
  elevation band ``[b_lo, b_hi]``: ``R_k^2 dphi (sin b_hi - sin b_lo)`` (whole band of the
  sphere: ``2 pi R_k^2 (sin b_hi - sin b_lo)``; the whole sphere for [-90, 90]: ``4 pi R_k^2``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["MAX_RINGS", "PolarGrid", "distance_where"]

#: Most rings a grid may have (a growth too small for the range is refused).
MAX_RINGS = 10000


def _finite(value, key: str, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"grid.{key}: must be a number ({unit}), got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"grid.{key}: must be finite ({unit}), got {value!r}")
    return x


@dataclass(frozen=True)
class PolarGrid:
    """Geometric rings x azimuth sectors about the item.

    Parameters
    ----------
    r_min_m : float, m, the inner edge of the first ring (> 0)
    r_max_m : float, m, the grid reaches the first edge >= this (> r_min_m)
    growth : float, relative ring width, ``e_{k+1} / e_k - 1`` (> 0)
    n_sectors : int, azimuth sectors (>= 1; ``sectors`` in the TOML)
    inflight_band_deg : (2,) float, deg, elevation band ``[lo, hi]`` of each range sphere that
        counts in flight (-90 <= lo < hi <= 90)

    Attributes (derived)
    --------------------
    edges_m : (nr + 1,) m; centres_m : (nr,) m; n_rings : int
    azimuth_edges_deg : (ns + 1,) deg; azimuth_deg : (ns,) deg (sector centres)
    cell_area_m2 : (nr, ns) m^2, ground cells; sphere_area_m2 : (nr, ns) m^2, in-flight cells

    Raises
    ------
    ValueError naming ``grid.<key>`` for a bad parameter.
    """

    r_min_m: float = 5.0
    r_max_m: float = 5000.0
    growth: float = 0.10
    n_sectors: int = 12
    inflight_band_deg: tuple = (-10.0, 10.0)

    def __post_init__(self) -> None:
        r_min = _finite(self.r_min_m, "r_min_m", "m")
        r_max = _finite(self.r_max_m, "r_max_m", "m")
        growth = _finite(self.growth, "growth", "1")
        if r_min <= 0.0:
            raise ValueError(f"grid.r_min_m: must be positive (m), got {self.r_min_m!r}")
        if r_max <= r_min:
            raise ValueError(f"grid.r_max_m: must be above r_min_m ({r_min:g} m), got {self.r_max_m!r}")
        if growth <= 0.0:
            raise ValueError(f"grid.growth: must be positive, got {self.growth!r}")
        ns = self.n_sectors
        if isinstance(ns, bool) or not isinstance(ns, int | np.integer) or ns < 1:
            raise ValueError(f"grid.sectors: must be a positive integer, got {ns!r}")
        band = self.inflight_band_deg
        try:
            lo, hi = (float(b) for b in band)
        except (TypeError, ValueError):
            raise ValueError(f"grid.inflight_band_deg: must be [lo, hi] (deg of elevation), "
                             f"got {band!r}") from None
        if not (-90.0 <= lo < hi <= 90.0):
            raise ValueError(f"grid.inflight_band_deg: needs -90 <= lo < hi <= 90 deg, got {list(band)!r}")
        nr = self._ring_count(r_min, r_max, growth)
        if nr > MAX_RINGS:
            raise ValueError(f"grid.growth: {growth!r} gives {nr} rings from {r_min:g} m to {r_max:g} m; "
                             f"at most {MAX_RINGS}")
        for name, v in (("r_min_m", r_min), ("r_max_m", r_max), ("growth", growth), ("n_sectors", int(ns)),
                        ("inflight_band_deg", (lo, hi))):
            object.__setattr__(self, name, v)

    @staticmethod
    def _ring_count(r_min: float, r_max: float, growth: float) -> int:
        # the first k with r_min (1 + growth)^k >= r_max (1e-9: an r_max on an edge is that edge)
        return max(1, math.ceil(math.log(r_max / r_min) / math.log1p(growth) - 1e-9))

    @property
    def n_rings(self) -> int:
        """Number of rings ``nr``."""
        return self._ring_count(self.r_min_m, self.r_max_m, self.growth)

    @cached_property
    def edges_m(self) -> np.ndarray:
        """(nr + 1,) m, ``r_min (1 + growth)^k``."""
        e = self.r_min_m * (1.0 + self.growth) ** np.arange(self.n_rings + 1)
        e.setflags(write=False)
        return e

    @cached_property
    def centres_m(self) -> np.ndarray:
        """(nr,) m, geometric means of the ring edges (the range spheres' radii)."""
        e = self.edges_m
        c = np.sqrt(e[:-1] * e[1:])
        c.setflags(write=False)
        return c

    @property
    def sector_width_deg(self) -> float:
        return 360.0 / self.n_sectors

    @cached_property
    def azimuth_edges_deg(self) -> np.ndarray:
        """(ns + 1,) deg, 0 to 360."""
        a = np.linspace(0.0, 360.0, self.n_sectors + 1)
        a.setflags(write=False)
        return a

    @cached_property
    def azimuth_deg(self) -> np.ndarray:
        """(ns,) deg, sector centres."""
        a = (np.arange(self.n_sectors) + 0.5) * self.sector_width_deg
        a.setflags(write=False)
        return a

    @cached_property
    def cell_area_m2(self) -> np.ndarray:
        """(nr, ns) m^2, ground cells: ``(dphi / 2) (e_{k+1}^2 - e_k^2)``."""
        e = self.edges_m
        dphi = 2.0 * math.pi / self.n_sectors
        ring = 0.5 * dphi * (e[1:] ** 2 - e[:-1] ** 2)
        a = np.repeat(ring[:, None], self.n_sectors, axis=1)
        a.setflags(write=False)
        return a

    @cached_property
    def sphere_area_m2(self) -> np.ndarray:
        """(nr, ns) m^2, in-flight cells: ``R_k^2 dphi (sin b_hi - sin b_lo)``."""
        lo, hi = (math.radians(b) for b in self.inflight_band_deg)
        dphi = 2.0 * math.pi / self.n_sectors
        ring = self.centres_m ** 2 * dphi * (math.sin(hi) - math.sin(lo))
        a = np.repeat(ring[:, None], self.n_sectors, axis=1)
        a.setflags(write=False)
        return a

    def sector_index(self, azimuth_deg) -> np.ndarray:
        """Sector of each azimuth (deg; any value, wrapped into [0, 360): 360 is sector 0).

        Parameters
        ----------
        azimuth_deg : (...) float, deg

        Returns
        -------
        (...) int64, in [0, ns); -1 where the azimuth is not finite
        """
        a = np.asarray(azimuth_deg, dtype=float)
        ok = np.isfinite(a)
        w = np.mod(np.where(ok, a, 0.0), 360.0)
        j = np.floor(w / self.sector_width_deg).astype(np.int64)
        j = np.clip(j, 0, self.n_sectors - 1)  # mod can round up to 360.0 - ulp -> last sector
        return np.where(ok, j, -1)

    def ring_index(self, range_m) -> np.ndarray:
        """Ring of each range: ``k`` with ``e_k <= r < e_{k+1}``.

        Parameters
        ----------
        range_m : (...) float, m

        Returns
        -------
        (...) int64, in [0, nr); -1 outside the grid (``r < r_min``, ``r >= e_nr``) or not finite
        """
        r = np.asarray(range_m, dtype=float)
        k = np.searchsorted(self.edges_m, np.where(np.isfinite(r), r, -1.0), side="right") - 1
        bad = ~np.isfinite(r) | (k < 0) | (k >= self.n_rings)
        return np.where(bad, -1, k).astype(np.int64)

    def in_band(self, elevation_deg) -> np.ndarray:
        """(...) bool, ``lo <= elevation < hi`` (``<= hi`` when ``hi`` is 90); False for NaN."""
        e = np.asarray(elevation_deg, dtype=float)
        lo, hi = self.inflight_band_deg
        with np.errstate(invalid="ignore"):
            return (e >= lo) & ((e < hi) | ((hi >= 90.0) & (e <= hi)))

    def to_dict(self) -> dict:
        """hazard.json's ``grid``: the parameters and the derived rings and sectors."""
        return {
            "r_min_m": self.r_min_m, "r_max_m": self.r_max_m, "growth": self.growth,
            "n_sectors": self.n_sectors, "inflight_band_deg": list(self.inflight_band_deg),
            "n_rings": self.n_rings, "edges_m": self.edges_m.tolist(), "centres_m": self.centres_m.tolist(),
            "azimuth_edges_deg": self.azimuth_edges_deg.tolist(),
        }


def distance_where(centres_m, density, threshold, *,
                   at_last_m: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The largest range where a radial density profile reaches a threshold.

    Let ``k`` be the last ring with ``density[k] >= threshold``. The distance lies between
    ``R_k`` and ``R_{k+1}``, interpolated log-log: ``ln R = ln R_k + (ln q_k - ln c) /
    (ln q_k - ln q_{k+1}) (ln R_{k+1} - ln R_k)`` (exact for a power law such as
    ``1/R^2``). When ``q_{k+1} = 0`` (no fragment in the next ring) the interpolation is linear
    in ``q`` against ``ln R`` there instead. When the last ring still reaches the threshold the
    distance is ``at_last_m`` (default ``R_{nr-1}``; the analysis passes the grid's ``r_max_m``)
    and flagged (``status`` 1: the true distance is beyond the grid); when no ring reaches it,
    NaN (``status`` 2).

    Parameters
    ----------
    centres_m : (nr,) float, m, increasing
    density : (..., nr) float, m^-2 (NaN counts as 0)
    threshold : float, m^-2, > 0
    at_last_m : float, m, optional, the value reported when the last ring is still above

    Returns
    -------
    distance_m : (...) float, m
    ring : (...) int64, ``k`` (-1 when never reached)
    status : (...) int8, 0 interpolated, 1 still above at the last ring, 2 never reached
    """
    r = np.asarray(centres_m, dtype=float)
    q = np.nan_to_num(np.asarray(density, dtype=float), nan=0.0)
    nr = r.size
    if q.shape[-1] != nr:
        raise ValueError(f"density: last axis must have {nr} rings, got shape {q.shape}")
    c = float(threshold)
    above = q >= c
    any_above = above.any(axis=-1)
    k = np.where(any_above, nr - 1 - np.argmax(above[..., ::-1], axis=-1), -1)
    status = np.where(~any_above, 2, np.where(k == nr - 1, 1, 0)).astype(np.int8)
    kk = np.clip(k, 0, max(nr - 2, 0))
    k1 = np.minimum(kk + 1, nr - 1)
    qk = np.take_along_axis(q, kk[..., None], axis=-1)[..., 0]
    qk1 = np.take_along_axis(q, k1[..., None], axis=-1)[..., 0]
    lr0, lr1 = np.log(r[kk]), np.log(r[k1])
    with np.errstate(divide="ignore", invalid="ignore"):
        pos = qk1 > 0.0
        t_log = (np.log(qk) - math.log(c)) / (np.log(qk) - np.log(np.where(pos, qk1, 1.0)))
        t_lin = (qk - c) / (qk - qk1)
        t = np.where(pos, t_log, t_lin)
    t = np.clip(np.nan_to_num(t, nan=0.0), 0.0, 1.0)
    d = np.exp(lr0 + t * (lr1 - lr0))
    last = r[-1] if at_last_m is None else float(at_last_m)
    d = np.where(status == 1, last, np.where(status == 2, np.nan, d))
    return d, k.astype(np.int64), status
