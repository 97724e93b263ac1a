"""PNG images of the web page, drawn server-side with matplotlib's object API (``Figure`` on an
Agg canvas; no pyplot, so no global state and safe in the threadpool).

* :func:`mesh_png`: three views of a fragment surface (isometric, along z, along y);
* :func:`coefficient_maps_png`: six filled contour maps of the body-axis coefficients
  ``Cx, Cy, Cz, Cl, Cm, Cn`` over (alpha, beta_E) at one Mach number (as the report's Figure 5-1);
* :func:`unavailable_png`: a small image saying why a figure cannot be drawn yet, so the page
  shows the reason instead of a broken image.

Every text that may hold a user's words (a fragment's name, a reason) is drawn as plain text
(``parse_math=False``): a name such as ``$x^$`` was parsed as mathtext and the image answered 500.
A mesh is drawn with at most :data:`MAX_DRAWN_FACES` faces (:func:`decimate_for_drawing`): a
327,680-face mesh took 22 s and 1.3 GB to draw in full, for three 300-pixel views.
"""

from __future__ import annotations

import hashlib
import io
import json

import numpy as np

#: Most faces a mesh image draws (the three views are about 300 pixels wide: more faces than
#: pixels only cost time and memory).
MAX_DRAWN_FACES = 20_000
#: Part of the cache key of a mesh image: change it when the drawing changes.
MESH_RENDER_VERSION = "mesh-png-2"


def mesh_cache_key(*, mesh_sha256: str, title: str, length_unit: str, filename: str,
                   max_faces: int = MAX_DRAWN_FACES) -> str:
    """The blob key of a fragment's cached mesh image (SHA-256 hex of what the image depends on:
    the mesh blob, its unit and format, the title, the face budget and the render version), so a
    changed mesh, name or drawing gets a new image."""
    text = json.dumps(
        [MESH_RENDER_VERSION, mesh_sha256, length_unit, filename.rsplit(".", 1)[-1].lower(), title,
         int(max_faces)],
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode()).hexdigest()


def decimate_for_drawing(vertices, faces, max_faces: int = MAX_DRAWN_FACES):
    """A coarser copy of a triangle mesh with at most ``max_faces`` faces, for drawing only.

    Vertex clustering (Rossignac and Borrel 1993): the vertices are snapped to a cubic grid, those
    in one cell merge to their mean, faces whose corners fall in fewer than three cells vanish and
    repeated faces are dropped; the grid coarsens by 20 % until the faces fit. Deterministic (no
    randomness: the same mesh always draws the same), keeps the outline closed (no holes from
    dropping faces at random) and each kept face's orientation. ``vertices`` (n, 3) float,
    ``faces`` (k, 3) int; returns ``(vertices, faces)``, the input itself when it already fits.
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"expected vertices (n, 3) and faces (k, 3), got {v.shape} and {f.shape}")
    if max_faces < 1:
        raise ValueError(f"max_faces must be at least 1, got {max_faces}")
    if len(f) <= max_faces:
        return v, f
    lo = v.min(axis=0)
    extent = float(np.max(v.max(axis=0) - lo)) or 1.0
    # a closed surface on an r^3 grid crosses about 6 r^2 cells, about 2 faces each
    cells = max(2, int(np.sqrt(max_faces / 4.0)))
    while True:
        idx = np.minimum(np.floor((v - lo) / (extent / cells)).astype(np.int64), cells - 1)
        _, cluster = np.unique((idx[:, 0] * cells + idx[:, 1]) * cells + idx[:, 2], return_inverse=True)
        cluster = cluster.ravel()
        n = int(cluster.max()) + 1
        counts = np.bincount(cluster, minlength=n).astype(float)
        sums = np.column_stack([np.bincount(cluster, weights=v[:, k], minlength=n) for k in range(3)])
        nv = sums / counts[:, None]
        nf = cluster[f]
        nf = nf[(nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])]
        key = np.sort(nf, axis=1)
        _, first = np.unique((key[:, 0] * n + key[:, 1]) * n + key[:, 2], return_index=True)
        nf = nf[np.sort(first)]
        if len(nf) <= max_faces or cells <= 2:
            break
        cells = max(2, int(cells * 0.8))
    if len(nf) > max_faces:  # a pathological mesh even at 2 cells a side: every k-th face
        nf = nf[np.linspace(0, len(nf) - 1, max_faces).astype(np.int64)]
    return nv, nf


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


def mesh_png(vertices_m, faces, title: str = "", max_faces: int = MAX_DRAWN_FACES) -> bytes:
    """Three shaded views of a triangle mesh; ``vertices_m`` (n, 3) float in m, ``faces`` (k, 3) int;
    at most ``max_faces`` faces are drawn (:func:`decimate_for_drawing`); ``title`` is plain text."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v, f = decimate_for_drawing(np.asarray(vertices_m, dtype=float) * 1000.0, faces, max_faces)  # mm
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
        ax.set_title(label, fontsize=9, parse_math=False)
        ax.set_xlabel("x, mm", fontsize=7)
        ax.set_ylabel("y, mm", fontsize=7)
        ax.set_zlabel("z, mm", fontsize=7)
        ax.tick_params(labelsize=6)
    if title:
        fig.suptitle(title, fontsize=10, parse_math=False)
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
        ax.set_title(columns[k], fontsize=9, parse_math=False)
        ax.set_xlabel("alpha, deg", fontsize=8)
        ax.set_ylabel("beta_E, deg", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.suptitle(title or f"body-axis coefficients at Mach {mach:g}", fontsize=10, parse_math=False)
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
        parse_math=False,
    )
    return _png(fig)
