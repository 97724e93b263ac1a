"""Figures of the ensemble study (report section 5), drawn from plain arrays.

Every function takes arrays in SI units (converted to the report's display units here), writes
one PNG of a fixed pixel size (:class:`FigureStyle`) to ``path`` and returns it. ``path`` is a
file name (str or ``os.PathLike``; its directory is created, a :class:`~pathlib.Path` is returned)
or a binary file-like object with ``write`` (e.g. ``io.BytesIO``; written at its position and
returned as given), so a service can draw a figure in memory. Matplotlib is used
through its object API on an Agg canvas (no global backend switch, no display needed).

Figures: 5-2 trajectories (3D and yz view), 5-3 velocity vs distance with the 1DOF curves,
5-4 distance histogram, 5-5 lateral drift box plots, 5-6 final angular speed histogram,
5-7 body-frame angular velocity trajectories with the principal axes, 5-9/5-10 spin-sweep
box plots, 5-11 to 5-13 size-sweep box plots, and a convergence figure (bootstrap intervals).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO, Literal

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter

__all__ = [
    "FigureStyle",
    "STYLE",
    "plot_trajectories",
    "plot_velocity_distance",
    "plot_distance_histogram",
    "plot_drift_boxplots",
    "plot_angular_speed_histogram",
    "plot_omega_body",
    "plot_sweep_boxplots",
    "plot_size_speed",
    "plot_convergence",
]

RAD_S_TO_DEG_S = 180.0 / np.pi


@dataclass(frozen=True)
class FigureStyle:
    """Pixel sizes and look of the study figures.

    Attributes
    ----------
    dpi : int
    single_in : (w, h) inches of a one-panel figure (800 x 500 px at 100 dpi)
    double_in : (w, h) inches of a two-panel figure (1300 x 550 px at 100 dpi)
    member_color, member_alpha : the per-member curves
    median_color, mean_color : box-plot median line and mean marker (named in every legend)
    axes_percentile : Figure 5-7 scales its axes (and the principal-axis lines) to this
        percentile of |omega| over all points, so one outlier does not shrink the rest to a dot
    auto_log_median_ratio : box plots with ``logy=None`` use a log axis when all values are
        positive and the largest group median is more than this factor above the smallest (on a
        linear axis the small groups would be squashed flat, e.g. angular speed against size)
    """

    dpi: int = 100
    single_in: tuple[float, float] = (8.0, 5.0)
    double_in: tuple[float, float] = (13.0, 5.5)
    member_color: str = "tab:blue"
    member_alpha: float = 0.35
    median_color: str = "tab:orange"
    mean_color: str = "tab:red"
    axes_percentile: float = 98.0
    auto_log_median_ratio: float = 5.0

    def pixels(self, double: bool = False) -> tuple[int, int]:
        """(width, height) in pixels of a figure."""
        w, h = self.double_in if double else self.single_in
        return int(round(w * self.dpi)), int(round(h * self.dpi))


STYLE = FigureStyle()


def _figure(double: bool = False, style: FigureStyle = STYLE,
            layout: Literal["constrained"] | None = "constrained") -> Figure:
    """A figure of the style's fixed size; ``layout="constrained"`` keeps two-line tick labels and
    axis labels inside it (3D axes use ``None``: constrained layout does not handle them)."""
    fig = Figure(figsize=style.double_in if double else style.single_in, dpi=style.dpi, layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path, style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Write the PNG to a file name (-> Path) or a binary file-like object (-> the object)."""
    if hasattr(path, "write"):
        fig.savefig(path, dpi=style.dpi, format="png")
        return path
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=style.dpi, format="png")  # fixed size: no bbox_inches="tight"
    return path


def _finite(x) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    return a[np.isfinite(a)]


def _histories_check(histories, name: str) -> list[np.ndarray]:
    out = []
    for k, h in enumerate(histories):
        a = np.asarray(h, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3:
            raise ValueError(f"{name}[{k}] must have shape (T, 3), got {a.shape}")
        out.append(a)
    return out


def plot_trajectories(path, positions_m, title: str = "", style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Figure 5-2: 3D trajectories (left) and the yz-plane view looking along -x (right).

    Parameters
    ----------
    path : output PNG: a file name, or a binary file-like object (see the module docstring)
    positions_m : sequence of (T_i, 3) float, inertial positions of each member, m
    """
    pos = _histories_check(positions_m, "positions_m")
    fig = _figure(double=True, style=style, layout=None)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for p in pos:
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], lw=0.7, color=style.member_color, alpha=0.6)
        ax2.plot(p[:, 1], p[:, 2], lw=0.7, color=style.member_color, alpha=0.6)
        ax2.plot(p[-1:, 1], p[-1:, 2], "o", ms=2.5, color="k")
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_title("trajectories (axes not to scale)")
    ax2.set_xlabel("y (m)")
    ax2.set_ylabel("z (m)")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.axhline(0, color="0.7", lw=0.5)
    ax2.axvline(0, color="0.7", lw=0.5)
    ax2.set_title("yz-plane view (looking in -x)")
    if title:
        fig.suptitle(title)
    return _save(fig, path, style)


def plot_velocity_distance(path, distances_m, speeds_m_s, one_dof: dict | None = None,
                           title: str = "", style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Figure 5-3: horizontal velocity vs downrange distance for every member, with 1DOF curves.

    Parameters
    ----------
    distances_m : sequence of (T_i,) float, downrange distance x of each member, m
    speeds_m_s : sequence of (T_i,) float, horizontal velocity of each member, m/s
    one_dof : dict label -> (x (m,) m, v (m,) m/s), e.g. mean/min/max drag curves
    """
    if len(distances_m) != len(speeds_m_s):
        raise ValueError("distances_m and speeds_m_s must have one entry per member")
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    for x, v in zip(distances_m, speeds_m_s, strict=True):
        x, v = np.asarray(x, float), np.asarray(v, float)
        if x.shape != v.shape:
            raise ValueError(f"distance and speed histories differ in shape: {x.shape} vs {v.shape}")
        ax.plot(x, v / 1000.0, lw=0.7, color=style.member_color, alpha=style.member_alpha)
    xmax = max((float(np.nanmax(x)) for x in distances_m if len(x)), default=1.0)
    styles = {"mean": ("k", "-", 2.2), "min": ("k", "--", 1.4), "max": ("k", ":", 1.6)}
    for label, (x, v) in (one_dof or {}).items():
        c, ls, lw = styles.get(label.split()[0], ("k", "-.", 1.2))
        x, v = np.asarray(x, float), np.asarray(v, float)
        keep = x <= 1.15 * xmax
        ax.plot(x[keep], v[keep] / 1000.0, color=c, ls=ls, lw=lw, label=f"1DOF, {label}")
    ax.set_xlim(0, 1.15 * xmax)
    ax.set_xlabel("downrange distance x (m)")
    ax.set_ylabel("horizontal velocity (km/s)")
    ax.grid(alpha=0.3)
    if one_dof:
        ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "velocity vs distance")
    return _save(fig, path, style)


def _sci(v, _pos=None) -> str:
    """Tick label 2e4 / 1e5 / 5e5 (compact; no offset text)."""
    if v <= 0 or not np.isfinite(v):
        return ""
    e = int(np.floor(np.log10(v) + 1e-9))
    m = v / 10.0**e
    if abs(e) <= 2:
        return f"{v:g}"
    return f"{m:.0f}e{e}" if abs(m - round(m)) < 1e-6 else f"{m:.1f}e{e}"


def _log_ticks(axis, lo: float, hi: float) -> None:
    """Labelled log ticks: 1, 2, 5 per decade when the data span 2.5 decades or less, else
    decades only (labels would crowd); ``lo``, ``hi`` are log10 of the data range."""
    subs = (1.0, 2.0, 5.0) if hi - lo <= 2.5 else (1.0,)
    axis.set_major_locator(LogLocator(base=10.0, subs=subs))
    axis.set_major_formatter(FuncFormatter(_sci))
    axis.set_minor_locator(LogLocator(base=10.0, subs=tuple(float(k) for k in range(2, 10))))
    axis.set_minor_formatter(NullFormatter())


def _hist(ax, x, bins, log: bool, color: str) -> None:
    x = _finite(x)
    if log:
        x = x[x > 0]
        if x.size:
            lo, hi = np.log10(x.min()), np.log10(x.max())
            edges = np.logspace(lo, hi if hi > lo else lo + 0.1, int(bins) + 1)
            ax.hist(x, bins=edges, color=color, edgecolor="k", lw=0.5)
            ax.set_xscale("log")
            _log_ticks(ax.xaxis, lo, hi)
    elif x.size:
        ax.hist(x, bins=bins, color=color, edgecolor="k", lw=0.5)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))


def plot_distance_histogram(path, distances_m, quantiles: dict | None = None, bins: int = 15,
                            title: str = "", style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Figure 5-4: histogram of the distance to the stop condition.

    Parameters
    ----------
    distances_m : (n,) float, m
    quantiles : quantile block (m) whose median and p05/p95 are marked
    """
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    _hist(ax, distances_m, bins, False, style.member_color)
    if quantiles:
        for k, ls in (("p05", ":"), ("median", "-"), ("p95", ":")):
            v = quantiles.get(k)
            if v is not None and np.isfinite(v):
                ax.axvline(v, color="k", ls=ls, lw=1.2, label=f"{k} {v:.1f} m")
        sk = quantiles.get("skewness")
        if sk is not None:
            ax.plot([], [], " ", label=f"skewness {sk:+.2f}")
        ax.legend(fontsize=8)
    ax.set_xlabel("distance to stop (m)")
    ax.set_ylabel("members")
    ax.set_title(title or "distance travelled")
    return _save(fig, path, style)


def plot_angular_speed_histogram(path, angular_speed_rad_s, bins: int = 15, title: str = "",
                                 style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Figure 5-6: histogram of the final angular speed, shown in deg/s (log-spaced bins).

    Parameters
    ----------
    angular_speed_rad_s : (n,) float, rad/s
    """
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    w = _finite(np.asarray(angular_speed_rad_s, float) * RAD_S_TO_DEG_S)
    _hist(ax, w, bins, True, style.member_color)
    w = w[w > 0]
    if w.size:
        # numpy's default quantiles, the definition of fragmodel.ensemble.stats
        for k, q, ls in (("p05", 0.05, ":"), ("median", 0.5, "-"), ("p95", 0.95, ":")):
            v = float(np.quantile(w, q))
            ax.axvline(v, color="k", ls=ls, lw=1.2, label=f"{k} {_sci(v)} deg/s")
        ax.legend(fontsize=8)
    ax.set_xlabel("final angular speed (deg/s, log scale)")
    ax.set_ylabel("members")
    ax.set_title(title or "final angular speed")
    return _save(fig, path, style)


def _boxplot(ax, groups, positions, widths, logy: bool = False, style: FigureStyle = STYLE) -> list[int]:
    """Box plots (box: quartiles, whiskers: furthest points within 1.5 IQR, circles: beyond,
    line: median, triangle: mean); returns the member count of each group (finite values)."""
    data = [_finite(g) for g in groups]
    if logy:
        data = [g[g > 0] for g in data]
    keep = [k for k, g in enumerate(data) if g.size]
    if keep:
        ax.boxplot([data[k] for k in keep], positions=[positions[k] for k in keep],
                   widths=[widths[k] if np.ndim(widths) else widths for k in keep],
                   showmeans=True, manage_ticks=False,
                   medianprops={"color": style.median_color, "lw": 2.0},
                   meanprops={"marker": "^", "markerfacecolor": style.mean_color,
                              "markeredgecolor": style.mean_color, "markersize": 6})
    if logy:
        ax.set_yscale("log")
        allv = np.concatenate([data[k] for k in keep]) if keep else np.array([])
        if allv.size:
            _log_ticks(ax.yaxis, np.log10(allv.min()), np.log10(allv.max()))
    return [int(g.size) for g in data]


def _box_legend(ax, extra=(), loc: str = "best", style: FigureStyle = STYLE) -> None:
    """Legend that says what a box plot's marks are, plus ``extra`` (handle, label) pairs."""
    handles = [
        Line2D([], [], color=style.median_color, lw=2.0, label="median"),
        Line2D([], [], ls="none", marker="^", color=style.mean_color, label="mean"),
        Line2D([], [], ls="none", marker="s", mfc="none", mec="k", ms=9,
               label="box: p25-p75, whiskers: 1.5 IQR"),
        Line2D([], [], ls="none", marker="o", mfc="none", mec="k", label="beyond the whiskers"),
    ]
    for h, lab in extra:
        h.set_label(lab)
        handles.append(h)
    ax.legend(handles=handles, fontsize=8, loc=loc, framealpha=0.9)


def _tick_labels_with_n(labels, counts) -> list[str]:
    return [f"{lab}\nn={c}" for lab, c in zip(labels, counts, strict=True)]


def plot_drift_boxplots(path, station_drift_m, stations_m, title: str = "",
                        style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Figure 5-5: box plots of the lateral drift at the downrange stations.

    Parameters
    ----------
    station_drift_m : (n, k) float, m (NaN where a member stopped before the station)
    stations_m : (k,) float, m
    """
    d = np.asarray(station_drift_m, float)
    x = np.asarray(stations_m, float).reshape(-1)
    if d.ndim != 2 or d.shape[1] != x.size:
        raise ValueError(f"station_drift_m must have shape (n, {x.size}), got {d.shape}")
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    w = 0.5 * (np.min(np.diff(x)) if x.size > 1 else max(x[0], 1.0))
    counts = _boxplot(ax, [d[:, j] for j in range(x.size)], list(x), w, style=style)
    xs = np.array([0.0, x.max() + w])
    extra = []
    for pct, ls in ((1.0, "--"), (3.0, ":")):
        (h,) = ax.plot(xs, xs * pct / 100.0, color="0.45", ls=ls, lw=1.0)
        extra.append((h, f"drift = {pct:g} % of x"))
    ax.set_xticks(x)
    ax.set_xticklabels(_tick_labels_with_n([f"{v:g}" for v in x], counts))
    ax.set_xlim(0, x.max() + w)
    ax.set_ylim(bottom=0)
    ax.set_xlabel("downrange distance x (m); n = members that reached the station")
    ax.set_ylabel("lateral drift sqrt(y^2+z^2) (m)")
    ax.grid(alpha=0.3, axis="y")
    _box_legend(ax, extra, loc="upper left", style=style)
    ax.set_title(title or "lateral drift")
    return _save(fig, path, style)


def plot_omega_body(path, omega_histories_rad_s, principal_axes, labels=None, title: str = "",
                    style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Figure 5-7: body-axis angular velocity trajectories (p, q, r) with the principal axes.

    Parameters
    ----------
    omega_histories_rad_s : sequence of (T_i, 3) float, body-axis omega of each member, rad/s
    principal_axes : (3, 3) float, row k = unit principal axis k (descending moments)
    labels : sequence of "max" | "min" | "other" per member (colours the curves), or None
    """
    om = _histories_check(omega_histories_rad_s, "omega_histories_rad_s")
    e = np.asarray(principal_axes, float)
    if e.shape != (3, 3):
        raise ValueError(f"principal_axes must have shape (3, 3), got {e.shape}")
    if labels is not None and len(labels) != len(om):
        raise ValueError(f"labels must have one entry per member ({len(om)}), got {len(labels)}")
    fig = _figure(style=style, layout=None)
    _omega_axes(fig, om, e, labels, title, style)
    return _save(fig, path, style)


def _omega_axes(fig, om, e, labels, title: str, style: FigureStyle):
    """Draw Figure 5-7 on ``fig`` (checked inputs: ``om`` list of (T, 3) rad/s, ``e`` (3, 3));
    returns the 3D axes."""
    colors = {"max": "tab:orange", "min": "tab:blue", "other": "tab:gray"}
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    norms = []
    for k, w in enumerate(om):
        w = w * RAD_S_TO_DEG_S / 1e3
        lab = labels[k] if labels is not None else None
        # spin-precession members drawn last (on top of the grey ones)
        color = style.member_color if lab is None else colors.get(lab, style.member_color)
        ax.plot(w[:, 0], w[:, 1], w[:, 2], lw=0.6, alpha=0.8, color=color,
                zorder=1 if lab == "other" else 2)
        if w.size:
            norms.append(np.linalg.norm(w, axis=1))
    allv = _finite(np.concatenate(norms)) if norms else np.array([])
    rmax = float(np.percentile(allv, style.axes_percentile)) if allv.size else 1.0
    rmax = rmax or 1.0
    for k, name in enumerate(("I1 (max)", "I2 (mid)", "I3 (min)")):
        a = e[k] * rmax * 1.15
        ax.plot([-a[0], a[0]], [-a[1], a[1]], [-a[2], a[2]], color="k", lw=1.8, zorder=3)
        ax.text(*(a * 1.08), name, fontsize=8, ha="center", va="center", zorder=4,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
    lim = 1.25 * rmax
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    ax.set_box_aspect((1, 1, 1))
    if labels is not None:
        for lab, c in colors.items():
            cnt = sum(1 for x in labels if x == lab)
            name = "spin-precession about max axis" if lab == "max" else (
                "spin-precession about min axis" if lab == "min" else "neither")
            ax.plot([], [], color=c, label=f"{name} ({cnt} of {len(labels)})")
        ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(-0.25, 1.0))
    ax.set_xlabel("p (1000 deg/s)")
    ax.set_ylabel("q (1000 deg/s)")
    ax.set_zlabel("r (1000 deg/s)")
    ax.set_title(title or "angular velocity in body axes")
    return ax


def _auto_log(groups, style: FigureStyle = STYLE) -> bool:
    """Log axis for box plots whose group medians differ by more than
    ``style.auto_log_median_ratio`` (all values positive); see :class:`FigureStyle`."""
    data = [_finite(g) for g in groups]
    data = [g for g in data if g.size]
    if not data or any(np.any(g <= 0) for g in data):
        return False
    med = [float(np.median(g)) for g in data]
    return max(med) > style.auto_log_median_ratio * min(med)


def plot_sweep_boxplots(path, groups, tick_labels, xlabel: str, ylabel: str, title: str = "",
                        logy: bool | None = None, reference=None,
                        style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Box plots of one quantity per case (Figures 5-9, 5-10, 5-12, 5-13).

    Parameters
    ----------
    groups : sequence of (n_i,) float, already in the display unit named by ``ylabel``
    tick_labels : sequence of str, one per group
    logy : True (log axis), False (linear) or None (automatic, see :func:`_auto_log`)
    reference : optional (k,) float, a value per group drawn as a marker (e.g. the initial
        angular speed, to show where the final rate follows it)
    """
    if len(groups) != len(tick_labels):
        raise ValueError("groups and tick_labels must have the same length")
    if logy is None:
        logy = _auto_log(groups, style)
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    pos = list(range(1, len(groups) + 1))
    counts = _boxplot(ax, groups, pos, 0.5, logy=logy, style=style)
    extra = []
    if reference is not None:
        ref = np.asarray(reference, float)
        ok = np.isfinite(ref) & ((ref > 0) if logy else np.ones_like(ref, bool))
        (h,) = ax.plot(np.array(pos)[ok], ref[ok], "D", mfc="none", mec="tab:green", mew=1.5, ms=8)
        extra.append((h, "initial value"))
    if logy:  # ticks for the whole axis range, the reference markers included
        lo, hi = np.log10(ax.get_ylim())
        _log_ticks(ax.yaxis, lo, hi)
    _box_legend(ax, extra, style=style)
    ax.set_xticks(pos)
    ax.set_xticklabels(_tick_labels_with_n(list(tick_labels), counts))
    ax.set_xlim(0.4, len(groups) + 0.6)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel + (", log scale" if logy else ""))
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(title)
    return _save(fig, path, style)


def plot_size_speed(path, lengths_m, speeds_m_s, one_dof_curve=None, title: str = "",
                    style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Figure 5-11: box plots of the speed at the stop distance per size, with v(L) = v0 exp(-C/L).

    Parameters
    ----------
    lengths_m : (k,) float, characteristic lengths, m
    speeds_m_s : sequence of k (n_i,) float, m/s
    one_dof_curve : (L (m,) m, v (m,) m/s) or None
    """
    L = np.asarray(lengths_m, float).reshape(-1)
    if len(speeds_m_s) != L.size:
        raise ValueError("speeds_m_s needs one group per length")
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    Lcm = L * 100.0
    w = 0.35 * (np.min(np.diff(np.sort(Lcm))) if L.size > 1 else 1.0)
    counts = _boxplot(ax, [np.asarray(s, float) / 1000.0 for s in speeds_m_s], list(Lcm), w, style=style)
    extra = []
    if one_dof_curve is not None:
        lc, vc = (np.asarray(a, float) for a in one_dof_curve)
        (h,) = ax.plot(lc * 100.0, vc / 1000.0, "k-", lw=1.5)
        extra.append((h, "1DOF mean drag, v0 exp(-C/L)"))
    _box_legend(ax, extra, loc="lower right", style=style)
    ax.set_xticks(Lcm)
    ax.set_xticklabels(_tick_labels_with_n([f"{v:g}" for v in Lcm], counts))
    ax.set_xlim(Lcm.min() - 2 * w, Lcm.max() + 2 * w)
    ax.set_xlabel("fragment size L (cm)")
    ax.set_ylabel("speed (km/s)")
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(title or "speed after the stop distance")
    return _save(fig, path, style)


def plot_convergence(path, values, bootstrap_by_n: dict, key_label: str, title: str = "",
                     style: FigureStyle = STYLE) -> Path | BinaryIO:
    """Convergence: quantile estimates with bootstrap intervals against the member count.

    Parameters
    ----------
    values : (n,) float, the full sample (display unit of ``key_label``)
    bootstrap_by_n : dict N -> {"p05"|"median"|"p95": (estimate, low, high)}
    """
    fig = _figure(style=style)
    ax = fig.add_subplot(1, 1, 1)
    ns = sorted(bootstrap_by_n)
    for key, c in (("p05", "tab:blue"), ("median", "k"), ("p95", "tab:red")):
        est = np.array([bootstrap_by_n[n][key][0] for n in ns])
        lo = np.array([bootstrap_by_n[n][key][1] for n in ns])
        hi = np.array([bootstrap_by_n[n][key][2] for n in ns])
        ax.plot(ns, est, "o-", color=c, label=key)
        ax.fill_between(ns, lo, hi, color=c, alpha=0.2)
    ax.set_xlabel("members N (first N of the ensemble)")
    ax.set_ylabel(key_label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "quantiles with 95 % bootstrap intervals")
    return _save(fig, path, style)
