"""PNG images of the web page, drawn server-side with matplotlib's object API (``Figure`` on an
Agg canvas; no pyplot, so no global state and safe in the threadpool).

* :func:`mesh_png`: three views of a fragment surface (isometric, along z, along y);
* :func:`coefficient_maps_png`: six filled contour maps of the body-axis coefficients
  ``Cx, Cy, Cz, Cl, Cm, Cn`` over (alpha, beta_E) at one Mach number (as the report's Figure 5-1);
* :func:`unavailable_png`: a small image saying why a figure cannot be drawn yet, so the page
  shows the reason instead of a broken image.
"""

from __future__ import annotations

import io

import numpy as np


def _figure(w: float, h: float, dpi: int = 100):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


def mesh_png(vertices_m, faces, title: str = "") -> bytes:
    """Three shaded views of a triangle mesh; ``vertices_m`` (n, 3) float in m, ``faces`` (k, 3) int."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v = np.asarray(vertices_m, dtype=float) * 1000.0  # mm on the axes
    f = np.asarray(faces, dtype=int)
    tri = v[f]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    light = np.array([0.4, -0.5, 0.75]) / np.linalg.norm([0.4, -0.5, 0.75])
    shade = 0.35 + 0.65 * np.clip(normals @ light, 0.0, 1.0)
    colors = np.column_stack([0.30 * shade, 0.45 * shade, 0.70 * shade, np.ones_like(shade)])
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    half = 0.55 * float(np.max(v.max(axis=0) - v.min(axis=0)))
    fig = _figure(9.0, 3.3)
    for k, (elev, azim, label) in enumerate(
        ((25, -60, "isometric"), (90, -90, "along z"), (0, -90, "along y"))
    ):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        ax.add_collection3d(
            Poly3DCollection(tri, facecolors=colors, edgecolors=(0, 0, 0, 0.08), linewidths=0.2)
        )
        for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre, strict=True):
            setter(c - half, c + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        if k:
            ax.set_proj_type("ortho")  # the views along an axis are true projections
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("x, mm", fontsize=7)
        ax.set_ylabel("y, mm", fontsize=7)
        ax.set_zlabel("z, mm", fontsize=7)
        ax.tick_params(labelsize=6)
    if title:
        fig.suptitle(title, fontsize=10)
    return _png(fig)


def coefficient_maps_png(alpha_deg, beta_deg, coefficients, columns, mach: float, title: str = "") -> bytes:
    """Six contour maps; ``coefficients`` (n_alpha, n_beta, 6) at one Mach number."""
    a = np.asarray(alpha_deg, dtype=float)
    b = np.asarray(beta_deg, dtype=float)
    c = np.asarray(coefficients, dtype=float)
    fig = _figure(9.0, 5.4)
    for k in range(c.shape[-1]):
        ax = fig.add_subplot(2, 3, k + 1)
        levels = 14
        cs = ax.contourf(a, b, c[:, :, k].T, levels=levels, cmap="viridis")
        fig.colorbar(cs, ax=ax, shrink=0.9)
        ax.set_title(columns[k], fontsize=9)
        ax.set_xlabel("alpha, deg", fontsize=8)
        ax.set_ylabel("beta_E, deg", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(title or f"body-axis coefficients at Mach {mach:g}", fontsize=10)
    return _png(fig)


def unavailable_png(message: str) -> bytes:
    """A small image with the reason a figure is not available."""
    import textwrap

    fig = _figure(6.0, 1.4)
    fig.text(
        0.5,
        0.5,
        "\n".join(textwrap.wrap(f"not available: {message}", 80)[:4]),
        ha="center",
        va="center",
        fontsize=9,
        color="#444",
    )
    return _png(fig)
