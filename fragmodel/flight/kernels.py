"""Compiled (numba) kernels: equations of motion, RK4 and Dormand-Prince 5(4), events.

Unit-free SI kernels on plain arrays; :mod:`fragmodel.flight.marshal` builds the arrays from the
checked inputs and hands them over grouped by name (the ``NamedTuple`` s below: :class:`Members`,
:class:`Aero`, :class:`Environment`, :class:`Integration`, and the per-member work arrays
:class:`MemberState`), which the kernels unpack by name in one place. Everything that happens per
step happens here, with no Python call per step.

Equations (report eq. 3.9-3.11 and 3.16-3.17, attitude as a quaternion, see ``state.py``)::

    dr/dt = V                                     inertial
    m dV/dt = C F_b + m g                         F_b = q A_r C_F(d_b, Mach) (+ rate damping)
    I domega/dt = M_b - omega x (I omega)         body axes, full tensor, I^-1 precomputed
    dq/dt = 0.5 q * [0, omega]                    C = C(q) body -> inertial

with the relative wind ``v_rel = V - wind``, its body components ``d_b = C^T v_rel``, the
dynamic pressure ``q = 0.5 rho |v_rel|^2`` and ``Mach = |v_rel| / a(altitude)``.

The rotation matrix is built from the quaternion with the factor ``2 / |q|^2``, so the loads
do not depend on the quaternion's norm; only ``dq/dt`` (linear in q) does. That makes the
first-same-as-last stage of Dormand-Prince exact after re-normalisation (scale the quaternion
rows of the last stage by the same factor), and the error estimate is taken before the
projection onto unit norm, which is a projection and cannot enlarge the error.

Events are located inside the step on the step's interpolant (cubic Hermite with the
derivatives at both ends for RK4, fourth-order continuous extension for Dormand-Prince) with
the Illinois root finder, so stop values do not depend on the step size beyond the
integrator's own error.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

from fragmodel import atmosphere as _atmosphere
from fragmodel.aero import interp as _interp
from fragmodel.flight.state import (
    IP,
    IQ,
    IQW,
    IQX,
    IQY,
    IQZ,
    IR,
    IVX,
    IVY,
    IVZ,
    IX,
    IY,
    IZ,
    RUNNING,
    STATE_SIZE,
    STOP_FAILED,
    STOP_MAX_STEPS,
)

# Compile options. Leaf functions (everything called per stage) run without the numba runtime
# (``_nrt=False``: they allocate nothing), so passing arrays costs no reference counting; with it,
# the atomic reference-count updates on the ~10 array arguments cost more than the physics
# (measured: 65 -> 23 ns per derivative without aerodynamics). ``error_model="numpy"`` drops the
# Python-style division checks; a non-finite state stops the member with reason "failed".
_LEAF = dict(cache=True, nogil=True, error_model="numpy", _nrt=False)
_KERNEL = dict(cache=True, nogil=True, error_model="numpy")

# The shared table lookup and atmosphere, compiled from the same source as leaves of this module.
# Not cached on their own: numba's cache index is keyed by the source function, not by the
# compile options, so a cached copy could be the original's (runtime on, Python error model).
# They are compiled into, and cached with, every kernel that calls them. The same holds for the
# flow angles' atan2 (fragmodel.aero.interp.atan2, shared with the lane kernel): numba's cache
# does not follow a callee into another file, so a change there must come with a change here.
_LEAF_NOCACHE = dict(_LEAF, cache=False)
interp_coefficients = nb.njit(**_LEAF_NOCACHE)(_interp.interp_coefficients.py_func)
atmosphere_state = nb.njit(**_LEAF_NOCACHE)(_atmosphere.atmosphere_state.py_func)

# Aerodynamic model kinds.
AERO_NONE, AERO_CONSTANT, AERO_TABLE, AERO_LINEAR = 0, 1, 2, 3
# Integrator kinds.
METHOD_RK4, METHOD_DOPRI5 = 0, 1

# Entries of the environment vector.
ENV_START_ALT, ENV_GRAVITY, ENV_WX, ENV_WY, ENV_WZ = 0, 1, 2, 3, 4
ENV_SIZE = 5
GRAVITY_M_S2 = 9.80665

# Entries of the stop vector (NaN = condition off; ground: 1.0 = on).
STOPV_HSPEED, STOPV_SPEED, STOPV_DISTANCE, STOPV_GROUND, STOPV_TIME, STOPV_MAX_STEPS = 0, 1, 2, 3, 4, 5
STOPV_SIZE = 6
N_EVENTS = 5  # event k stops with reason k + 1
EVENT_STATION = 5
EVENT_RANGE = 6  # a range sphere |r| = R about the origin, crossed outwards

# Entries of the integrator vector.
INT_METHOD, INT_DT, INT_DT_MAX, INT_DT_FIRST = 0, 1, 2, 3
INT_SAFETY, INT_MIN_FACTOR, INT_MAX_FACTOR, INT_MIN_STEP, INT_THETA_TOL, INT_ROOT_ITER = 4, 5, 6, 7, 8, 9
INT_PI_BETA = 10
# RK4 step rule: fixed (INT_DT) or scaled to the flight, h = min(INT_DT_MAX, INT_LEN_PER_STEP L /
# |u|, INT_RAD_PER_STEP / |omega|) from the state at the step's start (see ``rk4_step_size``).
INT_STEP_MODE, INT_LEN_PER_STEP, INT_RAD_PER_STEP = 11, 12, 13
STEP_FIXED, STEP_SCALED = 0, 1
INT_SIZE = 14

# Station output columns.
ST_DRIFT, ST_SPEED, ST_OMEGA, ST_TIME = 0, 1, 2, 3
# Range-sphere output columns (the state at the first outward crossing of |r| = R).
RS_TIME, RS_SPEED, RS_X, RS_Y, RS_Z, RS_VX, RS_VY, RS_VZ, RS_OMEGA = 0, 1, 2, 3, 4, 5, 6, 7, 8
RS_SIZE = 9


# ----------------------------------------------------------------------------- kernel inputs
# Grouped arrays passed to run_batch and lanes.run_lanes (numba types them as named tuples; the
# kernels read the fields by name). Built by fragmodel.flight.marshal only.

class Members(NamedTuple):
    """Per-member inputs of n members (a length factor s already applied)."""

    mass: np.ndarray  # (n,) kg
    inertia: np.ndarray  # (n, 3, 3) kg m^2, body axes
    inv_inertia: np.ndarray  # (n, 3, 3) 1/(kg m^2)
    area: np.ndarray  # (n,) reference area, m^2
    length: np.ndarray  # (n,) reference length, m


class Aero(NamedTuple):
    """The aerodynamic model: kind AERO_*, constant drag coefficient, and the table grid of
    :func:`fragmodel.aero.interp.interp_coefficients` (a dummy one for the analytic kinds;
    AERO_LINEAR keeps ``[A | B]`` in ``coef[0, 0]``)."""

    kind: int
    cd: float
    coef: np.ndarray  # (nm, na, nb, nc), nc = 6 or 24 (with rate derivatives)
    mach_grid: np.ndarray  # (nm,)
    alpha0: float  # rad
    dalpha: float  # rad
    beta0: float  # rad
    dbeta: float  # rad
    use_damping: bool


class Environment(NamedTuple):
    """Start altitude, gravity, wind (``env``, ENV_*) and the atmosphere's arrays
    (:func:`fragmodel.atmosphere.atmosphere_arrays`)."""

    env: np.ndarray  # (ENV_SIZE,)
    atm_params: np.ndarray
    atm_layers: np.ndarray


class Integration(NamedTuple):
    """Integrator constants (INT_*), per-state tolerances, stop values (STOPV_*), drift stations
    and the history stride (0 = none)."""

    integ: np.ndarray  # (INT_SIZE,)
    rtol: np.ndarray  # (13,)
    atol: np.ndarray  # (13,)
    stops: np.ndarray  # (STOPV_SIZE,)
    stations: np.ndarray  # (k,) m, increasing
    hist_every: int
    ranges: np.ndarray  # (kr,) m, increasing radii of the range spheres about the origin


class MemberState(NamedTuple):
    """Per-member state and outputs, in/out (n members; see :func:`run_batch`)."""

    y: np.ndarray  # (n, 13) current state
    t: np.ndarray  # (n,) s
    f: np.ndarray  # (n, 13) derivative at y
    hcur: np.ndarray  # (n,) next adaptive step, s (<= 0: choose)
    err_old: np.ndarray  # (n,) last accepted error norm (start 1e-4)
    steps: np.ndarray  # (n,) int64
    rejected: np.ndarray  # (n,) int64
    status: np.ndarray  # (n,) int64 stop reason code
    fresh: np.ndarray  # (n,) int64, 1 before the first call
    next_station: np.ndarray  # (n,) int64
    clamps: np.ndarray  # (n,) int64 Mach clamp count
    st_out: np.ndarray  # (n, k, 4) station outputs ST_*
    hist: np.ndarray  # (n, cap, 14) history buffer (scalar kernel)
    hist_count: np.ndarray  # (n,) int64 rows used in hist
    next_range: np.ndarray  # (n,) int64, the next range sphere to cross
    rs_out: np.ndarray  # (n, kr, RS_SIZE) range-sphere outputs RS_*

# Dormand-Prince 5(4) tableau (Dormand & Prince 1980; Hairer, Norsett & Wanner, Table 5.2).
_C2, _C3, _C4, _C5 = 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0
_A21 = 1.0 / 5.0
_A31, _A32 = 3.0 / 40.0, 9.0 / 40.0
_A41, _A42, _A43 = 44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0
_A51, _A52, _A53, _A54 = 19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0
_A61, _A62, _A63, _A64, _A65 = (9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0,
                                -5103.0 / 18656.0)
_B1, _B3, _B4, _B5, _B6 = 35.0 / 384.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0
# Error weights: 5th minus embedded 4th order weights.
_E1, _E3, _E4, _E5, _E6, _E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0,
                                22.0 / 525.0, -1.0 / 40.0)
# Continuous extension of order 4 (Shampine 1986, as in scipy's RK45): y(t0 + th h) =
# y0 + h sum_s K_s sum_j P[s, j] th^(j+1).
DOPRI_P = np.array([
    [1.0, -2.8535800653862835, 3.0717434641059005, -1.1270175653862835],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 4.023133379230305, -6.249321565289, 2.675424484351598],
    [0.0, -3.7324019615885042, 10.068970589843675, -5.685526961588504],
    [0.0, 2.5548038301849423, -6.399112377351017, 3.5219323679207912],
    [0.0, -1.3744241142186024, 3.272657752246729, -1.7672812570757455],
    [0.0, 1.3824689317781436, -3.764937863556287, 2.382468931778144],
])
(_P10, _P11, _P12, _P13), _, (_, _P31, _P32, _P33), (_, _P41, _P42, _P43), (_, _P51, _P52, _P53), \
    (_, _P61, _P62, _P63), (_, _P71, _P72, _P73) = (tuple(float(v) for v in row) for row in DOPRI_P)


@nb.njit(**_LEAF)
def derivatives(y, out, mass, inertia, inv_inertia, area, length, aero, cbuf, environment):
    """Time derivative of the 13-state ``y`` into ``out`` for one member (``mass`` kg,
    ``inertia``/``inv_inertia`` (3, 3), reference ``area`` m^2 and ``length`` m), the model
    ``aero`` (:class:`Aero`) and ``environment`` (:class:`Environment`); ``cbuf`` (nc,) holds
    the coefficients. Returns 1 if the Mach number was clamped to the table's range, else 0."""
    aero_kind = aero.kind
    cd = aero.cd
    coef = aero.coef
    use_damping = aero.use_damping
    env = environment.env
    qw = y[IQW]
    qx = y[IQX]
    qy = y[IQY]
    qz = y[IQZ]
    p = y[IP]
    q = y[IQ]
    r = y[IR]
    out[IX] = y[IVX]
    out[IY] = y[IVY]
    out[IZ] = y[IVZ]
    # Quaternion kinematics dq/dt = 0.5 q * [0, omega].
    out[IQW] = 0.5 * (-qx * p - qy * q - qz * r)
    out[IQX] = 0.5 * (qw * p + qy * r - qz * q)
    out[IQY] = 0.5 * (qw * q - qx * r + qz * p)
    out[IQZ] = 0.5 * (qw * r + qx * q - qy * p)

    fx = 0.0
    fy = 0.0
    fz = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    clamped = 0
    ux = y[IVX] - env[ENV_WX]
    uy = y[IVY] - env[ENV_WY]
    uz = y[IVZ] - env[ENV_WZ]
    speed = math.sqrt(ux * ux + uy * uy + uz * uz)
    if aero_kind != AERO_NONE and speed > 0.0:
        rho, a, _t, _p = atmosphere_state(environment.atm_params, environment.atm_layers,
                                          env[ENV_START_ALT] + y[IZ])
        if aero_kind == AERO_CONSTANT:
            k = -0.5 * rho * speed * cd * area
            fx = k * ux
            fy = k * uy
            fz = k * uz
        else:
            s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
            c00 = 1.0 - s * (qy * qy + qz * qz)
            c01 = s * (qx * qy - qw * qz)
            c02 = s * (qx * qz + qw * qy)
            c10 = s * (qx * qy + qw * qz)
            c11 = 1.0 - s * (qx * qx + qz * qz)
            c12 = s * (qy * qz - qw * qx)
            c20 = s * (qx * qz - qw * qy)
            c21 = s * (qy * qz + qw * qx)
            c22 = 1.0 - s * (qx * qx + qy * qy)
            # Body components of the relative wind: d_b = C^T v_rel.
            dx = c00 * ux + c10 * uy + c20 * uz
            dy = c01 * ux + c11 * uy + c21 * uz
            dz = c02 * ux + c12 * uy + c22 * uz
            if aero_kind == AERO_LINEAR:
                # Analytic field: C_F = A u, C_M = B u with u the unit flight direction;
                # coef[0, 0, i] holds row i of [A | B].
                inv_u = 1.0 / speed
                for kk in range(3):
                    cbuf[kk] = (coef[0, 0, kk, 0] * dx + coef[0, 0, kk, 1] * dy
                                + coef[0, 0, kk, 2] * dz) * inv_u
                    cbuf[3 + kk] = (coef[0, 0, kk, 3] * dx + coef[0, 0, kk, 4] * dy
                                    + coef[0, 0, kk, 5] * dz) * inv_u
            else:
                clamped = interp_coefficients(coef, aero.mach_grid, aero.alpha0, aero.dalpha, aero.beta0,
                                              aero.dbeta, dx, dy, dz, speed / a, cbuf)
            if use_damping:
                f = length / speed
                wp = p * f
                wq = q * f
                wr = r * f
                for kk in range(6):
                    cbuf[kk] += (cbuf[6 + 3 * kk] * wp + cbuf[7 + 3 * kk] * wq
                                 + cbuf[8 + 3 * kk] * wr)
            qa = 0.5 * rho * speed * speed * area
            fbx = qa * cbuf[0]
            fby = qa * cbuf[1]
            fbz = qa * cbuf[2]
            qal = qa * length
            mx = qal * cbuf[3]
            my = qal * cbuf[4]
            mz = qal * cbuf[5]
            fx = c00 * fbx + c01 * fby + c02 * fbz
            fy = c10 * fbx + c11 * fby + c12 * fbz
            fz = c20 * fbx + c21 * fby + c22 * fbz
    inv_m = 1.0 / mass
    out[IVX] = fx * inv_m
    out[IVY] = fy * inv_m
    out[IVZ] = fz * inv_m
    if env[ENV_GRAVITY] != 0.0:
        out[IVZ] -= GRAVITY_M_S2
    # Euler's equation in body axes with the full tensor.
    lx = inertia[0, 0] * p + inertia[0, 1] * q + inertia[0, 2] * r
    ly = inertia[1, 0] * p + inertia[1, 1] * q + inertia[1, 2] * r
    lz = inertia[2, 0] * p + inertia[2, 1] * q + inertia[2, 2] * r
    rx = mx - (q * lz - r * ly)
    ry = my - (r * lx - p * lz)
    rz = mz - (p * ly - q * lx)
    out[IP] = inv_inertia[0, 0] * rx + inv_inertia[0, 1] * ry + inv_inertia[0, 2] * rz
    out[IQ] = inv_inertia[1, 0] * rx + inv_inertia[1, 1] * ry + inv_inertia[1, 2] * rz
    out[IR] = inv_inertia[2, 0] * rx + inv_inertia[2, 1] * ry + inv_inertia[2, 2] * rz
    return clamped


@nb.njit(**_LEAF)
def _normalise_quaternion(y):
    n = math.sqrt(y[IQW] ** 2 + y[IQX] ** 2 + y[IQY] ** 2 + y[IQZ] ** 2)
    inv = 1.0 / n
    y[IQW] *= inv
    y[IQX] *= inv
    y[IQY] *= inv
    y[IQZ] *= inv
    return inv


@nb.njit(**_LEAF)
def _interpolate(method, theta, h, y0, y1, f0, f1, k1, k2, k3, k4, k5, k6, k7, out):
    """State at ``t0 + theta h`` on the step's interpolant, quaternion normalised."""
    if method == METHOD_RK4:
        s = theta
        s2 = s * s
        s3 = s2 * s
        h00 = 2.0 * s3 - 3.0 * s2 + 1.0
        h10 = (s3 - 2.0 * s2 + s) * h
        h01 = -2.0 * s3 + 3.0 * s2
        h11 = (s3 - s2) * h
        for c in range(STATE_SIZE):
            out[c] = h00 * y0[c] + h10 * f0[c] + h01 * y1[c] + h11 * f1[c]
    else:
        ht = h * theta
        w1 = ht * (_P10 + theta * (_P11 + theta * (_P12 + theta * _P13)))
        w3 = ht * theta * (_P31 + theta * (_P32 + theta * _P33))
        w4 = ht * theta * (_P41 + theta * (_P42 + theta * _P43))
        w5 = ht * theta * (_P51 + theta * (_P52 + theta * _P53))
        w6 = ht * theta * (_P61 + theta * (_P62 + theta * _P63))
        w7 = ht * theta * (_P71 + theta * (_P72 + theta * _P73))
        for c in range(STATE_SIZE):
            out[c] = (y0[c] + w1 * k1[c] + w3 * k3[c] + w4 * k4[c] + w5 * k5[c] + w6 * k6[c]
                      + w7 * k7[c])
    _normalise_quaternion(out)


@nb.njit(**_LEAF)
def _event_value(kind, threshold, t, y, start_alt):
    """Event function, positive while running, <= 0 once the event is reached."""
    if kind == 0:
        return y[IVX] - threshold
    if kind == 1:
        return math.sqrt(y[IVX] ** 2 + y[IVY] ** 2 + y[IVZ] ** 2) - threshold
    if kind == 2:
        return threshold - y[IX]
    if kind == 3:
        return start_alt + y[IZ]
    if kind == 4:
        return threshold - t
    if kind == EVENT_RANGE:
        return threshold - math.sqrt(y[IX] ** 2 + y[IY] ** 2 + y[IZ] ** 2)
    # Station: passed once x >= station.
    return threshold - y[IX]


@nb.njit(**_LEAF)
def _locate(kind, threshold, lo, hi, glo, ghi, t0, h, start_alt, method, y0, y1, f0, f1,
            k1, k2, k3, k4, k5, k6, k7, ybuf, theta_tol, max_iter):
    """Illinois root of the event function on the interpolant, with ``glo > 0 >= ghi``."""
    side = 0
    for _ in range(max_iter):
        if hi - lo <= theta_tol:
            break
        den = ghi - glo
        th = 0.5 * (lo + hi)
        if den != 0.0:
            th = hi - ghi * (hi - lo) / den
            if not (lo < th < hi):
                th = 0.5 * (lo + hi)
        _interpolate(method, th, h, y0, y1, f0, f1, k1, k2, k3, k4, k5, k6, k7, ybuf)
        g = _event_value(kind, threshold, t0 + th * h, ybuf, start_alt)
        if g <= 0.0:
            hi = th
            ghi = g
            if side == -1:
                glo *= 0.5
            side = -1
            if g == 0.0:
                break
        else:
            lo = th
            glo = g
            if side == 1:
                ghi *= 0.5
            side = 1
    return hi


@nb.njit(**_LEAF)
def _crossing(kind, threshold, g_end, theta_end, t0, h, start_alt, method, y0, y1, f0, f1,
              k1, k2, k3, k4, k5, k6, k7, ybuf, theta_tol, max_iter):
    """Where in the step ``[0, theta_end]`` a drift station or range sphere (event ``kind`` at
    ``threshold``, event value ``g_end <= 0`` at ``theta_end``) is passed: 0 when it is already
    passed at the step's start, else the located root. ``ybuf`` gets the state there."""
    g0 = _event_value(kind, threshold, t0, y0, start_alt)
    th = 0.0
    if g0 > 0.0:
        th = _locate(kind, threshold, 0.0, theta_end, g0, g_end, t0, h, start_alt, method, y0, y1, f0, f1,
                     k1, k2, k3, k4, k5, k6, k7, ybuf, theta_tol, max_iter)
    _interpolate(method, th, h, y0, y1, f0, f1, k1, k2, k3, k4, k5, k6, k7, ybuf)
    return th


@nb.njit(**_LEAF)
def _record_station(st_out, i, j, t, y):
    st_out[i, j, ST_DRIFT] = math.sqrt(y[IY] ** 2 + y[IZ] ** 2)
    st_out[i, j, ST_SPEED] = math.sqrt(y[IVX] ** 2 + y[IVY] ** 2 + y[IVZ] ** 2)
    st_out[i, j, ST_OMEGA] = math.sqrt(y[IP] ** 2 + y[IQ] ** 2 + y[IR] ** 2)
    st_out[i, j, ST_TIME] = t


@nb.njit(**_LEAF)
def _record_range(rs_out, i, j, t, y):
    rs_out[i, j, RS_TIME] = t
    rs_out[i, j, RS_SPEED] = math.sqrt(y[IVX] ** 2 + y[IVY] ** 2 + y[IVZ] ** 2)
    rs_out[i, j, RS_X] = y[IX]
    rs_out[i, j, RS_Y] = y[IY]
    rs_out[i, j, RS_Z] = y[IZ]
    rs_out[i, j, RS_VX] = y[IVX]
    rs_out[i, j, RS_VY] = y[IVY]
    rs_out[i, j, RS_VZ] = y[IVZ]
    rs_out[i, j, RS_OMEGA] = math.sqrt(y[IP] ** 2 + y[IQ] ** 2 + y[IR] ** 2)


@nb.njit(**_LEAF)
def rk4_step_size(y, length, dt_max, len_per_step, rad_per_step, wx, wy, wz):
    """The scaled RK4 step from the state ``y`` at the step's start: the smallest of ``dt_max``,
    ``len_per_step`` reference lengths at the airspeed and ``rad_per_step`` radians of rotation
    (a zero airspeed or rate gives an infinite bound). The lane kernel computes the same
    expressions in the same order, so both kernels take the same steps."""
    ux = y[IVX] - wx
    uy = y[IVY] - wy
    uz = y[IVZ] - wz
    speed = math.sqrt(ux * ux + uy * uy + uz * uz)
    om = math.sqrt(y[IP] * y[IP] + y[IQ] * y[IQ] + y[IR] * y[IR])
    a = len_per_step * length / speed
    b = rad_per_step / om
    h = dt_max
    h = a if a < h else h
    h = b if b < h else h
    return h


@nb.njit(**_LEAF)
def _record_history(hist, hist_count, i, t, y):
    k = hist_count[i]
    hist[i, k, 0] = t
    for c in range(STATE_SIZE):
        hist[i, k, 1 + c] = y[c]
    hist_count[i] = k + 1


@nb.njit(**_LEAF)
def _rms_error(y0, y1, err, rtol, atol):
    acc = 0.0
    for c in range(STATE_SIZE):
        sc = atol[c] + rtol[c] * max(abs(y0[c]), abs(y1[c]))
        e = err[c] / sc
        acc += e * e
    return math.sqrt(acc / STATE_SIZE)


@nb.njit(**_KERNEL)
def run_batch(state, members, aero, environment, integration):
    """Integrate every member whose ``state.status`` is RUNNING until it stops (or, with a
    history, until its history buffer is full: then it stays RUNNING and can be resumed).

    ``state`` : :class:`MemberState` (in/out), ``members`` : :class:`Members`, ``aero`` :
    :class:`Aero`, ``environment`` : :class:`Environment`, ``integration`` : :class:`Integration`.
    """
    y = state.y
    t = state.t
    f = state.f
    hcur = state.hcur
    err_old = state.err_old
    steps = state.steps
    rejected = state.rejected
    status = state.status
    fresh = state.fresh
    next_station = state.next_station
    clamps = state.clamps
    st_out = state.st_out
    hist = state.hist
    hist_count = state.hist_count
    next_range = state.next_range
    rs_out = state.rs_out
    mass = members.mass
    inertia = members.inertia
    inv_inertia = members.inv_inertia
    area = members.area
    length = members.length
    coef = aero.coef
    env = environment.env
    integ = integration.integ
    rtol = integration.rtol
    atol = integration.atol
    stops = integration.stops
    stations = integration.stations
    hist_every = integration.hist_every
    ranges = integration.ranges
    n = y.shape[0]
    nst = stations.shape[0]
    nrs = ranges.shape[0]
    ncoef = coef.shape[3]
    method = int(integ[INT_METHOD])
    theta_tol = integ[INT_THETA_TOL]
    max_iter = int(integ[INT_ROOT_ITER])
    beta = integ[INT_PI_BETA]
    max_steps = stops[STOPV_MAX_STEPS]
    start_alt = env[ENV_START_ALT]
    scaled = integ[INT_STEP_MODE] == STEP_SCALED
    dt_max = integ[INT_DT_MAX]
    len_per_step = integ[INT_LEN_PER_STEP]
    rad_per_step = integ[INT_RAD_PER_STEP]
    wx = env[ENV_WX]
    wy = env[ENV_WY]
    wz = env[ENV_WZ]
    cap = hist.shape[1]
    use_hist = hist_every > 0 and cap >= 2

    active = np.zeros(N_EVENTS, dtype=np.bool_)
    thresholds = np.zeros(N_EVENTS)
    for kind in range(N_EVENTS):
        if kind == 3:
            active[kind] = stops[STOPV_GROUND] != 0.0 and not math.isnan(stops[STOPV_GROUND])
        else:
            active[kind] = not math.isnan(stops[kind if kind < 3 else STOPV_TIME])
            thresholds[kind] = stops[kind if kind < 3 else STOPV_TIME]

    cbuf = np.zeros(ncoef)
    y0 = np.empty(STATE_SIZE)
    y1 = np.empty(STATE_SIZE)
    f0 = np.empty(STATE_SIZE)
    f1 = np.empty(STATE_SIZE)
    ytmp = np.empty(STATE_SIZE)
    ybuf = np.empty(STATE_SIZE)
    err = np.empty(STATE_SIZE)
    k1 = np.zeros(STATE_SIZE)
    k2 = np.zeros(STATE_SIZE)
    k3 = np.zeros(STATE_SIZE)
    k4 = np.zeros(STATE_SIZE)
    k5 = np.zeros(STATE_SIZE)
    k6 = np.zeros(STATE_SIZE)
    k7 = np.zeros(STATE_SIZE)

    for i in range(n):
        if status[i] != RUNNING:
            continue
        m_i = mass[i]
        I_i = inertia[i]
        Ii_i = inv_inertia[i]
        A_i = area[i]
        L_i = length[i]
        for c in range(STATE_SIZE):
            y0[c] = y[i, c]
        t0 = t[i]
        if fresh[i]:
            _normalise_quaternion(y0)
            clamps[i] += derivatives(y0, f0, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
            fresh[i] = 0
            if use_hist:
                _record_history(hist, hist_count, i, t0, y0)
            # Stations at or behind the start.
            while next_station[i] < nst and stations[next_station[i]] <= y0[IX]:
                if stations[next_station[i]] == y0[IX]:
                    _record_station(st_out, i, next_station[i], t0, y0)
                next_station[i] += 1
            r_start = math.sqrt(y0[IX] ** 2 + y0[IY] ** 2 + y0[IZ] ** 2)
            while next_range[i] < nrs and ranges[next_range[i]] <= r_start:
                if ranges[next_range[i]] == r_start:
                    _record_range(rs_out, i, next_range[i], t0, y0)
                next_range[i] += 1
            for kind in range(N_EVENTS):
                if not active[kind]:
                    continue
                g = _event_value(kind, thresholds[kind], t0, y0, start_alt)
                # A fragment launched from the ground (altitude exactly 0) going up has not
                # reached the ground yet; every other condition met exactly at the start stops it.
                if g < 0.0 or (g == 0.0 and (kind != 3 or y0[IVZ] <= 0.0)):
                    status[i] = kind + 1
                    break
            if method == METHOD_DOPRI5 and hcur[i] <= 0.0:
                # Initial step (Hairer, Norsett & Wanner, II.4).
                d0 = 0.0
                d1 = 0.0
                for c in range(STATE_SIZE):
                    sc = atol[c] + rtol[c] * abs(y0[c])
                    d0 += (y0[c] / sc) ** 2
                    d1 += (f0[c] / sc) ** 2
                d0 = math.sqrt(d0 / STATE_SIZE)
                d1 = math.sqrt(d1 / STATE_SIZE)
                h0 = 1e-6
                if d0 > 1e-5 and d1 > 1e-5:
                    h0 = 0.01 * d0 / d1
                h0 = min(h0, integ[INT_DT_MAX])
                for c in range(STATE_SIZE):
                    ytmp[c] = y0[c] + h0 * f0[c]
                derivatives(ytmp, f1, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                d2 = 0.0
                for c in range(STATE_SIZE):
                    sc = atol[c] + rtol[c] * abs(y0[c])
                    d2 += ((f1[c] - f0[c]) / sc) ** 2
                d2 = math.sqrt(d2 / STATE_SIZE) / h0
                dm = max(d1, d2)
                if dm <= 1e-15:
                    h1 = max(1e-6, h0 * 1e-3)
                else:
                    h1 = (0.01 / dm) ** 0.2
                hcur[i] = min(100.0 * h0, h1, integ[INT_DT_MAX])
                if integ[INT_DT_FIRST] > 0.0:
                    hcur[i] = integ[INT_DT_FIRST]
        else:
            for c in range(STATE_SIZE):
                f0[c] = f[i, c]

        while status[i] == RUNNING:
            if steps[i] >= max_steps:
                status[i] = STOP_MAX_STEPS
                break
            if use_hist and hist_count[i] >= cap - 1:
                break  # pause: the caller empties the buffer and resumes
            # ---------------------------------------------------------------- one step
            if method == METHOD_RK4:
                h = integ[INT_DT]
                if scaled:
                    h = rk4_step_size(y0, L_i, dt_max, len_per_step, rad_per_step, wx, wy, wz)
                for c in range(STATE_SIZE):
                    k1[c] = f0[c]
                    ytmp[c] = y0[c] + 0.5 * h * f0[c]
                clamps[i] += derivatives(ytmp, k2, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                for c in range(STATE_SIZE):
                    ytmp[c] = y0[c] + 0.5 * h * k2[c]
                clamps[i] += derivatives(ytmp, k3, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                for c in range(STATE_SIZE):
                    ytmp[c] = y0[c] + h * k3[c]
                clamps[i] += derivatives(ytmp, k4, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                for c in range(STATE_SIZE):
                    y1[c] = y0[c] + h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c])
                _normalise_quaternion(y1)
                clamps[i] += derivatives(y1, f1, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
            else:
                h = hcur[i]
                accepted = False
                had_reject = False
                while not accepted:
                    if h < integ[INT_MIN_STEP]:
                        status[i] = STOP_FAILED
                        break
                    for c in range(STATE_SIZE):
                        k1[c] = f0[c]
                        ytmp[c] = y0[c] + h * _A21 * f0[c]
                    clamps[i] += derivatives(ytmp, k2, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                    for c in range(STATE_SIZE):
                        ytmp[c] = y0[c] + h * (_A31 * k1[c] + _A32 * k2[c])
                    clamps[i] += derivatives(ytmp, k3, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                    for c in range(STATE_SIZE):
                        ytmp[c] = y0[c] + h * (_A41 * k1[c] + _A42 * k2[c] + _A43 * k3[c])
                    clamps[i] += derivatives(ytmp, k4, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                    for c in range(STATE_SIZE):
                        ytmp[c] = y0[c] + h * (_A51 * k1[c] + _A52 * k2[c] + _A53 * k3[c]
                                               + _A54 * k4[c])
                    clamps[i] += derivatives(ytmp, k5, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                    for c in range(STATE_SIZE):
                        ytmp[c] = y0[c] + h * (_A61 * k1[c] + _A62 * k2[c] + _A63 * k3[c]
                                               + _A64 * k4[c] + _A65 * k5[c])
                    clamps[i] += derivatives(ytmp, k6, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                    for c in range(STATE_SIZE):
                        y1[c] = y0[c] + h * (_B1 * k1[c] + _B3 * k3[c] + _B4 * k4[c]
                                             + _B5 * k5[c] + _B6 * k6[c])
                    clamps[i] += derivatives(y1, k7, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                    for c in range(STATE_SIZE):
                        err[c] = h * (_E1 * k1[c] + _E3 * k3[c] + _E4 * k4[c]
                                      + _E5 * k5[c] + _E6 * k6[c] + _E7 * k7[c])
                    en = _rms_error(y0, y1, err, rtol, atol)
                    finite = True
                    for c in range(STATE_SIZE):
                        if not math.isfinite(y1[c]):
                            finite = False
                    if finite and math.isfinite(en) and en <= 1.0:
                        accepted = True
                        # PI step control (Gustafsson; Hairer's DOPRI5 with beta = 0.04): the
                        # previous error damps the step-size oscillation that the table's kinks
                        # would otherwise cause.
                        e = max(en, 1e-10)
                        fac = integ[INT_SAFETY] * e ** -(0.2 - 0.75 * beta) * err_old[i] ** beta
                        fac = min(integ[INT_MAX_FACTOR], max(integ[INT_MIN_FACTOR], fac))
                        if had_reject:
                            fac = min(fac, 1.0)
                        err_old[i] = max(en, 1e-4)
                        hcur[i] = min(h * fac, integ[INT_DT_MAX])
                    else:
                        rejected[i] += 1
                        had_reject = True
                        if finite and math.isfinite(en):
                            fac = max(integ[INT_MIN_FACTOR], integ[INT_SAFETY] * en ** -(0.2 - 0.75 * beta))
                        else:
                            fac = integ[INT_MIN_FACTOR]
                        h = h * fac
                if status[i] != RUNNING:
                    break
                for c in range(STATE_SIZE):
                    f1[c] = k7[c]
                inv = _normalise_quaternion(y1)
                # FSAL after the projection: loads are norm-independent, dq/dt is linear in q.
                f1[IQW] *= inv
                f1[IQX] *= inv
                f1[IQY] *= inv
                f1[IQZ] *= inv

            finite = True
            for c in range(STATE_SIZE):
                if not (math.isfinite(y1[c]) and math.isfinite(f1[c])):
                    finite = False
            if not finite:
                status[i] = STOP_FAILED
                break
            t1 = t0 + h
            # ---------------------------------------------------------------- events
            theta_end = 1.0
            hit = -1
            for kind in range(N_EVENTS):
                if not active[kind]:
                    continue
                g1 = _event_value(kind, thresholds[kind], t1, y1, start_alt)
                if g1 <= 0.0:
                    g0 = _event_value(kind, thresholds[kind], t0, y0, start_alt)
                    th = _locate(kind, thresholds[kind], 0.0, 1.0, g0, g1, t0, h, start_alt, method,
                                 y0, y1, f0, f1, k1, k2, k3, k4, k5, k6, k7, ybuf, theta_tol, max_iter)
                    if th < theta_end or hit < 0:
                        theta_end = th
                        hit = kind
            if hit >= 0:
                _interpolate(method, theta_end, h, y0, y1, f0, f1, k1, k2, k3, k4, k5, k6, k7, ytmp)
                x_end = ytmp[IX]
            else:
                x_end = y1[IX]
            while next_station[i] < nst and stations[next_station[i]] <= x_end:
                j = next_station[i]
                th = _crossing(EVENT_STATION, stations[j], stations[j] - x_end, theta_end, t0, h,
                               start_alt, method, y0, y1, f0, f1, k1, k2, k3, k4, k5, k6, k7, ybuf,
                               theta_tol, max_iter)
                _record_station(st_out, i, j, t0 + th * h, ybuf)
                next_station[i] += 1
            if nrs > 0:
                if hit >= 0:
                    r_end = math.sqrt(ytmp[IX] ** 2 + ytmp[IY] ** 2 + ytmp[IZ] ** 2)
                else:
                    r_end = math.sqrt(y1[IX] ** 2 + y1[IY] ** 2 + y1[IZ] ** 2)
                while next_range[i] < nrs and ranges[next_range[i]] <= r_end:
                    j = next_range[i]
                    th = _crossing(EVENT_RANGE, ranges[j], ranges[j] - r_end, theta_end, t0, h,
                                   start_alt, method, y0, y1, f0, f1, k1, k2, k3, k4, k5, k6, k7, ybuf,
                                   theta_tol, max_iter)
                    _record_range(rs_out, i, j, t0 + th * h, ybuf)
                    next_range[i] += 1
            steps[i] += 1
            if hit >= 0:
                t0 = t0 + theta_end * h
                for c in range(STATE_SIZE):
                    y0[c] = ytmp[c]
                clamps[i] += derivatives(y0, f0, m_i, I_i, Ii_i, A_i, L_i, aero, cbuf, environment)
                status[i] = hit + 1
                break
            t0 = t1
            for c in range(STATE_SIZE):
                y0[c] = y1[c]
                f0[c] = f1[c]
            if use_hist and steps[i] % hist_every == 0:
                _record_history(hist, hist_count, i, t0, y0)

        # Store the member's state (final, or paused).
        for c in range(STATE_SIZE):
            y[i, c] = y0[c]
            f[i, c] = f0[c]
        t[i] = t0
        if status[i] != RUNNING and use_hist:
            k = hist_count[i]
            if k == 0 or hist[i, k - 1, 0] != t0:
                _record_history(hist, hist_count, i, t0, y0)
    return 0
