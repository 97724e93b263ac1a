"""From the simulated fragments of a hazard study to density maps, distances and warnings.

Inputs are the members' crossings of the range spheres ``|r| = R_k`` (the grid's ring
centres) and their landings (:class:`fragmodel.hazard.result.HazardMembers`, or any object
with the same attributes), each member weighted by the real fragments it stands for.

Quantities (all maps (nr, ns): rings x azimuth sectors)
-------------------------------------------------------
* ``inflight_density_m2``: weighted crossings of the in-flight band of sphere ``R_k``
  (elevation of the crossing point in ``grid.inflight_band_deg``) in sector ``j`` (azimuth of
  the crossing point), per m^2 of that part of the sphere (``grid.sphere_area_m2``): the
  trajectory-normal density TP-12's inverse-square law speaks of. An isotropic source of ``N``
  fragments on straight lines gives ``N / (4 pi R^2)`` in every cell.
* ``hazardous_inflight_density_m2``: the same for crossings with ``0.5 m v^2 >=
  criteria.energy_j`` at the crossing (``cross_energy_j``).
* ``ground_density_m2`` / ``hazardous_ground_density_m2``: weighted landings per m^2 of ground
  cell (``grid.cell_area_m2``), cell of the impact point, hazardous by impact energy. For a
  stream arriving at angle ``g`` below the horizontal the ground density is ``q_n sin g``:
  low, flat (the far, hazardous) fragments hardly count, so the distances come from the
  in-flight density, never from the ground (pitfall 8).
* ``p_hit``: ``1 - exp(-q A)``, ``q`` the hazardous in-flight density, ``A`` the presented area.

Distances
---------
* ``hfd_m``: the largest range where the hazardous in-flight density reaches
  ``criteria.density_m2``. Pooled over the sectors, the density of ring ``k`` is the sum of its
  hazardous crossings over the sum of its band areas (``2 pi R_k^2 (sin b_hi - sin b_lo)``);
  by sector, each sector's own. Between ring centres the density is interpolated log-log
  (:func:`fragmodel.hazard.grid.distance_where`). When the density is still above the
  criterion at the last ring the value is ``grid.r_max_m`` (a lower bound) with a warning; when
  no ring reaches it the value is NaN with a warning (the distance is inside ``r_min_m``, or
  there are no hazardous fragments). ``n_members`` counts the simulated fragments with a
  hazardous in-band crossing of the ring that sets the distance (the last ring at or above the
  criterion); fewer than 10 is warned about.
* ``p_hit_range_m``: the same for the density ``-ln(1 - P) / A`` at which ``P(hit) =
  p_hit_target``.
* ``furthest_hazardous_m``: the largest horizontal range of a hazardous landing
  (``landing_m``) and the largest sphere radius crossed hazardously at any elevation
  (``crossing_m``); ``value`` is the larger. A maximum is set by one fragment: its interval
  shows how unstable it is.

Intervals (``ci95``): the percentile bootstrap over members. Each of ``bootstrap`` resamples
draws ``n`` members with replacement (resample ``b`` from its own stream
``SeedSequence(seed, spawn_key=(b,))``), as multinomial counts ``c_i`` (``np.bincount``), and
reweights them the way the sample was weighted: within each zone ``z`` the weights
``c_i w_i`` are scaled to add up to the zone's total ``sum_z w_i`` (the zone's real fragment
count). The cell sums of all resamples are one sparse product (members' crossings x counts).
``ci95`` is the 2.5 and 97.5 percentiles of the resampled values (NaN resamples left out).
"""

from __future__ import annotations

import math
import warnings as _warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from fragmodel.hazard.criteria import p_hit as _p_hit
from fragmodel.hazard.grid import PolarGrid, distance_where

__all__ = ["Analysis", "analyse", "MIN_MEMBERS"]

#: A distance set by fewer simulated fragments than this is flagged.
MIN_MEMBERS = 10
_MAP_NAMES = ("inflight_density_m2", "hazardous_inflight_density_m2", "ground_density_m2",
              "hazardous_ground_density_m2", "p_hit")
_STATUS = {0: "interpolated", 1: "beyond_grid", 2: "not_reached"}


@dataclass
class Analysis:
    """What :func:`analyse` gives.

    Attributes
    ----------
    inflight_density_m2, hazardous_inflight_density_m2 : (nr, ns) float, m^-2
    ground_density_m2, hazardous_ground_density_m2 : (nr, ns) float, m^-2
    p_hit : (nr, ns) float, P(hit) from the hazardous in-flight density
    hazardous_inflight_pooled_m2 : (nr,) float, m^-2, the hazardous in-flight density of each
        ring pooled over the sectors (what the pooled HFD is read from)
    hazardous_inflight_members : (nr, ns) int64, simulated fragments with a hazardous in-band
        crossing in each cell (sampling adequacy)
    range_m : (nr,) m, ring centres; azimuth_deg : (ns,) deg, sector centres
    hfd_m : dict, ``value`` (m), ``ci95`` [lo, hi], ``by_sector`` (ns values), ``by_sector_ci95``
        (ns [lo, hi]), ``n_members``, ``by_sector_n_members``, ``criterion_m2``, ``status``
        ("interpolated" | "beyond_grid" | "not_reached"), ``by_sector_status``
    p_hit_range_m : dict, the same form for the density of ``P(hit) = p_hit``, plus ``p_hit``
    furthest_hazardous_m : dict, ``value``, ``ci95``, ``landing_m`` and ``crossing_m`` (each
        ``value``, ``ci95``)
    warnings : list of str
    n_members : int, members analysed
    criterion_m2 : float, m^-2; p_hit_target : float; bootstrap : int; seed : int
    """

    inflight_density_m2: np.ndarray
    hazardous_inflight_density_m2: np.ndarray
    ground_density_m2: np.ndarray
    hazardous_ground_density_m2: np.ndarray
    p_hit: np.ndarray
    hazardous_inflight_pooled_m2: np.ndarray
    hazardous_inflight_members: np.ndarray
    range_m: np.ndarray
    azimuth_deg: np.ndarray
    hfd_m: dict
    p_hit_range_m: dict
    furthest_hazardous_m: dict
    warnings: list = field(default_factory=list)
    n_members: int = 0
    criterion_m2: float = math.nan
    p_hit_target: float = 0.01
    bootstrap: int = 0
    seed: int = 0

    def maps(self) -> dict[str, np.ndarray]:
        """The (nr, ns) maps by name (the variables of hazard.nc)."""
        return {name: getattr(self, name) for name in _MAP_NAMES}

    def to_dict(self, maps: bool = False) -> dict:
        """The analysis as plain values (NaN stays NaN: the writer makes it null).

        Keys: ``n_members``, ``criterion_m2``, ``p_hit_target``, ``bootstrap``, ``seed``,
        ``hfd_m``, ``p_hit_range_m``, ``furthest_hazardous_m``, ``warnings``, ``range_m``,
        ``hazardous_inflight_pooled_m2``; with ``maps=True`` also the (nr, ns) maps (nested
        lists) and ``hazardous_inflight_members``.
        """
        out = {
            "n_members": self.n_members, "criterion_m2": self.criterion_m2, "p_hit_target": self.p_hit_target,
            "bootstrap": self.bootstrap, "seed": self.seed,
            "hfd_m": self.hfd_m, "p_hit_range_m": self.p_hit_range_m,
            "furthest_hazardous_m": self.furthest_hazardous_m, "warnings": list(self.warnings),
            "range_m": self.range_m.tolist(),
            "hazardous_inflight_pooled_m2": self.hazardous_inflight_pooled_m2.tolist(),
        }
        if maps:
            out.update({k: v.tolist() for k, v in self.maps().items()})
            out["hazardous_inflight_members"] = self.hazardous_inflight_members.tolist()
        return out


def map_array(analysis, name: str) -> np.ndarray:
    """The (nr, ns) map ``name`` of an :class:`Analysis` (or of an object with the attribute, or
    with ``maps`` as a method or dict), as a float array: what the files and figures read."""
    v = getattr(analysis, name, None)
    if v is None:
        maps = analysis.maps() if callable(analysis.maps) else analysis.maps
        v = maps[name]
    return np.asarray(v, dtype=float)


def _array(members, name: str, shape: tuple) -> np.ndarray:
    if not hasattr(members, name):
        raise ValueError(f"members.{name}: missing")
    a = np.asarray(getattr(members, name))
    if a.shape != shape:
        raise ValueError(f"members.{name}: must have shape {shape}, got {a.shape}")
    return a


def _ci(values: np.ndarray) -> np.ndarray:
    """(..., 2) percentile interval over axis 0 (NaN resamples left out; all NaN: NaN)."""
    if values.shape[0] == 0:
        return np.full(values.shape[1:] + (2,), np.nan)
    with _warnings.catch_warnings():
        _warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = np.nanpercentile(values, [2.5, 97.5], axis=0)
    return np.stack([lo, hi], axis=-1)


def _f(x) -> float:
    return float(x)


def analyse(members, grid: PolarGrid, criteria, *, weights=None, bootstrap: int = 200, seed: int = 0,
            p_hit_target: float = 0.01) -> Analysis:
    """Density maps, distances with bootstrap intervals, and warnings of a set of members.

    Parameters
    ----------
    members : HazardMembers (or an object with its attributes): ``weight``, ``zone`` (optional:
        one zone), ``landed``, ``impact_x_m``, ``impact_y_m``, ``impact_range_m``,
        ``impact_energy_j`` (n,) and ``cross_energy_j``, ``cross_azimuth_deg``,
        ``cross_elevation_deg`` (n, nr) with NaN where a sphere was not crossed; the spheres
        are ``grid.centres_m`` (checked against ``members.range_m`` when present)
    grid : PolarGrid
    criteria : Criteria (``energy_j`` J, ``density_m2`` m^-2, ``presented_area_m2`` m^2)
    weights : (n,) float or None, real fragments per member (None: ``members.weight``); give
        them recomputed when ``members`` is a subset of a sample
    bootstrap : int >= 0, resamples for the intervals (0: intervals NaN)
    seed : int >= 0, seed of the resamples
    p_hit_target : float in (0, 1), the P(hit) whose range is reported

    Returns
    -------
    Analysis

    Raises
    ------
    ValueError naming the attribute or argument (``members.cross_energy_j: must have shape ...``).
    """
    if not isinstance(grid, PolarGrid):
        raise ValueError(f"grid: must be a PolarGrid, got {type(grid).__name__}")
    if isinstance(bootstrap, bool) or not isinstance(bootstrap, int | np.integer) or bootstrap < 0:
        raise ValueError(f"bootstrap: must be a non-negative integer, got {bootstrap!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed: must be a non-negative integer, got {seed!r}")
    p_target = float(p_hit_target)
    if not 0.0 < p_target < 1.0:
        raise ValueError(f"p_hit_target: must be in (0, 1), got {p_hit_target!r}")
    energy = float(criteria.energy_j)
    crit = float(criteria.density_m2)
    area = float(criteria.presented_area_m2)
    crit_p = -math.log1p(-p_target) / area

    w_src = getattr(members, "weight", None) if weights is None else weights
    if w_src is None:
        raise ValueError("members.weight: missing (or give weights=)")
    w = np.asarray(w_src, dtype=float)
    wname = "members.weight" if weights is None else "weights"
    if w.ndim != 1:
        raise ValueError(f"{wname}: must have shape (n,), got {w.shape}")
    n = w.size
    if n == 0:
        raise ValueError("members: no members to analyse")
    if not np.all(np.isfinite(w)) or np.any(w < 0.0):
        raise ValueError(f"{wname}: must be finite and >= 0")
    nr, ns = grid.n_rings, grid.n_sectors
    if hasattr(members, "range_m"):
        rm = np.asarray(members.range_m, dtype=float)
        if rm.shape != (nr,) or not np.allclose(rm, grid.centres_m, rtol=1e-9, atol=0.0):
            raise ValueError(f"members.range_m: the crossing spheres ({rm.size}) are not the grid's ring "
                             f"centres ({nr})")
    e_c = np.asarray(_array(members, "cross_energy_j", (n, nr)), dtype=float)
    az_c = np.asarray(_array(members, "cross_azimuth_deg", (n, nr)), dtype=float)
    el_c = np.asarray(_array(members, "cross_elevation_deg", (n, nr)), dtype=float)
    landed = _array(members, "landed", (n,)).astype(bool)
    ix = np.asarray(_array(members, "impact_x_m", (n,)), dtype=float)
    iy = np.asarray(_array(members, "impact_y_m", (n,)), dtype=float)
    ir = np.asarray(_array(members, "impact_range_m", (n,)), dtype=float)
    ie = np.asarray(_array(members, "impact_energy_j", (n,)), dtype=float)
    zone = np.asarray(getattr(members, "zone", np.zeros(n, np.int64)))
    if zone.shape != (n,):
        raise ValueError(f"members.zone: must have shape ({n},), got {zone.shape}")

    # ---- in flight: entries (member, cell) of crossings in the band --------------------------
    crossed = np.isfinite(e_c) & np.isfinite(az_c) & np.isfinite(el_c)
    with np.errstate(invalid="ignore"):
        haz_any = crossed & (e_c >= energy)
    band = crossed & grid.in_band(el_c)
    haz_band = band & haz_any
    sector_c = grid.sector_index(az_c)
    ring_of = np.broadcast_to(np.arange(nr), (n, nr))
    cell_c = ring_of * ns + np.where(crossed, sector_c, 0)
    mem_of = np.broadcast_to(np.arange(n)[:, None], (n, nr))
    ncell = nr * ns

    def cell_sum(mask, weights_):
        return np.bincount(cell_c[mask], weights=weights_[mem_of[mask]], minlength=ncell).reshape(nr, ns)

    sphere = np.asarray(grid.sphere_area_m2)
    inflight = cell_sum(band, w) / sphere
    haz_cells = cell_sum(haz_band, w)
    haz_inflight = haz_cells / sphere
    haz_members = np.bincount(cell_c[haz_band], minlength=ncell).reshape(nr, ns).astype(np.int64)
    band_area = sphere.sum(axis=1)
    pooled = haz_cells.sum(axis=1) / band_area

    # ---- on the ground ------------------------------------------------------------------------
    ok = landed & np.isfinite(ir) & np.isfinite(ix) & np.isfinite(iy)
    ring_g = grid.ring_index(np.where(ok, ir, np.nan))
    sector_g = grid.sector_index(np.degrees(np.arctan2(iy, ix)))
    on_grid = ok & (ring_g >= 0) & (sector_g >= 0)
    with np.errstate(invalid="ignore"):
        haz_land = ok & (ie >= energy)
    cell_g = ring_g * ns + sector_g
    ground = np.bincount(cell_g[on_grid], weights=w[on_grid], minlength=ncell).reshape(nr, ns)
    hmask = on_grid & haz_land
    haz_ground = np.bincount(cell_g[hmask], weights=w[hmask], minlength=ncell).reshape(nr, ns)
    cell_area = np.asarray(grid.cell_area_m2)

    # ---- distances ----------------------------------------------------------------------------
    centres = np.asarray(grid.centres_m)

    def distances(cells_2d):
        """cells (..., nr, ns) -> pooled (d, k, s) and by sector (d, k, s) for both thresholds."""
        pooled_q = cells_2d.sum(axis=-1) / band_area
        sector_q = np.swapaxes(cells_2d / sphere, -1, -2)
        out = {}
        for key, c in (("hfd", crit), ("p_hit", crit_p)):
            out[key] = (distance_where(centres, pooled_q, c, at_last_m=grid.r_max_m),
                        distance_where(centres, sector_q, c, at_last_m=grid.r_max_m))
        return out

    point = distances(haz_cells)

    # furthest hazardous landing / crossing, per member (NaN: none)
    land_v = np.where(haz_land, ir, np.nan)
    cross_v = np.where(haz_any.any(axis=1), centres[nr - 1 - np.argmax(haz_any[:, ::-1], axis=1)], np.nan)

    def nanmax(v):
        return float(np.nanmax(v)) if np.any(np.isfinite(v)) else math.nan

    # ---- bootstrap ----------------------------------------------------------------------------
    boot: dict[str, tuple[list[np.ndarray], list[np.ndarray]]] = {key: ([], []) for key in ("hfd", "p_hit")}
    boot_land: list[np.ndarray] = []
    boot_cross: list[np.ndarray] = []
    if bootstrap > 0:
        _, zone_inv = np.unique(zone, return_inverse=True)
        zone_inv = zone_inv.reshape(-1)
        nz = int(zone_inv.max()) + 1
        zone_total = np.bincount(zone_inv, weights=w, minlength=nz)
        rows = cell_c[haz_band]
        cols = mem_of[haz_band]
        mat = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(ncell, n))
        orders = []
        for v in (land_v, cross_v):
            valid = np.flatnonzero(np.isfinite(v))
            orders.append((valid[np.argsort(-v[valid], kind="stable")], v))
        chunk = max(1, min(bootstrap, 4_000_000 // max(n, 1)))
        for start in range(0, bootstrap, chunk):
            bs = range(start, min(bootstrap, start + chunk))
            counts = np.empty((len(bs), n), dtype=np.float64)
            for row, b in enumerate(bs):
                rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(b,)))
                counts[row] = np.bincount(rng.integers(0, n, size=n), minlength=n)
            cw = counts * w
            zsum = np.stack([cw[:, zone_inv == z].sum(axis=1) for z in range(nz)], axis=1)
            factor = np.divide(zone_total, zsum, out=np.zeros_like(zsum), where=zsum > 0)
            wb = cw * factor[:, zone_inv]
            cells_b = np.asarray(mat @ wb.T).T.reshape(len(bs), nr, ns)
            res = distances(cells_b)
            for key in boot:
                boot[key][0].append(res[key][0][0])
                boot[key][1].append(res[key][1][0])
            present = counts > 0
            for (order, v), sink in zip(orders, (boot_land, boot_cross), strict=True):
                if order.size == 0:
                    sink.append(np.full(len(bs), np.nan))
                    continue
                p = present[:, order]
                first = np.argmax(p, axis=1)
                sink.append(np.where(p.any(axis=1), v[order][first], np.nan))

    def stack(parts, shape_tail):
        return np.concatenate(parts, axis=0) if parts else np.empty((0,) + shape_tail)

    warnings: list[str] = []

    def distance_block(key: str, label: str, criterion: float) -> dict:
        (d, k, s), (ds, ks, ss) = point[key]
        d, k, s = float(d), int(k), int(s)
        n_set = int(haz_members[k].sum()) if s != 2 else 0
        n_sec = [int(haz_members[kj, j]) if sj != 2 else 0
                 for j, (kj, sj) in enumerate(zip(ks, ss, strict=True))]
        ci = _ci(stack(boot[key][0], ()))
        ci_s = _ci(stack(boot[key][1], (ns,)))
        what = f"1 per {1.0 / criterion:.4g} m^2"
        if s == 2:
            warnings.append(f"{label}: the hazardous in-flight density never reaches {what} on the grid "
                            f"(first ring R = {centres[0]:.4g} m): the distance is NaN (inside "
                            f"grid.r_min_m, or no hazardous fragments)")
        elif s == 1:
            warnings.append(f"{label}: the hazardous in-flight density is still above {what} at the last "
                            f"ring (R = {centres[-1]:.4g} m): reported as grid.r_max_m = {grid.r_max_m:g} m, "
                            f"a lower bound; raise grid.r_max_m")
        if s != 2 and n_set < MIN_MEMBERS:
            warnings.append(f"{label}: set by only {n_set} simulated fragments (hazardous in-band crossings "
                            f"of the ring at R = {centres[k]:.4g} m; fewer than {MIN_MEMBERS}): poorly "
                            f"sampled, run more members")
        few = [j for j in range(ns) if ss[j] != 2 and n_sec[j] < MIN_MEMBERS]
        if few:
            warnings.append(f"{label}.by_sector: sectors {few} (of {ns}, from 0 at east) set by fewer than "
                            f"{MIN_MEMBERS} simulated fragments")
        beyond = [j for j in range(ns) if ss[j] == 1]
        if beyond and s != 1:
            warnings.append(f"{label}.by_sector: sectors {beyond} still above {what} at the last ring: "
                            f"reported as grid.r_max_m")
        return {
            "value": d, "ci95": [_f(ci[0]), _f(ci[1])],
            "by_sector": [float(x) for x in ds], "by_sector_ci95": [[_f(a), _f(b)] for a, b in ci_s],
            "n_members": n_set, "by_sector_n_members": n_sec, "criterion_m2": criterion,
            "status": _STATUS[s], "by_sector_status": [_STATUS[int(x)] for x in ss],
            "ring_m": float(centres[k]) if k >= 0 else math.nan,
        }

    hfd = distance_block("hfd", "hfd_m", crit)
    p_range = distance_block("p_hit", "p_hit_range_m", crit_p)
    p_range["p_hit"] = p_target

    land_b, cross_b = stack(boot_land, ()), stack(boot_cross, ())
    both_b = np.fmax(land_b, cross_b) if land_b.size else land_b
    ci_l, ci_c, ci_b = _ci(land_b), _ci(cross_b), _ci(both_b)
    furthest = {
        "value": nanmax(np.array([nanmax(land_v), nanmax(cross_v)])),
        "ci95": [_f(ci_b[0]), _f(ci_b[1])],
        "landing_m": {"value": nanmax(land_v), "ci95": [_f(ci_l[0]), _f(ci_l[1])]},
        "crossing_m": {"value": nanmax(cross_v), "ci95": [_f(ci_c[0]), _f(ci_c[1])]},
    }

    return Analysis(
        inflight_density_m2=inflight,
        hazardous_inflight_density_m2=haz_inflight,
        ground_density_m2=ground / cell_area,
        hazardous_ground_density_m2=haz_ground / cell_area,
        p_hit=_p_hit(haz_inflight, area),
        hazardous_inflight_pooled_m2=pooled,
        hazardous_inflight_members=haz_members,
        range_m=centres.copy(),
        azimuth_deg=np.asarray(grid.azimuth_deg).copy(),
        hfd_m=hfd,
        p_hit_range_m=p_range,
        furthest_hazardous_m=furthest,
        warnings=warnings,
        n_members=int(n),
        criterion_m2=crit,
        p_hit_target=p_target,
        bootstrap=int(bootstrap),
        seed=int(seed),
    )
