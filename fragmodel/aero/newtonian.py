"""Fast supersonic panel surrogate: modified Newtonian impact theory with base pressure,
occlusion, optional skin friction and optional rotation-rate effects (``method = "newtonian"``).

Model, per triangle of a closed body mesh in body axes (origin at the centre of mass)
------------------------------------------------------------------------------------
* Flight direction ``d`` (unit, body axes); the free stream flows along ``-d``. A panel with
  outward unit normal ``n`` is *windward* when ``n . d > 0``; its inclination to the stream is
  ``delta`` with ``sin(delta) = n . d``.
* Windward, lit panels: modified Newtonian (Lees 1955) ``Cp = Cp_max sin^2(delta)``, with
  ``Cp_max`` the stagnation pressure coefficient behind a normal shock from the Rayleigh pitot
  formula (gamma = 1.4 by default; Anderson, *Hypersonic and High-Temperature Gas Dynamics*,
  ch. 3, modified Newtonian theory).
* Leeward and shadowed panels: a uniform base pressure ``Cp_b = -k / M^2`` with k = 1, the
  classical rule of thumb for the power-off base pressure of blunt bodies at supersonic speed
  (Hoerner, *Fluid-Dynamic Drag*, 1965, supersonic base drag). It means a base pressure of a fixed 30 % of
  ambient (``p_b / p_inf = 1 - gamma k / 2``); it is limited to the vacuum value
  ``-2 / (gamma M^2)``. ``base_pressure_coefficient`` overrides it with a constant.
* Occlusion (non-convex bodies): a windward panel hidden upstream by another part of the
  body gets the base pressure on its hidden fraction. A compiled z-buffer per direction:
  windward triangles are projected onto the plane normal to ``d`` and rasterised at a pixel
  size of (median edge length) / ``zbuffer_oversample``; a triangle's lit fraction is the
  fraction of the pixel centres it covers where it is the front-most surface. Triangles too
  small to cover a pixel centre are tested at their centroid. Convex meshes (volume equal to
  the convex hull's) skip it (``occlusion="auto"``); the shadow edge is resolved to one pixel.
* Skin friction (optional, off by default): turbulent (or laminar) flat-plate mean friction
  over the reference length, with Eckert's reference-temperature method for compressibility
  (Eckert 1955, ``T*/T = 1 + 0.032 M^2 + 0.58 (T_w/T - 1)`` at an adiabatic wall), the gas of
  the report's Table 3-1 (298 K, 101325 Pa, R = 287.097 J/(kg K), gamma = 1.4, Pr = 0.72,
  Sutherland C1 = 1.458e-6 kg/(m s K^0.5), C2 = 110.4 K); acts on lit windward panels along
  the local tangential flow, scaled by the panel's tangential speed fraction. It uses the
  free-stream (not post-shock) edge state: an engineering estimate.
* Rotation (optional): with non-dimensional body rates ``w_hat = omega L_r / U`` the panel
  sees the local velocity ``U (d + w_hat x r / L_r)`` (quasi-steady rotational damping,
  report section 3.5), and ``Cp = Cp_max (n . v)^2`` with ``v`` that velocity over U, evaluated
  at the three edge midpoints of each triangle (exact for the quadratic integrands of the
  first-order rate terms, so damping derivatives do not depend on how a face is triangulated).
* Forces ``C_F = sum -Cp n A / A_r``; moments about the origin (the centre of mass)
  ``C_M = sum r x dC_F / L_r`` with r the panel centroid.

Applicability: Mach >= 1.2 (:data:`MIN_MACH`); below that :func:`fragmodel.aero.build.build_table`
scales the lowest supersonic table with an empirical drag curve.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numba as nb
import numpy as np

from fragmodel.aero.tolerances import TOL

__all__ = ["NewtonianOptions", "MIN_MACH", "cp_max_rayleigh", "base_pressure_coefficient",
           "skin_friction_coefficient", "compute_coefficients", "compute_damping", "PanelMesh",
           "is_convex", "lit_fractions"]

MIN_MACH = 1.2


@dataclass(frozen=True)
class NewtonianOptions:
    """Options of the Newtonian panel surrogate (all SI).

    Attributes
    ----------
    gamma : float, ratio of specific heats (Rayleigh pitot formula, base-pressure limit)
    base_pressure_k : float, ``Cp_b = -k / M^2`` (Hoerner's rule of thumb: k = 1)
    base_pressure_coefficient : float or None, a constant Cp_b overriding the correlation
    occlusion : "auto" (z-buffer for non-convex meshes), "always" or "never"
    zbuffer_oversample : float, pixels per median mesh edge length
    zbuffer_max_pixels : int, cap on the z-buffer's side in pixels
    skin_friction : bool, add flat-plate skin friction (off by default, as the report's
        pressure-dominated comparison)
    boundary_layer : "turbulent" or "laminar"
    temperature_k, pressure_pa, gas_constant_j_kg_k, prandtl, sutherland_c1, sutherland_c2_k :
        free-stream gas (report Table 3-1), used by the skin friction only
    body_rates_hat : (3,) float, non-dimensional body rates ``omega L_r / U`` seen by
        :func:`compute_coefficients` (zero: the report's quasi-steady model)
    rate_damping : bool, tabulate damping derivatives when building a table
    """

    gamma: float = 1.4
    base_pressure_k: float = 1.0
    base_pressure_coefficient: float | None = None
    occlusion: str = "auto"
    zbuffer_oversample: float = 3.0
    zbuffer_max_pixels: int = 2048
    skin_friction: bool = False
    boundary_layer: str = "turbulent"
    temperature_k: float = 298.0
    pressure_pa: float = 101325.0
    gas_constant_j_kg_k: float = 287.097
    prandtl: float = 0.72
    sutherland_c1: float = 1.458e-6
    sutherland_c2_k: float = 110.4
    body_rates_hat: tuple = field(default=(0.0, 0.0, 0.0))
    rate_damping: bool = False

    def __post_init__(self) -> None:
        numeric = ("gamma", "base_pressure_k", "zbuffer_oversample", "zbuffer_max_pixels", "temperature_k",
                   "pressure_pa",
                   "gas_constant_j_kg_k", "prandtl", "sutherland_c1", "sutherland_c2_k")
        for name in numeric + (("base_pressure_coefficient",) if self.base_pressure_coefficient is not None
                               else ()):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
                raise ValueError(f"{name} must be a number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ValueError(f"{name} must be finite, got {value!r}")
        if self.occlusion not in ("auto", "always", "never"):
            raise ValueError(f"occlusion must be 'auto', 'always' or 'never', got {self.occlusion!r}")
        if self.boundary_layer not in ("turbulent", "laminar"):
            raise ValueError(f"boundary_layer must be 'turbulent' or 'laminar', got {self.boundary_layer!r}")
        if not 1.0 < self.gamma < 5.0 / 3.0 + 1e-12:
            raise ValueError(f"gamma must be in (1, 5/3], got {self.gamma}")
        if not self.zbuffer_oversample > 0 or int(self.zbuffer_max_pixels) < 16:
            raise ValueError("zbuffer_oversample must be > 0 and zbuffer_max_pixels >= 16")
        for name in ("temperature_k", "pressure_pa", "gas_constant_j_kg_k", "prandtl", "sutherland_c1",
                     "sutherland_c2_k"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        rates = tuple(float(x) for x in np.asarray(self.body_rates_hat, dtype=float).reshape(-1))
        if len(rates) != 3 or not all(math.isfinite(x) for x in rates):
            raise ValueError(f"body_rates_hat must be 3 finite numbers, got {self.body_rates_hat!r}")
        object.__setattr__(self, "body_rates_hat", rates)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["body_rates_hat"] = list(self.body_rates_hat)
        return d

    @classmethod
    def from_dict(cls, d: dict | None) -> NewtonianOptions:
        if d is None:
            return cls()
        if isinstance(d, cls):
            return d
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown Newtonian option(s) {unknown}; known: {sorted(known)}")
        return cls(**d)


# ----------------------------------------------------------------------------- gas dynamics

def cp_max_rayleigh(mach: float, gamma: float = 1.4) -> float:
    """Stagnation pressure coefficient behind a normal shock (Rayleigh pitot formula).

    ``p02/p1 = [(g+1)^2 M^2 / (4 g M^2 - 2 (g-1))]^(g/(g-1)) * (1 - g + 2 g M^2) / (g+1)`` and
    ``Cp_max = (p02/p1 - 1) / (g M^2 / 2)``; tends to 1.839 for gamma = 1.4 as M -> infinity.

    Parameters
    ----------
    mach : float, >= 1
    gamma : float
    """
    m2 = float(mach) ** 2
    if not m2 >= 1.0:
        raise ValueError(f"the Rayleigh pitot formula needs Mach >= 1, got {mach}")
    g = float(gamma)
    p02_p1 = (((g + 1) ** 2 * m2 / (4 * g * m2 - 2 * (g - 1))) ** (g / (g - 1))
              * (1 - g + 2 * g * m2) / (g + 1))
    return (p02_p1 - 1.0) / (0.5 * g * m2)


def base_pressure_coefficient(mach: float, options: NewtonianOptions | None = None) -> float:
    """Leeward/base pressure coefficient: ``-k/M^2`` limited to the vacuum value ``-2/(gamma M^2)``."""
    o = options or NewtonianOptions()
    if o.base_pressure_coefficient is not None:
        return float(o.base_pressure_coefficient)
    m2 = float(mach) ** 2
    return max(-o.base_pressure_k / m2, -2.0 / (o.gamma * m2))


def skin_friction_coefficient(mach: float, length_m: float, options: NewtonianOptions | None = None) -> float:
    """Mean flat-plate skin friction over ``length_m`` referred to the free-stream dynamic pressure.

    Eckert's reference temperature at an adiabatic wall (recovery factor Pr^(1/3) turbulent,
    Pr^(1/2) laminar), Sutherland viscosity at T*, ``Cf* = 0.074 Re*^-0.2`` (turbulent,
    Prandtl/Schlichting) or ``1.328 Re*^-0.5`` (laminar, Blasius), and
    ``Cf_inf = Cf* rho*/rho_inf = Cf* T_inf / T*``.
    """
    o = options or NewtonianOptions()
    t, p, r, g = o.temperature_k, o.pressure_pa, o.gas_constant_j_kg_k, o.gamma
    m = float(mach)
    u = m * math.sqrt(g * r * t)
    rec = o.prandtl ** (1.0 / 3.0 if o.boundary_layer == "turbulent" else 0.5)
    t_aw = t * (1.0 + rec * 0.5 * (g - 1.0) * m * m)
    t_star = t * (1.0 + 0.032 * m * m + 0.58 * (t_aw / t - 1.0))
    mu_star = o.sutherland_c1 * t_star ** 1.5 / (t_star + o.sutherland_c2_k)
    re_star = (p / (r * t_star)) * u * float(length_m) / mu_star
    cf_star = 0.074 * re_star ** -0.2 if o.boundary_layer == "turbulent" else 1.328 / math.sqrt(re_star)
    return cf_star * t / t_star


# ----------------------------------------------------------------------------- mesh data

@dataclass(frozen=True)
class PanelMesh:
    """Arrays of a closed triangle mesh in body axes, prepared once for many directions.

    Attributes
    ----------
    vertices : (nv, 3) float, metres
    faces : (nf, 3) int
    centroids, normals : (nf, 3) float (unit outward normals)
    areas : (nf,) float, m^2
    radius_m : float, largest vertex distance from the origin
    median_edge_m : float
    convex : bool
    quadrature_points : (nf, 3, 3) float, edge midpoints (rotating panels, where Cp varies)
    """

    vertices: np.ndarray
    faces: np.ndarray
    centroids: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    radius_m: float
    median_edge_m: float
    convex: bool
    quadrature_points: np.ndarray

    @classmethod
    def from_trimesh(cls, mesh) -> PanelMesh:
        """Validate and prepare a trimesh mesh (closed, outward normals, body axes)."""
        if not hasattr(mesh, "faces") or not hasattr(mesh, "vertices"):
            raise ValueError(f"expected a trimesh.Trimesh, got {type(mesh).__name__}")
        if len(mesh.faces) < 4:
            raise ValueError("the mesh has fewer than 4 faces")
        if not mesh.is_watertight:
            raise ValueError("the Newtonian surrogate needs a closed (watertight) mesh; this one has holes "
                             "or non-manifold edges")
        if not mesh.volume > 0:
            raise ValueError("the mesh's normals point inwards (negative volume); fix its winding")
        v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
        f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
        tri = v[f]
        cr = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        a2 = np.linalg.norm(cr, axis=1)
        keep = a2 > 0
        n = np.zeros_like(cr)
        n[keep] = cr[keep] / a2[keep, None]
        hull_v = mesh.convex_hull.volume
        convex = abs(hull_v - mesh.volume) <= TOL.convex_volume_rel * hull_v
        edges = np.asarray(mesh.edges_unique_length)
        return cls(vertices=v, faces=f, centroids=np.ascontiguousarray(tri.mean(axis=1)),
                   normals=np.ascontiguousarray(n), areas=np.ascontiguousarray(0.5 * a2),
                   radius_m=float(np.max(np.linalg.norm(v, axis=1))),
                   median_edge_m=float(np.median(edges[edges > 0])), convex=bool(convex),
                   quadrature_points=np.ascontiguousarray(0.5 * (tri + np.roll(tri, -1, axis=1))))


def is_convex(mesh) -> bool:
    """True when the mesh's volume equals its convex hull's (within ``TOL.convex_volume_rel``)."""
    return PanelMesh.from_trimesh(mesh).convex


# ----------------------------------------------------------------------------- compiled kernels

@nb.njit(cache=True, nogil=True)
def _lit_fractions(verts, faces, normals, d, pixel, npix, radius, depth_tol, pu, pv, pw, zbuf, zid,
                   covered, front, lit, graze):
    """Z-buffer occlusion for one unit direction ``d``; writes ``lit`` (nf,) in [0, 1]."""
    nf = faces.shape[0]
    nv = verts.shape[0]
    # orthonormal image basis (e1, e2) normal to d; depth w = -r.d (smaller = upstream)
    if abs(d[0]) < 0.9:
        ax, ay, az = 1.0, 0.0, 0.0
    else:
        ax, ay, az = 0.0, 1.0, 0.0
    dot = ax * d[0] + ay * d[1] + az * d[2]
    e1x, e1y, e1z = ax - dot * d[0], ay - dot * d[1], az - dot * d[2]
    nrm = math.sqrt(e1x * e1x + e1y * e1y + e1z * e1z)
    e1x /= nrm
    e1y /= nrm
    e1z /= nrm
    e2x = d[1] * e1z - d[2] * e1y
    e2y = d[2] * e1x - d[0] * e1z
    e2z = d[0] * e1y - d[1] * e1x
    for k in range(nv):
        x, y, z = verts[k, 0], verts[k, 1], verts[k, 2]
        pu[k] = x * e1x + y * e1y + z * e1z
        pv[k] = x * e2x + y * e2y + z * e2z
        pw[k] = -(x * d[0] + y * d[1] + z * d[2])
    for k in range(npix * npix):
        zbuf[k] = np.inf
        zid[k] = -1
    inv = 1.0 / pixel
    for sweep in range(2):
        for t in range(nf):
            c = normals[t, 0] * d[0] + normals[t, 1] * d[1] + normals[t, 2] * d[2]
            if sweep == 0:
                covered[t] = 0
                front[t] = 0
            if c <= graze:
                continue
            i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
            u0, v0, w0 = pu[i0], pv[i0], pw[i0]
            u1, v1, w1 = pu[i1], pv[i1], pw[i1]
            u2, v2, w2 = pu[i2], pv[i2], pw[i2]
            area2 = (u1 - u0) * (v2 - v0) - (u2 - u0) * (v1 - v0)
            if area2 <= 0.0:
                continue
            umin = min(u0, min(u1, u2))
            umax = max(u0, max(u1, u2))
            vmin = min(v0, min(v1, v2))
            vmax = max(v0, max(v1, v2))
            ia = max(0, int(math.ceil((umin + radius) * inv - 0.5)))
            ib = min(npix - 1, int(math.floor((umax + radius) * inv - 0.5)))
            ja = max(0, int(math.ceil((vmin + radius) * inv - 0.5)))
            jb = min(npix - 1, int(math.floor((vmax + radius) * inv - 0.5)))
            ia2 = 1.0 / area2
            eps = -1e-12
            for i in range(ia, ib + 1):
                x = -radius + (i + 0.5) * pixel
                for j in range(ja, jb + 1):
                    y = -radius + (j + 0.5) * pixel
                    b0 = ((u1 - x) * (v2 - y) - (u2 - x) * (v1 - y)) * ia2
                    b1 = ((u2 - x) * (v0 - y) - (u0 - x) * (v2 - y)) * ia2
                    b2 = 1.0 - b0 - b1
                    if b0 < eps or b1 < eps or b2 < eps:
                        continue
                    w = b0 * w0 + b1 * w1 + b2 * w2
                    p = i * npix + j
                    if sweep == 0:
                        covered[t] += 1
                        if w < zbuf[p]:
                            zbuf[p] = w
                            zid[p] = t
                    elif w <= zbuf[p] + depth_tol:
                        front[t] += 1
    for t in range(nf):
        c = normals[t, 0] * d[0] + normals[t, 1] * d[1] + normals[t, 2] * d[2]
        if c <= graze:
            lit[t] = 0.0
        elif covered[t] > 0:
            lit[t] = front[t] / covered[t]
        else:
            # sub-pixel triangle: compare its centroid with the front surface at that pixel
            i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
            uc = (pu[i0] + pu[i1] + pu[i2]) / 3.0
            vc = (pv[i0] + pv[i1] + pv[i2]) / 3.0
            wc = (pw[i0] + pw[i1] + pw[i2]) / 3.0
            i = int(math.floor((uc + radius) * inv))
            j = int(math.floor((vc + radius) * inv))
            i = min(max(i, 0), npix - 1)
            j = min(max(j, 0), npix - 1)
            p = i * npix + j
            if zid[p] < 0:
                lit[t] = 1.0
            else:
                q = zid[p]
                cq = normals[q, 0] * d[0] + normals[q, 1] * d[1] + normals[q, 2] * d[2]
                s_own = math.sqrt(max(0.0, 1.0 - c * c)) / c
                s_front = math.sqrt(max(0.0, 1.0 - cq * cq)) / max(cq, 1e-12)
                tol = depth_tol + pixel * (s_own + s_front)
                lit[t] = 1.0 if wc <= zbuf[p] + tol else 0.0


@nb.njit(cache=True, nogil=True)
def _panel_kernel(verts, faces, cent, qpts, normals, areas, directions, rates, freeze, cp_max, cp_b, cf,
                  inv_ar, inv_lr, occlude, pixel, npix, radius, depth_tol, graze, out):
    """Coefficients for every direction and every rate case.

    directions : (n, 3) unit; rates : (k, 3) non-dimensional body rates; out : (n, k, 6).
    freeze : classify windward panels by the translational direction only (for differences).
    """
    n = directions.shape[0]
    nf = faces.shape[0]
    nk = rates.shape[0]
    nv = verts.shape[0]
    lit = np.ones(nf)
    if occlude:
        pu = np.empty(nv)
        pv = np.empty(nv)
        pw = np.empty(nv)
        zbuf = np.empty(npix * npix)
        zid = np.empty(npix * npix, dtype=np.int64)
        covered = np.empty(nf, dtype=np.int64)
        front = np.empty(nf, dtype=np.int64)
    else:
        pu = np.empty(1)
        pv = np.empty(1)
        pw = np.empty(1)
        zbuf = np.empty(1)
        zid = np.empty(1, dtype=np.int64)
        covered = np.empty(1, dtype=np.int64)
        front = np.empty(1, dtype=np.int64)
    for i in range(n):
        d = directions[i]
        if occlude:
            _lit_fractions(verts, faces, normals, d, pixel, npix, radius, depth_tol, pu, pv, pw, zbuf, zid,
                           covered, front, lit, graze)
        for k in range(nk):
            wx, wy, wz = rates[k, 0] * inv_lr, rates[k, 1] * inv_lr, rates[k, 2] * inv_lr
            rot = wx != 0.0 or wy != 0.0 or wz != 0.0
            fx = fy = fz = mx = my = mz = 0.0
            for t in range(nf):
                nx, ny, nz = normals[t, 0], normals[t, 1], normals[t, 2]
                c0 = nx * d[0] + ny * d[1] + nz * d[2]
                a = areas[t] * inv_ar
                if not rot:
                    # uniform Cp over the panel: the centroid gives force and moment exactly
                    rx, ry, rz = cent[t, 0], cent[t, 1], cent[t, 2]
                    if c0 > graze:
                        lt = lit[t]
                        cp = lt * cp_max * c0 * c0 + (1.0 - lt) * cp_b
                        dfx, dfy, dfz = -cp * nx * a, -cp * ny * a, -cp * nz * a
                        if cf > 0.0:
                            g = -cf * a * lt
                            dfx += g * (d[0] - c0 * nx)
                            dfy += g * (d[1] - c0 * ny)
                            dfz += g * (d[2] - c0 * nz)
                    else:
                        dfx, dfy, dfz = -cp_b * nx * a, -cp_b * ny * a, -cp_b * nz * a
                    fx += dfx
                    fy += dfy
                    fz += dfz
                    mx += ry * dfz - rz * dfy
                    my += rz * dfx - rx * dfz
                    mz += rx * dfy - ry * dfx
                    continue
                # rotating: Cp varies over the panel; the edge-midpoint rule (exact for
                # quadratics on a triangle) makes force and moment exact to first order in the rate
                a3 = a / 3.0
                for q in range(3):
                    rx, ry, rz = qpts[t, q, 0], qpts[t, q, 1], qpts[t, q, 2]
                    vx = d[0] + wy * rz - wz * ry
                    vy = d[1] + wz * rx - wx * rz
                    vz = d[2] + wx * ry - wy * rx
                    sq = nx * vx + ny * vy + nz * vz
                    windward = c0 > graze if freeze else sq > graze
                    if windward:
                        lt = lit[t] if c0 > graze else 1.0
                        cp = lt * cp_max * sq * sq + (1.0 - lt) * cp_b
                        dfx, dfy, dfz = -cp * nx * a3, -cp * ny * a3, -cp * nz * a3
                        if cf > 0.0:
                            sp = math.sqrt(vx * vx + vy * vy + vz * vz)
                            g = -cf * sp * a3 * lt
                            dfx += g * (vx - sq * nx)
                            dfy += g * (vy - sq * ny)
                            dfz += g * (vz - sq * nz)
                    else:
                        dfx, dfy, dfz = -cp_b * nx * a3, -cp_b * ny * a3, -cp_b * nz * a3
                    fx += dfx
                    fy += dfy
                    fz += dfz
                    mx += ry * dfz - rz * dfy
                    my += rz * dfx - rx * dfz
                    mz += rx * dfy - ry * dfx
            out[i, k, 0] = fx
            out[i, k, 1] = fy
            out[i, k, 2] = fz
            out[i, k, 3] = mx * inv_lr
            out[i, k, 4] = my * inv_lr
            out[i, k, 5] = mz * inv_lr


# ----------------------------------------------------------------------------- public API

def _check_directions(directions) -> np.ndarray:
    d = np.asarray(directions, dtype=float)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions must have shape (n, 3), got {d.shape}")
    nrm = np.linalg.norm(d, axis=1)
    if not np.all(np.isfinite(d)) or np.any(nrm == 0):
        raise ValueError("directions must be finite and non-zero")
    return np.ascontiguousarray(d / nrm[:, None])


def _zbuffer_geometry(pm: PanelMesh, o: NewtonianOptions):
    radius = pm.radius_m * (1.0 + 1e-9)
    pixel = pm.median_edge_m / o.zbuffer_oversample
    npix = int(math.ceil(2.0 * radius / pixel))
    if npix > o.zbuffer_max_pixels:
        npix = int(o.zbuffer_max_pixels)
    return radius, 2.0 * radius / npix, npix


def lit_fractions(body_mesh, directions, options: NewtonianOptions | dict | None = None) -> np.ndarray:
    """Lit fraction of every triangle for each direction, from the occlusion z-buffer.

    Parameters
    ----------
    body_mesh : trimesh.Trimesh or PanelMesh (body axes)
    directions : (n, 3) float

    Returns
    -------
    (n, nf) float in [0, 1]; 0 for leeward triangles.
    """
    o = NewtonianOptions.from_dict(options) if not isinstance(options, NewtonianOptions) else options
    pm = body_mesh if isinstance(body_mesh, PanelMesh) else PanelMesh.from_trimesh(body_mesh)
    d = _check_directions(directions)
    radius, pixel, npix = _zbuffer_geometry(pm, o)
    nv, nf = len(pm.vertices), len(pm.faces)
    out = np.zeros((d.shape[0], nf))
    work = (np.empty(nv), np.empty(nv), np.empty(nv), np.empty(npix * npix),
            np.empty(npix * npix, dtype=np.int64), np.empty(nf, dtype=np.int64), np.empty(nf, dtype=np.int64))
    for i in range(d.shape[0]):
        lit = np.empty(nf)
        _lit_fractions(pm.vertices, pm.faces, pm.normals, d[i], pixel, npix, radius,
                       TOL.zbuffer_depth_rel * radius, *work, lit, TOL.grazing_cos)
        out[i] = lit
    return out


def _run(body_mesh, directions, mach, reference_area_m2, reference_length_m, options, rates, freeze):
    o = NewtonianOptions.from_dict(options) if not isinstance(options, NewtonianOptions) else options
    m = float(mach)
    if not (math.isfinite(m) and m >= MIN_MACH):
        raise ValueError(f"the Newtonian surrogate applies for Mach >= {MIN_MACH}, got {mach} "
                         "(build_table extrapolates lower Mach numbers)")
    ar, lr = float(reference_area_m2), float(reference_length_m)
    if not (ar > 0 and lr > 0 and math.isfinite(ar) and math.isfinite(lr)):
        raise ValueError("reference_area_m2 and reference_length_m must be positive and finite")
    pm = body_mesh if isinstance(body_mesh, PanelMesh) else PanelMesh.from_trimesh(body_mesh)
    d = _check_directions(directions)
    occlude = o.occlusion == "always" or (o.occlusion == "auto" and not pm.convex)
    radius, pixel, npix = _zbuffer_geometry(pm, o)
    cf = skin_friction_coefficient(m, lr, o) if o.skin_friction else 0.0
    out = np.zeros((d.shape[0], rates.shape[0], 6))
    _panel_kernel(pm.vertices, pm.faces, pm.centroids, pm.quadrature_points, pm.normals, pm.areas, d,
                  np.ascontiguousarray(rates, dtype=float), bool(freeze), cp_max_rayleigh(m, o.gamma),
                  base_pressure_coefficient(m, o), cf, 1.0 / ar, 1.0 / lr, bool(occlude), pixel, npix,
                  radius, TOL.zbuffer_depth_rel * radius, TOL.grazing_cos, out)
    return out


def compute_coefficients(body_mesh, directions, mach, reference_area_m2, reference_length_m,
                         options: NewtonianOptions | dict | None = None) -> np.ndarray:
    """Six coefficients for a list of body-axis flight directions.

    Parameters
    ----------
    body_mesh : trimesh.Trimesh (closed, outward normals, metres, origin at the centre of
        mass) or a prepared :class:`PanelMesh`
    directions : (n, 3) float, flight directions in body axes (any length > 0)
    mach : float, >= 1.2
    reference_area_m2, reference_length_m : float, A_r (m^2) and L_r (m)
    options : NewtonianOptions or dict; ``body_rates_hat`` adds the rotation effect

    Returns
    -------
    (n, 6) float, ``[Cx, Cy, Cz, Cl, Cm, Cn]``, body axes, moments about the origin.
    """
    o = NewtonianOptions.from_dict(options) if not isinstance(options, NewtonianOptions) else options
    rates = np.asarray(o.body_rates_hat, dtype=float).reshape(1, 3)
    return _run(body_mesh, directions, mach, reference_area_m2, reference_length_m, o, rates, False)[:, 0]


def compute_damping(body_mesh, directions, mach, reference_area_m2, reference_length_m,
                    options: NewtonianOptions | dict | None = None) -> np.ndarray:
    """Rate derivatives ``d C / d(omega_k L_r / U)`` at zero rate, by central differences.

    The windward/leeward classification (and the shadow) is frozen at the translational
    direction while differencing, so a panel switching sides inside the step (Cp jumps from 0
    to Cp_b there) does not pollute the quotient; the frozen pressure model is quadratic in the
    rate, so the central difference equals the analytic derivative up to rounding (with skin
    friction on, to O(step^2): see ``AeroTolerances.damping_step``).

    Returns
    -------
    (n, 6, 3) float: ``[..., c, k]`` = derivative of coefficient c with respect to rate k
    (p, q, r).
    """
    h = TOL.damping_step
    rates = np.concatenate([h * np.eye(3), -h * np.eye(3)])
    o = NewtonianOptions.from_dict(options) if not isinstance(options, NewtonianOptions) else options
    out = _run(body_mesh, directions, mach, reference_area_m2, reference_length_m, o, rates, True)
    return np.transpose((out[:, :3] - out[:, 3:]) / (2.0 * h), (0, 2, 1))
