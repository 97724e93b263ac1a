"""Figures of a hazard study (issue 22), drawn from plain arrays (SI in, display units here).

Like :mod:`fragmodel.plots.ensemble`: every ``plot_*`` function writes one PNG of a fixed pixel
size to ``path`` (a file name, or a binary file-like object such as ``io.BytesIO``) and returns
it; matplotlib through its object API on an Agg canvas, never pyplot.
:func:`hazard_figures` draws all of them from a :class:`fragmodel.hazard.result.HazardResult`.

Figures
-------
* :func:`plot_hazard_map`: polar map of the hazardous in-flight density (log colour scale; rings
  on a log or linear radius), the criterion's contour, the hazardous fragment distance (HFD) by
  sector (arcs) and overall (circle), TP-12's and the policy distance (dashed circles).
* :func:`plot_density_range`: hazardous in-flight density against range, by sector and pooled
  (with its 95 % bootstrap interval), the criterion line and TP-12's curve.
* :func:`plot_energy_range`: kinetic energy at each range sphere for a sample of members and at
  the impacts, with the hazardous energy (58 ft lbf = 78.64 J).
* :func:`plot_mass_distribution`: the members' weighted N(>m) against Mott's.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import BinaryIO, cast

import numpy as np
from matplotlib import colormaps, patheffects
from matplotlib.colors import LogNorm
from matplotlib.lines import Line2D
from matplotlib.projections.polar import PolarAxes
from matplotlib.ticker import FixedLocator, FuncFormatter

from fragmodel.hazard.analysis import map_array
from fragmodel.plots.ensemble import STYLE, FigureStyle, _figure, _log_ticks, _save

__all__ = [
    "plot_hazard_map",
    "plot_density_range",
    "plot_energy_range",
    "plot_mass_distribution",
    "hazard_figures",
    "pooled_density_interval",
    "FIGURE_FILES",
]

#: Figure name -> file name written by :func:`hazard_figures`.
FIGURE_FILES = {
    "hazard_map": "fig_hazard_map.png",
    "density_range": "fig_density_range.png",
    "energy_range": "fig_energy_range.png",
    "mass_distribution": "fig_mass_distribution.png",
}

_TP12_COLOR = "tab:red"
_POLICY_COLOR = "tab:purple"
_HFD_COLOR = "k"


def _arr(x) -> np.ndarray:
    """Float array with None -> NaN."""
    if x is None:
        return np.array([], dtype=float)
    return np.array([np.nan if v is None else v for v in np.ravel(np.asarray(x, dtype=object))], dtype=float)


def _fin(v) -> float | None:
    """A finite float or None."""
    if v is None:
        return None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _m(v: float) -> str:
    """A distance for a legend: 1234 m, 56.7 m."""
    return f"{v:,.0f} m" if v >= 100 else f"{v:.3g} m"


def _metres(v, _pos=None) -> str:
    return f"{v:g} m" if v < 1e4 else f"{v:,.0f} m"


# ----------------------------------------------------------------------------- 1: the polar map


def plot_hazard_map(path, range_edges_m, azimuth_edges_deg, density_m2, *, criterion_m2: float,
                    hfd_m=None, hfd_by_sector_m=None, tp12_m=None, policy_m=None, radius: str = "log",
                    title: str = "", style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Polar map of the hazardous in-flight density.

    Parameters
    ----------
    path : output PNG (file name or binary file-like object)
    range_edges_m : (nr+1,) float, m, ring edges
    azimuth_edges_deg : (ns+1,) float, deg, sector edges (counter-clockwise from +x = east)
    density_m2 : (nr, ns) float, m^-2 (zero or NaN cells are left blank)
    criterion_m2 : float, m^-2, the density that sets the distance (its contour is drawn)
    hfd_m : overall HFD, m (circle) or None / NaN
    hfd_by_sector_m : (ns,) m, HFD by sector (arcs over each sector), NaN where not reached
    tp12_m, policy_m : TP-12's closed-form and the policy (DoD / 14 CFR 420) distance, m
    radius : "log" (rings evenly spaced in log r) or "linear"
    """
    edges = _arr(range_edges_m)
    az = _arr(azimuth_edges_deg)
    q = np.asarray(density_m2, dtype=float)
    if q.shape != (edges.size - 1, az.size - 1):
        raise ValueError(f"density_m2 must have shape ({edges.size - 1}, {az.size - 1}), got {q.shape}")
    if radius not in ("log", "linear"):
        raise ValueError(f"radius must be 'log' or 'linear', got {radius!r}")
    log = radius == "log"
    marks = [v for v in (_fin(hfd_m), _fin(tp12_m), _fin(policy_m)) if v is not None and v > 0]
    r_hi = max([edges[-1]] + [1.08 * v for v in marks])
    r_lo = edges[0]

    def rho(r):
        r = np.asarray(r, dtype=float)
        return np.log10(r) if log else r

    fig = _figure(style=style)
    ax = cast(PolarAxes, fig.add_subplot(1, 1, 1, projection="polar"))
    if log:
        ax.set_rorigin(float(rho(r_lo)) - 0.25 * (float(rho(r_hi)) - float(rho(r_lo))))
    # each sector drawn as several thin cells so that the rings stay round
    ns = az.size - 1
    sub = max(1, math.ceil(180 / ns))
    th = np.concatenate([np.linspace(az[k], az[k + 1], sub + 1)[:-1] for k in range(ns)] + [az[-1:]])
    th = np.radians(th)
    qf = np.repeat(q, sub, axis=1)
    pos = qf[np.isfinite(qf) & (qf > 0)]
    shown = np.where(np.isfinite(qf) & (qf > 0), qf, np.nan)
    handles = []
    if pos.size:
        vmin, vmax = float(pos.min()), float(pos.max())
        if vmax <= vmin:
            vmin, vmax = vmin / 10, vmax * 10
        T, R = np.meshgrid(th, rho(edges))
        mesh = ax.pcolormesh(T, R, np.ma.masked_invalid(shown), norm=LogNorm(vmin, vmax), cmap="viridis",
                             shading="flat")
        fig.colorbar(mesh, ax=ax, pad=0.04, shrink=0.9,
                     label="hazardous in-flight density (fragments per m^2, log scale)")
        if q.shape[0] >= 2 and vmin < criterion_m2 < vmax:
            # contour on the cell centres, closed around the circle
            tc = 0.5 * (th[:-1] + th[1:])
            tc = np.concatenate([tc, tc[:1] + 2 * np.pi])
            rc = rho(np.sqrt(edges[:-1] * edges[1:]))
            z = np.log10(np.where(np.isfinite(qf) & (qf > 0), qf, vmin / 1e3))
            z = np.concatenate([z, z[:, :1]], axis=1)
            halo = [patheffects.withStroke(linewidth=3.2, foreground="k")]
            cs = ax.contour(tc, rc, z, levels=[math.log10(criterion_m2)], colors="w", linewidths=1.6,
                            linestyles="solid")
            cs.set(path_effects=halo)
            handles.append(Line2D([], [], color="w", lw=1.6, path_effects=halo,
                                  label=f"criterion contour, 1 per {1 / criterion_m2:.5g} m^2"))
    else:
        ax.text(0.5, 0.5, "no hazardous crossing on the grid", transform=ax.transAxes, ha="center",
                va="center", fontsize=10, color="0.3")
    circle = np.linspace(0, 2 * np.pi, 361)
    h = _fin(hfd_m)
    by = _arr(hfd_by_sector_m)
    if by.size == ns and np.isfinite(by).any():
        for k in range(ns):
            if np.isfinite(by[k]) and by[k] > 0:
                t = np.radians(np.linspace(az[k], az[k + 1], 30))
                ax.plot(t, np.full(t.size, rho(by[k])), color="tab:orange", lw=3.0, solid_capstyle="butt")
        handles.append(Line2D([], [], color="tab:orange", lw=3.0, label="HFD by sector"))
    if h is not None and h > 0:
        ax.plot(circle, np.full(circle.size, rho(h)), color=_HFD_COLOR, lw=1.5)
        handles.append(Line2D([], [], color=_HFD_COLOR, lw=1.5, label=f"HFD {_m(h)} (all sectors)"))
    for v, c, lab in ((_fin(tp12_m), _TP12_COLOR, "TP-12 closed form"),
                      (_fin(policy_m), _POLICY_COLOR, "policy (DoD / 14 CFR 420)")):
        if v is not None and v > 0:
            ax.plot(circle, np.full(circle.size, rho(v)), color=c, lw=1.4, ls="--")
            handles.append(Line2D([], [], color=c, lw=1.4, ls="--", label=f"{lab} {_m(v)}"))
    ax.set_rlim(float(rho(r_lo)), float(rho(r_hi)))
    if log:
        lo, hi = math.floor(math.log10(r_lo)), math.ceil(math.log10(r_hi))
        ticks = [m * 10.0**e for e in range(lo, hi + 1) for m in ((1, 2, 5) if hi - lo <= 3 else (1,))]
        ticks = [t for t in ticks if r_lo <= t <= r_hi]
        ax.yaxis.set_major_locator(FixedLocator([math.log10(t) for t in ticks]))
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _p: _metres(10.0**v)))
    else:
        ax.yaxis.set_major_formatter(FuncFormatter(_metres))
    ax.set_rlabel_position(67.5)
    ax.tick_params(axis="y", labelsize=7)
    ax.set_xticks(np.radians(np.arange(0, 360, 45)))
    ax.set_xticklabels(["E 0°", "45°", "N 90°", "135°", "W 180°", "225°", "S 270°", "315°"])
    if handles:
        ax.legend(handles=handles, loc="lower left", bbox_to_anchor=(-0.55, -0.08), fontsize=7,
                  framealpha=0.9)
    ax.set_title(title or f"hazardous in-flight density; range (m) on a {radius} scale, azimuth (deg) "
                          "counter-clockwise from east", fontsize=10)
    return _save(fig, path, style)


# ----------------------------------------------------------------------------- 2: density vs range


def plot_density_range(path, range_m, pooled_m2, *, criterion_m2: float, by_sector_m2=None,
                       azimuth_deg=None, pooled_ci95=None, tp12_range_m=None, tp12_density_m2=None,
                       hfd_m=None, tp12_m=None, title: str = "",
                       style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Hazardous in-flight density against range.

    Parameters
    ----------
    range_m : (nr,) float, m, ring centres
    pooled_m2 : (nr,) float, m^-2, all sectors pooled
    criterion_m2 : float, m^-2 (horizontal line)
    by_sector_m2 : (nr, ns) float, m^-2, optional (thin lines, coloured by ``azimuth_deg``)
    pooled_ci95 : (nr, 2) float, m^-2, optional 95 % interval of the pooled curve (band)
    tp12_range_m, tp12_density_m2 : (k,) TP-12's closed-form curve, optional
    hfd_m, tp12_m : the distances, m, marked as vertical lines (optional)
    """
    r = _arr(range_m)
    p = _arr(pooled_m2)
    if p.shape != r.shape:
        raise ValueError(f"pooled_m2 must have shape {r.shape}, got {p.shape}")

    def pos(x):
        x = np.asarray(x, dtype=float)
        return np.where(np.isfinite(x) & (x > 0), x, np.nan)

    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    allv = [p]
    if by_sector_m2 is not None:
        s = np.asarray(by_sector_m2, dtype=float)
        if s.ndim != 2 or s.shape[0] != r.size:
            raise ValueError(f"by_sector_m2 must have shape ({r.size}, ns), got {s.shape}")
        az = _arr(azimuth_deg) if azimuth_deg is not None else np.linspace(0, 360, s.shape[1], endpoint=False)
        tw = colormaps["hsv"]
        for k in range(s.shape[1]):
            ax.plot(r, pos(s[:, k]), lw=0.7, alpha=0.6, color=tw((az[k] % 360) / 360))
        ax.plot([], [], lw=0.7, color=tw(0.3), label=f"{s.shape[1]} sectors (colour: azimuth)")
        allv.append(s.ravel())
    if pooled_ci95 is not None:
        ci = np.asarray(pooled_ci95, dtype=float)
        if ci.shape == (r.size, 2) and np.isfinite(ci).any():
            lo = np.where(np.isfinite(ci[:, 0]) & (ci[:, 0] > 0), ci[:, 0], np.nan)
            ax.fill_between(r, lo, pos(ci[:, 1]), color="0.6", alpha=0.45, lw=0,
                            label="95 % bootstrap interval (pooled)")
    ax.plot(r, pos(p), color="k", lw=2.0, label="all sectors pooled")
    if tp12_range_m is not None and tp12_density_m2 is not None:
        tr, tq = _arr(tp12_range_m), _arr(tp12_density_m2)
        if tr.size and tr.shape == tq.shape:
            ax.plot(tr, pos(tq), color=_TP12_COLOR, lw=1.4, ls="--", label="TP-12 closed form")
            allv.append(tq)
    ax.axhline(criterion_m2, color="tab:blue", lw=1.2, ls=":",
               label=f"criterion 1/{1 / criterion_m2:.5g} m^2 = {criterion_m2:.4g} m^-2")
    for v, c, lab in ((_fin(hfd_m), _HFD_COLOR, "HFD"), (_fin(tp12_m), _TP12_COLOR, "TP-12 HFD")):
        if v is not None and v > 0:
            ax.axvline(v, color=c, lw=0.9, ls="-." if c == _HFD_COLOR else "--", alpha=0.8,
                       label=f"{lab} {_m(v)}")
    ax.set_xscale("log")
    vals = np.concatenate([np.ravel(a) for a in allv] + [[criterion_m2]])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    ax.set_yscale("log")
    if vals.size:
        ax.set_ylim(max(vals.min() / 2, vals.max() * 1e-12), vals.max() * 2)
    if r.size and np.all(r > 0):
        ax.set_xlim(r.min() / 1.1, r.max() * 1.1)
        _log_ticks(ax.xaxis, math.log10(r.min()), math.log10(r.max()))
    ax.set_xlabel("range from the item (m, log scale)")
    ax.set_ylabel("hazardous in-flight density (m^-2, log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="lower left", framealpha=0.9)
    ax.set_title(title or "hazardous fragments crossing the range spheres (in-flight band)")
    return _save(fig, path, style)


# ----------------------------------------------------------------------------- 3: energy vs range


def plot_energy_range(path, range_m, cross_energy_j, impact_range_m=None, impact_energy_j=None, *,
                      criterion_j: float, title: str = "", style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Kinetic energy against range: at each sphere crossed (a line per member) and at impact.

    Parameters
    ----------
    range_m : (nr,) float, m, the sphere radii
    cross_energy_j : (k, nr) float, J, NaN where a sphere was not crossed (a sample of members)
    impact_range_m, impact_energy_j : (m,) float, m and J, the landings (NaN ones are skipped)
    criterion_j : float, J, the hazardous energy (horizontal line)
    """
    r = _arr(range_m)
    e = np.asarray(cross_energy_j, dtype=float)
    if e.ndim != 2 or e.shape[1] != r.size:
        raise ValueError(f"cross_energy_j must have shape (k, {r.size}), got {e.shape}")
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    e = np.where(e > 0, e, np.nan)
    for row in e:
        ax.plot(r, row, lw=0.6, color=style.member_color, alpha=style.member_alpha)
    vals = [e[np.isfinite(e)]]
    ax.plot([], [], lw=0.8, color=style.member_color, label=f"crossings ({e.shape[0]} members)")
    if impact_range_m is not None and impact_energy_j is not None:
        ir, ie = _arr(impact_range_m), _arr(impact_energy_j)
        ok = np.isfinite(ir) & np.isfinite(ie) & (ir > 0) & (ie > 0)
        if ok.any():
            ax.plot(ir[ok], ie[ok], ".", ms=3, color="tab:orange", alpha=0.7,
                    label=f"impacts ({int(ok.sum())})")
            vals.append(ie[ok])
    ax.axhline(criterion_j, color="tab:red", lw=1.3, ls="--", label=f"hazardous energy {criterion_j:.2f} J")
    ax.set_xscale("log")
    ax.set_yscale("log")
    allv = np.concatenate(vals + [np.array([criterion_j])])
    allv = allv[np.isfinite(allv) & (allv > 0)]
    if allv.size:  # at most 6 decades below the criterion: lighter energies are not the question
        ax.set_ylim(max(allv.min() / 2, criterion_j * 1e-6), allv.max() * 2)
    ax.set_xlabel("range from the item (m, log scale)")
    ax.set_ylabel("kinetic energy (J, log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower left", framealpha=0.9)
    ax.set_title(title or "kinetic energy of the fragments against range")
    return _save(fig, path, style)


# ----------------------------------------------------------------------------- 4: masses vs Mott


def plot_mass_distribution(path, mass_kg, weight, *, mott_mu_kg=None, mott_beta: float = 0.5,
                           n_fragments=None, title: str = "", style: FigureStyle = STYLE) -> Path | BinaryIO:
    """The sampled mass distribution (weighted N(>m): real fragments heavier than m) against
    Mott's ``N(>m) = N0 exp(-(m / mu)^beta)``.

    Parameters
    ----------
    mass_kg : (n,) float, kg, the members' masses
    weight : (n,) float, real fragments each member stands for
    mott_mu_kg : Mott's mu, kg (None: no Mott curve, e.g. an isotropic source of one mass)
    mott_beta : Mott's exponent (1/2 for Mott's distribution)
    n_fragments : N0, the source's fragment count (default: the weights' sum)
    """
    m = _arr(mass_kg)
    w = _arr(weight)
    if m.shape != w.shape:
        raise ValueError(f"mass_kg and weight must have the same shape, got {m.shape} and {w.shape}")
    ok = np.isfinite(m) & np.isfinite(w) & (m > 0)
    m, w = m[ok], w[ok]
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    n0 = _fin(n_fragments) or (float(w.sum()) if w.size else None)
    if m.size:
        order = np.argsort(m)[::-1]
        ms, cum = m[order], np.cumsum(w[order])
        ax.step(1e3 * ms, cum, where="post", color=style.member_color, lw=1.6,
                label=f"members ({m.size}, weighted)")
    mu = _fin(mott_mu_kg)
    if mu is not None and mu > 0 and n0:
        lo = m.min() if m.size else mu * 1e-3
        hi = m.max() if m.size else mu * 50
        grid = np.logspace(math.log10(lo) - 0.3, math.log10(hi) + 0.1, 200)
        ax.plot(1e3 * grid, n0 * np.exp(-((grid / mu) ** mott_beta)), color="k", lw=1.2, ls="--",
                label=f"Mott: N0 = {n0:,.0f}, mu = {1e3 * mu:.3g} g, beta = {mott_beta:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if n0:
        ax.set_ylim(max(0.5, (w.min() if w.size else 1.0) / 2), n0 * 2)
    ax.set_xlabel("fragment mass m (g, log scale)")
    ax.set_ylabel("N(>m): fragments heavier than m (log scale)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower left", framealpha=0.9)
    ax.set_title(title or "fragment masses: the sample against Mott's distribution")
    return _save(fig, path, style)


# ----------------------------------------------------------------------------- from a result


def pooled_density_interval(members, grid, energy_j: float, *, resamples: int = 200, seed: int = 0,
                            confidence: float = 0.95) -> np.ndarray:
    """95 % percentile-bootstrap interval of the pooled hazardous in-flight density at each ring.

    The density at ring k: the weights of the members whose first outward crossing of sphere
    ``k`` has energy >= ``energy_j`` and elevation inside ``grid.inflight_band_deg``, over the
    band's area summed over the sectors (``grid.sphere_area_m2[k].sum()``). Members are
    resampled with replacement, their weights kept.

    Returns
    -------
    (nr, 2) float, m^-2 (NaN with ``resamples`` 0 or no members)
    """
    nr = len(members.range_m)
    out = np.full((nr, 2), np.nan)
    n = members.n
    if resamples <= 0 or n == 0:
        return out
    lo_b, hi_b = (float(x) for x in grid.inflight_band_deg)
    e = np.asarray(members.cross_energy_j, dtype=float)
    el = np.asarray(members.cross_elevation_deg, dtype=float)
    haz = np.isfinite(e) & (e >= energy_j) & (el >= lo_b) & (el <= hi_b)
    H = haz * np.asarray(members.weight, dtype=float)[:, None]
    rows = haz.any(axis=1)
    area = np.asarray(grid.sphere_area_m2, dtype=float).sum(axis=1)
    if not rows.any():
        out[:] = 0.0
        return out
    Hs = H[rows]
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x48464400,)))
    sums = np.empty((resamples, nr))
    for b in range(resamples):
        counts = np.bincount(rng.integers(0, n, n), minlength=n)[rows]
        sums[b] = counts @ Hs
    q = (1 - confidence) / 2
    out[:, 0], out[:, 1] = np.quantile(sums, [q, 1 - q], axis=0) / area
    return out


def _tp12_curve(result, r: np.ndarray):
    """TP-12's density curve from the inputs of ``result.tp12`` (None if it cannot be drawn)."""
    import inspect

    from fragmodel.hazard.baselines import tp12_hazardous_density_m2

    inputs = dict((result.tp12 or {}).get("inputs") or {})
    params = inspect.signature(tp12_hazardous_density_m2).parameters
    kw = {k: v for k, v in inputs.items() if k in params and k not in ("range_m", "criteria")}
    if "criteria" in params:
        kw["criteria"] = result.criteria
    try:
        return np.asarray(tp12_hazardous_density_m2(r, **kw), dtype=float)
    except (TypeError, ValueError, KeyError):
        return None


def hazard_figures(result, out_dir, *, style: FigureStyle = STYLE,
                   energy_sample: int = 150) -> dict[str, Path]:
    """Every figure of a hazard study into ``out_dir``; returns ``{name: path}`` (names and file
    names: :data:`FIGURE_FILES`)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    g, a, mb, crit = result.grid, result.analysis, result.members, result.criteria
    ad = a.to_dict()
    hfd = ad.get("hfd_m") or {}
    tp12_m = (result.tp12 or {}).get("hfd_m")
    policy_m = (result.policy or {}).get("hfd_m")
    r = np.asarray(g.centres_m, dtype=float)
    q = map_array(a, "hazardous_inflight_density_m2")
    figs = {name: out / file for name, file in FIGURE_FILES.items()}
    plot_hazard_map(
        figs["hazard_map"], g.edges_m, g.azimuth_edges_deg, q, criterion_m2=crit.density_m2,
        hfd_m=hfd.get("value"), hfd_by_sector_m=hfd.get("by_sector"), tp12_m=tp12_m, policy_m=policy_m,
        title=f"Hazardous in-flight density ({mb.n} members); range (m) on a log scale,\n"
              "azimuth (deg) counter-clockwise from east", style=style)
    pooled = getattr(a, "hazardous_inflight_pooled_m2", None)
    if pooled is None:  # pooled over the sectors: crossings over the band's whole area
        area = np.asarray(g.sphere_area_m2, dtype=float)
        pooled = np.nansum(q * area, axis=1) / area.sum(axis=1)
    bs = int(getattr(getattr(result.config, "output", None), "bootstrap", 200) or 0)
    ci = pooled_density_interval(mb, g, crit.energy_j, resamples=bs, seed=int(result.seed or 0))
    tr = np.geomspace(r.min(), r.max(), 200) if r.size and r.min() > 0 else r
    plot_density_range(
        figs["density_range"], r, pooled, criterion_m2=crit.density_m2, by_sector_m2=q,
        azimuth_deg=g.azimuth_deg, pooled_ci95=ci if bs else None, tp12_range_m=tr,
        tp12_density_m2=_tp12_curve(result, tr), hfd_m=hfd.get("value"), tp12_m=tp12_m, style=style)
    e = np.asarray(mb.cross_energy_j, dtype=float)
    crossed = np.flatnonzero(np.isfinite(e).any(axis=1))
    rng = np.random.default_rng(0)
    pick = np.sort(rng.choice(crossed, size=min(energy_sample, crossed.size), replace=False))
    plot_energy_range(
        figs["energy_range"], mb.range_m, e[pick], mb.impact_range_m, mb.impact_energy_j,
        criterion_j=crit.energy_j, style=style)
    mott = (result.source or {}).get("mott") or {}
    plot_mass_distribution(
        figs["mass_distribution"], mb.mass_kg, mb.weight, mott_mu_kg=mott.get("mu_kg"),
        mott_beta=mott.get("beta") or 0.5, n_fragments=(result.source or {}).get("n_fragments"), style=style)
    return figs
