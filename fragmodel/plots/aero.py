"""Figures of coefficient tables: six coefficient maps over (alpha, beta_E), as the report's
Figures 4-2 (cube, wind axes) and 5-1 (fragment)."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from fragmodel.aero.derived import wind_axis_coefficients

__all__ = ["plot_coefficient_maps"]


def plot_coefficient_maps(table, mach_index: int = 0, axes: str = "wind", path=None):
    """Six filled contour maps of the coefficients over alpha (x) and beta_E (y), degrees.

    Parameters
    ----------
    table : CoefficientTable
    mach_index : int
    axes : "wind" (C_D = -C_x,w, side forces C_y,w, C_z,w and wind-axis moments, Figure 4-2)
        or "body" (Cx..Cn as stored, Figure 5-1)
    path : str, os.PathLike, a binary file-like object (e.g. ``io.BytesIO``) or None: write a
        PNG there

    Returns
    -------
    matplotlib.figure.Figure
    """
    if axes not in ("wind", "body"):
        raise ValueError(f"axes must be 'wind' or 'body', got {axes!r}")
    if not 0 <= mach_index < table.mach.size:
        raise ValueError(f"mach_index {mach_index} outside the table's {table.mach.size} Mach values")
    if axes == "wind":
        c = wind_axis_coefficients(table, mach_index)
        c = c.copy()
        c[..., 0] *= -1.0
        names = ["$C_D = -C_{x,w}$", "$C_{y,w}$", "$C_{z,w}$", "$C_{l,w}$", "$C_{m,w}$", "$C_{n,w}$"]
    else:
        c = table.coefficients[mach_index]
        names = ["$C_x$", "$C_y$", "$C_z$", "$C_l$", "$C_m$", "$C_n$"]
    a = np.append(table.alpha_deg, 180.0)  # close the periodic seam for the picture
    c = np.concatenate([c, c[:1]], axis=0)
    fig = Figure(figsize=(14, 7.5), layout="constrained")  # object API: no pyplot figure registry
    FigureCanvasAgg(fig)
    axs = fig.subplots(2, 3, sharex=True, sharey=True)
    for k, ax in enumerate(axs.ravel()):
        cs = ax.contourf(a, table.beta_deg, c[..., k].T, levels=24, cmap="viridis")
        fig.colorbar(cs, ax=ax)
        ax.set_title(names[k])
        if k >= 3:
            ax.set_xlabel("alpha (deg)")
        if k % 3 == 0:
            ax.set_ylabel("beta_E (deg)")
    name = table.fragment.get("name", "")
    fig.suptitle(f"{name} {axes} axes, Mach {table.mach[mach_index]:g}, method {table.method}, "
                 f"A_r = {table.reference_area_m2:.4g} m^2, L_r = {table.reference_length_m:.4g} m")
    if path is not None:
        fig.savefig(path, dpi=110, format="png")
    return fig
