"""Compiled interpolation of a coefficient table, the path the 6DOF integrator uses.

The table lives on a regular (alpha, beta_E) grid over the whole sphere of flow directions:
``alpha_k = alpha0 + k * dalpha`` for k = 0..na-1 covering [-pi, pi) (periodic), and
``beta_j = beta0 + j * dbeta`` for j = 0..nb-1 covering [-pi/2, pi/2] with both poles included.
At a pole every alpha names the same flow direction, so a table passed here must hold the same
values along the whole pole row (:class:`fragmodel.aero.table.CoefficientTable` enforces that).
With consistent pole rows, bilinear interpolation in (alpha, beta) is continuous everywhere on
the sphere: across alpha = +-180 by periodic wrap, and at the poles because every cell touching
a pole converges to the single pole value.

Near the poles this is a direction-space scheme, not a naive one. In a cell touching a pole the
bilinear formula reads ``f = P + (rho / h) * lerp_alpha(f_ring - P)``, with ``rho = pi/2 - |beta|``
the angular distance from the pole node P and h the beta step: linear interpolation along each
meridian (a great circle through the pole, so along geodesics in direction space) between the
pole and the ring, and linear in azimuth around it (polar coordinates centred on the pole).
Its error there is no worse than elsewhere: for a field linear in the pole's tangent plane
(``P + g . (d_x, d_z)``, |g| = 1) it is at most ``(1/8 + 1/(9 sqrt 3)) h^3 = 0.189 h^3`` (third
order), for ``d_y`` at most ``h^2 / 8``; over the rest of the sphere bilinear interpolation of a
smooth field errs by ``h^2/8 (|f_aa| + |f_bb|)``. Tested in ``tests/aero/test_aero_table.py``
(``test_polar_cap_interpolation_is_linear_in_direction_space_to_third_order`` and the h^2/2
bound over the whole sphere). Like every piecewise-bilinear interpolant it is continuous, not
differentiable, across cell edges (at the pole: a cone with piecewise-linear slope).

Mach is a third, linear axis (a table with one Mach value is Mach-independent); queries outside
the Mach range are clamped to the end values and reported through the return flag (1 = clamped),
which the Python layer turns into a warning.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["atan2", "interp_coefficients", "interp_many"]

# Cephes atan (S. L. Moshier, atan.c), double precision: atan(z) = z + z^3 P(z^2)/Q(z^2), |z| <= 0.66.
_P0, _P1, _P2, _P3, _P4 = (-8.750608600031904122785e-1, -1.615753718733365076637e1,
                           -7.500855792314704667340e1, -1.228866684490136173410e2,
                           -6.485021904942025371773e1)
_Q0, _Q1, _Q2, _Q3, _Q4 = (2.485846490142306297962e1, 1.650270098316988542046e2,
                           4.328810604912902668951e2, 4.853903996359136964868e2,
                           1.945506571482613964425e2)
_PIO2_LO = 6.123233995736765886130e-17  # pi/2 - float64(pi/2)
_PIO2 = 1.5707963267948966
_PIO4 = 0.7853981633974483
_PI = 3.141592653589793


@nb.njit(inline="always", cache=True, nogil=True, error_model="numpy")
def atan2(y, x):
    """atan2 of the flow angles, branch-free so that a loop over lanes vectorises.

    libm's atan2 is an opaque call that no loop vectoriser can widen; it was half the lane
    kernel's time (docs/benchmarks.md). This one is arithmetic and selects only: fold the
    arguments into t = min(|x|, |y|) / max(|x|, |y|) in [0, 1], reduce t > 0.66 about pi/4,
    Cephes' rational approximation, then unfold (pi/2 - r, pi - r, the sign of y) with the low
    part of pi/2 added back. Within 2 ulp of the correctly rounded result (glibc's) everywhere,
    equal to it in ~2/3 of arguments; the same signed zeros, +-pi/2 and +-pi as C99 atan2
    (tests/aero/test_atan2.py). Both flight kernels use it, so they agree bit for bit.
    """
    ax = abs(x)
    ay = abs(y)
    swap = ay > ax
    num = ax if swap else ay
    den = ay if swap else ax
    t = num / den if den != 0.0 else 0.0  # (a NaN stays NaN: a non-finite state must fail)
    reduced = t > 0.66
    z = (t - 1.0) / (t + 1.0) if reduced else t
    zz = z * z
    p = (((_P0 * zz + _P1) * zz + _P2) * zz + _P3) * zz + _P4
    q = ((((zz + _Q0) * zz + _Q1) * zz + _Q2) * zz + _Q3) * zz + _Q4
    r = z + z * (zz * p / q)
    r = (_PIO4 + (r + 0.5 * _PIO2_LO)) if reduced else r
    r = (_PIO2 - r + _PIO2_LO) if swap else r
    r = (_PI - r + 2.0 * _PIO2_LO) if (x < 0.0 or (x == 0.0 and math.copysign(1.0, x) < 0.0)) else r
    return math.copysign(r, y)


@nb.njit(cache=True, fastmath=False, nogil=True)
def interp_coefficients(coef, mach_grid, alpha0, dalpha, beta0, dbeta, dx, dy, dz, mach, out):
    """Six coefficients at one flight direction and Mach number.

    Parameters
    ----------
    coef : (nm, na, nb, nc) float64, C-contiguous
        Coefficients on the grid (nc = 6 for [Cx, Cy, Cz, Cl, Cm, Cn]; more columns allowed,
        e.g. damping derivatives, all interpolated alike).
    mach_grid : (nm,) float64, strictly increasing
    alpha0, dalpha, beta0, dbeta : float, radians
    dx, dy, dz : float
        Flight direction (velocity relative to the air) in body axes; need not be unit length.
    mach : float
    out : (nc,) float64, written in place.

    Returns
    -------
    int : 1 if ``mach`` was outside the table and clamped, else 0.
    """
    nm = coef.shape[0]
    na = coef.shape[1]
    nbeta = coef.shape[2]
    nc = coef.shape[3]
    # atan2 keeps full precision near the poles (asin(dy/|d|) loses half the digits there)
    beta = atan2(dy, math.sqrt(dx * dx + dz * dz))
    alpha = atan2(dz, dx)

    fa = (alpha - alpha0) / dalpha
    ia = math.floor(fa)
    ta = fa - ia
    ia = int(ia) % na
    ia1 = ia + 1
    if ia1 == na:
        ia1 = 0

    fb = (beta - beta0) / dbeta
    ib = int(math.floor(fb))
    if ib < 0:
        ib = 0
    elif ib > nbeta - 2:
        ib = nbeta - 2
    tb = fb - ib
    if tb < 0.0:
        tb = 0.0
    elif tb > 1.0:
        tb = 1.0

    clamped = 0
    im = 0
    tm = 0.0
    if nm > 1:
        if mach <= mach_grid[0]:
            im = 0
            tm = 0.0
            if mach < mach_grid[0]:
                clamped = 1
        elif mach >= mach_grid[nm - 1]:
            im = nm - 2
            tm = 1.0
            if mach > mach_grid[nm - 1]:
                clamped = 1
        else:
            im = 0
            while mach_grid[im + 1] < mach:
                im += 1
            tm = (mach - mach_grid[im]) / (mach_grid[im + 1] - mach_grid[im])
    # A single-Mach table is Mach-independent by construction (report section 3.2.2): no clamp.

    w00 = (1.0 - ta) * (1.0 - tb)
    w10 = ta * (1.0 - tb)
    w01 = (1.0 - ta) * tb
    w11 = ta * tb
    for c in range(nc):
        v = (w00 * coef[im, ia, ib, c] + w10 * coef[im, ia1, ib, c]
             + w01 * coef[im, ia, ib + 1, c] + w11 * coef[im, ia1, ib + 1, c])
        if nm > 1 and tm > 0.0:
            v2 = (w00 * coef[im + 1, ia, ib, c] + w10 * coef[im + 1, ia1, ib, c]
                  + w01 * coef[im + 1, ia, ib + 1, c] + w11 * coef[im + 1, ia1, ib + 1, c])
            v = (1.0 - tm) * v + tm * v2
        out[c] = v
    return clamped


@nb.njit(cache=True, nogil=True)
def interp_many(coef, mach_grid, alpha0, dalpha, beta0, dbeta, directions, machs, out):
    """Vectorised :func:`interp_coefficients` over (n, 3) directions and (n,) Mach numbers.

    Writes (n, nc) into ``out`` and returns the number of clamped queries.
    """
    n = directions.shape[0]
    nclamped = 0
    for i in range(n):
        nclamped += interp_coefficients(coef, mach_grid, alpha0, dalpha, beta0, dbeta,
                                        directions[i, 0], directions[i, 1], directions[i, 2],
                                        machs[i], out[i])
    return nclamped


def _warmup() -> None:  # pragma: no cover - used by benchmarks to exclude compile time
    coef = np.zeros((1, 4, 3, 6))
    out = np.zeros(6)
    interp_coefficients(coef, np.array([3.0]), -np.pi, np.pi / 2, -np.pi / 2, np.pi / 2,
                        1.0, 0.0, 0.0, 3.0, out)
