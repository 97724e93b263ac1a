"""Batched-lane RK4 kernel: K trajectories advance together in structure-of-arrays form.

The scalar kernel (:func:`fragmodel.flight.kernels.run_batch`) integrates one member at a time;
each derivative waits on the one before (two atan2, a sqrt, the table's cell index chain, the
corner reads), so the core has little to overlap. Here ``K`` members ("lanes") advance together:
the state is a ``(13, KS)`` array stored flat (row ``c`` of lane ``l`` at ``c * KS + l``, ``KS`` a
compile-time constant), and every RK4 stage is a few branch-free loops over the lanes that LLVM
turns into AVX2/AVX-512 code. The two atan2 per
derivative are :func:`fragmodel.aero.interp.atan2`, arithmetic and selects only, so their loop
vectorises too (libm's atan2, an opaque call, was half of this kernel's time); the standard
atmosphere's exp/pow stay scalar libm calls in a loop of their own.

Same results as the scalar kernel, bit for bit: every floating-point operation of
:func:`~fragmodel.flight.kernels.derivatives` and of the RK4 step is done in the same order with
the same operands (no fused multiply-add, no reassociation, divisions kept as divisions: a
precomputed reciprocal would change the last bit, so only values the scalar kernel recomputes
identically, such as ``1 / mass``, are precomputed). The table is padded with one extra alpha
column (a copy of the first), so the wrap-around ``(ia + 1) % na`` is a plain ``ia + 1``; the
cell index ``floor(fa) % na`` is computed with two selects, exact for the fa range of every table
whose first alpha lies in (-3 pi, pi] (:func:`lane_support` checks it). Events, stops and drift
stations are located per lane with the scalar kernel's own routines (``_locate``,
``_interpolate``, ``_record_station``), and a member's start (quaternion normalisation, first
derivative, stations behind the start, conditions met at the start) and its final derivative are
the scalar kernel's functions too. A lane whose member stops is refilled at once with the next
member; when the queue is empty the remaining lanes are compacted, so the loops run over the
active lanes only (masked tail). A member's arithmetic never depends on the other lanes: a member
flown alone gives the bits it gets in a batch.

Not laned (:func:`lane_support` says why; :func:`fragmodel.flight.fly_batch` then uses the scalar
kernel for that batch and records it in ``BatchResult.kernel`` / ``kernel_note``): the adaptive
Dormand-Prince integrator (per-member step sizes and rejections) and tables whose first alpha
is outside (-3 pi, pi] (none that :class:`~fragmodel.aero.table.CoefficientTable` accepts). History
points are recorded per lane into one growing buffer (rows tagged with the member), the same
points as the scalar kernel's.

The scaled RK4 step (``IntegratorConfig.step = "scaled"``) gives every lane its own step, from
:func:`fragmodel.flight.kernels.rk4_step_size`'s expressions evaluated in a lane loop
(:func:`_lane_step_size`); the stages then take per-lane step arrays (:func:`_stage_lanes`,
:func:`_combine_lanes`). The fixed step keeps the scalar-step loops. Range spheres
(``FlightConfig.range_stations_m``) are screened like the drift stations, on ``|r|^2`` against a
threshold a little below ``R^2`` (so that no crossing the scalar kernel sees is missed), and
located per lane with the scalar kernel's routines.

Vectorisation needs LLVM to know that the arrays do not overlap (a gather from the table next to a
store cannot be checked at run time). Numba has the switch (``Flags.noalias``, used by its parfor
gufuncs) but no decorator option for it; :func:`_enable_noalias_option` adds the option mapping to
numba's CPU target options; within one array, rows a constant ``KS`` apart are what lets LLVM
prove that a loop touching many rows has no overlap (see ``KS``). If the option is impossible
(another numba version), the kernel compiles
without it: still correct, slower; ``NOALIAS`` says which, and ``tests/flight/test_lanes.py``'s
speed-ratio test fails when the lanes are not at least 2x the scalar kernel.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from fragmodel.aero.interp import atan2
from fragmodel.flight import kernels as K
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

__all__ = ["DEFAULT_LANES", "MAX_LANES", "NOALIAS", "lane_support", "pad_table", "run_lanes"]

DEFAULT_LANES = 32  # chosen by bench/bench_lanes.py --lanes-sweep (docs/benchmarks.md, issue 13)
# Every lane array is a flat (rows * KS) array, row r of lane l at r * KS + l, with the row stride
# KS a compile-time constant: LLVM then sees rows a constant distance apart and vectorises a loop
# that touches many rows of one array (with a 2-D array's run-time row stride it needs an overlap
# check per pair of rows and gives up beyond its threshold: the merged table loop stayed scalar),
# and every row address is a base register plus a constant. KS = 32 = DEFAULT_LANES (64, flown in
# 64 lanes, was no faster: docs/benchmarks.md). A request for more lanes than KS flies in KS lanes;
# the results do not depend on the lane count.
KS = 32
MAX_LANES = KS


def _enable_noalias_option() -> bool:
    """Expose numba's ``Flags.noalias`` as a ``noalias=`` decorator option (CPU target)."""
    try:
        from numba.core import cpu, options

        if not hasattr(cpu.CPUTargetOptions, "noalias"):
            cpu.CPUTargetOptions.noalias = options.TargetOptions.Mapping("noalias")
        return True
    except Exception:  # pragma: no cover - another numba layout: compile without it
        return False


NOALIAS = _enable_noalias_option()


# Lane leaves: no numba runtime (they allocate nothing), array arguments declared not to overlap.
_LANE_LEAF = dict(cache=True, nogil=True, error_model="numpy", _nrt=False)
if NOALIAS:
    _LANE_LEAF["noalias"] = True
_DRIVER = dict(cache=True, nogil=True, error_model="numpy")

# Rows of the per-lane parameter array P (NPAR * KS, flat like every lane array).
P_INV_M, P_AREA, P_LEN = 0, 1, 2
P_I = 3  # 9 rows, inertia row-major
P_II = 12  # 9 rows, inverse inertia row-major
NPAR = 21

# Rows of the float scratch array S (NS * KS) written by one derivative evaluation.
S_UX, S_UY, S_UZ, S_SPEED = 0, 1, 2, 3
S_C = 4  # 9 rows, rotation matrix body -> inertial, row-major
S_DX, S_DY, S_DZ = 13, 14, 15
S_RHO, S_A, S_ALPHA, S_BETA = 16, 17, 18, 19
S_W00, S_W10, S_W01, S_W11, S_TM = 20, 21, 22, 23, 24
S_MACH = 25
S_MLO, S_MHI = 26, 27  # the lanes' Mach interval ends, mach_grid[im] and mach_grid[im + 1] (kept)
# The table offset of the lanes' cell corner 00 at Mach level im, and im (kept between
# derivatives, see _lane_mach), as integer-valued doubles
S_BASE, S_IM = 28, 29
NS = 30


def lane_support(config, aero) -> str | None:
    """None when the batch can be flown in lanes, else the reason it cannot (a sentence).

    ``config`` is a :class:`fragmodel.flight.FlightConfig`, ``aero`` the model's
    :class:`fragmodel.flight.kernels.Aero` arrays (:func:`fragmodel.flight.marshal.aero_arrays`).
    """
    if config.integrator.method != "rk4":
        return (f"integrator method {config.integrator.method!r} is not laned (per-member adaptive "
                "steps and rejections); the scalar kernel flies it")
    kind, coef, a0, da = aero.kind, aero.coef, aero.alpha0, aero.dalpha
    if kind == K.AERO_TABLE:
        na = coef.shape[1]
        lo = math.floor((-math.pi - a0) / da)
        hi = math.floor((math.pi - a0) / da)
        if lo < -na or hi >= 2 * na:
            return (f"the table's first alpha {math.degrees(a0):.6g} deg is outside (-540, 180] deg; the "
                    "scalar kernel flies it")
        if coef.shape[2] < 2:
            return "the table has fewer than 2 beta rows; the scalar kernel flies it"
    return None


def pad_table(coef: np.ndarray) -> np.ndarray:
    """Flat copy of a (nm, na, nb, nc) table with alpha column 0 repeated as column na."""
    c = np.ascontiguousarray(coef, dtype=np.float64)
    return np.ascontiguousarray(np.concatenate([c, c[:, :1]], axis=1)).reshape(-1)


# ----------------------------------------------------------------------------- lane derivative

@nb.njit(**_LANE_LEAF)
def _lane_front(Y, S, w, env):
    """Relative wind, speed, rotation matrix and body-axis flight direction of every lane."""
    wx = env[K.ENV_WX]
    wy = env[K.ENV_WY]
    wz = env[K.ENV_WZ]
    for l in range(w):
        qw = Y[IQW * KS + l]
        qx = Y[IQX * KS + l]
        qy = Y[IQY * KS + l]
        qz = Y[IQZ * KS + l]
        ux = Y[IVX * KS + l] - wx
        uy = Y[IVY * KS + l] - wy
        uz = Y[IVZ * KS + l] - wz
        S[S_UX * KS + l] = ux
        S[S_UY * KS + l] = uy
        S[S_UZ * KS + l] = uz
        S[S_SPEED * KS + l] = math.sqrt(ux * ux + uy * uy + uz * uz)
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
        S[(S_C + 0) * KS + l] = c00
        S[(S_C + 1) * KS + l] = c01
        S[(S_C + 2) * KS + l] = c02
        S[(S_C + 3) * KS + l] = c10
        S[(S_C + 4) * KS + l] = c11
        S[(S_C + 5) * KS + l] = c12
        S[(S_C + 6) * KS + l] = c20
        S[(S_C + 7) * KS + l] = c21
        S[(S_C + 8) * KS + l] = c22
        S[S_DX * KS + l] = c00 * ux + c10 * uy + c20 * uz
        S[S_DY * KS + l] = c01 * ux + c11 * uy + c21 * uz
        S[S_DZ * KS + l] = c02 * ux + c12 * uy + c22 * uz


@nb.njit(**_LANE_LEAF)
def _lane_atmosphere(Y, S, w, env, atm_params, atm_layers):
    start_alt = env[K.ENV_START_ALT]
    for l in range(w):
        rho, a, _t, _p = K.atmosphere_state(atm_params, atm_layers, start_alt + Y[IZ * KS + l])
        S[S_RHO * KS + l] = rho
        S[S_A * KS + l] = a


@nb.njit(**_LANE_LEAF)
def _lane_fill(S, w, row, value):
    for l in range(w):
        S[row * KS + l] = value


@nb.njit(**_LANE_LEAF)
def _lane_table_front(Y, S, CL, w, env, mach_grid, alpha0, dalpha, beta0, dbeta, na1, nbeta, nc):
    """Everything of a table lookup up to the cell, in three loops over the lanes: relative wind,
    speed, rotation matrix and body-axis direction; the flow angles (the table lookup's
    branch-free atan2); cell index and bilinear weights (interp_coefficients' order), Mach number
    and the clamp count (the Mach interval is :func:`_lane_mach`'s). One loop for all of it was
    slower (its body too long for iterations to overlap); the angles in their own loop, with their
    two chains of divisions, measured 1.04x over angles and cell in one loop on a Zen 3 host
    (docs/benchmarks.md; on the Zen 4 host three loops had measured the same as two)."""
    wx = env[K.ENV_WX]
    wy = env[K.ENV_WY]
    wz = env[K.ENV_WZ]
    nm = mach_grid.shape[0]
    na = na1 - 1
    m0 = mach_grid[0]
    mlast = mach_grid[nm - 1]
    multi = nm > 1
    naf = float(na)
    nbf = float(nbeta)
    ncf = float(nc)
    for l in range(w):
        qw = Y[IQW * KS + l]
        qx = Y[IQX * KS + l]
        qy = Y[IQY * KS + l]
        qz = Y[IQZ * KS + l]
        ux = Y[IVX * KS + l] - wx
        uy = Y[IVY * KS + l] - wy
        uz = Y[IVZ * KS + l] - wz
        speed = math.sqrt(ux * ux + uy * uy + uz * uz)
        S[S_SPEED * KS + l] = speed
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
        S[(S_C + 0) * KS + l] = c00
        S[(S_C + 1) * KS + l] = c01
        S[(S_C + 2) * KS + l] = c02
        S[(S_C + 3) * KS + l] = c10
        S[(S_C + 4) * KS + l] = c11
        S[(S_C + 5) * KS + l] = c12
        S[(S_C + 6) * KS + l] = c20
        S[(S_C + 7) * KS + l] = c21
        S[(S_C + 8) * KS + l] = c22
        S[S_DX * KS + l] = c00 * ux + c10 * uy + c20 * uz
        S[S_DY * KS + l] = c01 * ux + c11 * uy + c21 * uz
        S[S_DZ * KS + l] = c02 * ux + c12 * uy + c22 * uz
    for l in range(w):
        dx = S[S_DX * KS + l]
        dy = S[S_DY * KS + l]
        dz = S[S_DZ * KS + l]
        S[S_BETA * KS + l] = atan2(dy, math.sqrt(dx * dx + dz * dz))
        S[S_ALPHA * KS + l] = atan2(dz, dx)
    for l in range(w):
        speed = S[S_SPEED * KS + l]
        beta = S[S_BETA * KS + l]
        alpha = S[S_ALPHA * KS + l]
        # The cell indices stay integer-valued doubles: fa - floor(fa) is the scalar kernel's
        # fa - ia exactly, and AVX2 has no packed double <-> int64 conversion or int64 multiply
        # (with int64 indices this loop converted each lane in scalar code).
        fa = (alpha - alpha0) / dalpha
        ia = np.floor(fa)
        ta = fa - ia
        # floor(fa) % na, exact for floor(fa) in [-na, 2 na) (lane_support checks the range)
        ia = ia - naf if ia >= naf else ia
        ia = ia + naf if ia < 0.0 else ia
        # memory safety for a non-finite direction only (a NaN fails both tests: index 0)
        ia = ia if ia >= 0.0 else 0.0
        ia = ia if ia <= naf - 1.0 else naf - 1.0
        fb = (beta - beta0) / dbeta
        ib = np.floor(fb)
        ib = ib if ib >= 0.0 else 0.0
        ib = ib if ib <= nbf - 2.0 else nbf - 2.0
        tb = fb - ib
        tb = min(max(tb, 0.0), 1.0)
        S[S_W00 * KS + l] = (1.0 - ta) * (1.0 - tb)
        S[S_W10 * KS + l] = ta * (1.0 - tb)
        S[S_W01 * KS + l] = (1.0 - ta) * tb
        S[S_W11 * KS + l] = ta * tb
        S[S_BASE * KS + l] = (ia * nbf + ib) * ncf
        mach = speed / S[S_A * KS + l]
        S[S_MACH * KS + l] = mach
        clamped = multi & ((mach < m0) | (mach > mlast))
        CL[l] += 1 if (clamped & (speed > 0.0)) else 0


@nb.njit(inline="always", **_LANE_LEAF)
def _interval_holds(S, l, top):
    """Whether lane l's kept Mach interval S_IM is still #{j in 1..nm-2 : mach > grid[j]}."""
    mach = S[S_MACH * KS + l]
    im = S[S_IM * KS + l]
    return ((im == 0.0) | (S[S_MLO * KS + l] < mach)) & ((im == top) | (not (S[S_MHI * KS + l] < mach)))


@nb.njit(**_LANE_LEAF)
def _lane_mach(S, w, mach_grid, na1, nbeta, nc):
    """Mach interval and weight of every lane (tables with 2+ Mach values): im = #{j in 1..nm-2 :
    mach > grid[j]} (the scalar kernel's while loop), then interp_coefficients' tm and clamping.

    Each lane keeps its last interval (S_IM and its ends S_MLO = grid[im], S_MHI = grid[im + 1];
    the Mach number moves slowly, so it rarely changes): one vector pass checks that the count is
    still im (mach > grid[im] unless im = 0, not mach > grid[im + 1] unless im = nm - 2; a NaN
    fails the first test unless im = 0, as it counts 0), and only lanes whose check fails count
    again. Any consistent (im, ends) triple is a valid start: a lane moved or refilled keeps the
    one it finds. Formerly nm - 2 passes over the lanes per derivative (10 for a 12-Mach table)."""
    nm = mach_grid.shape[0]
    m0 = mach_grid[0]
    mlast = mach_grid[nm - 1]
    top = nm - 2.0
    bad = 0
    for l in range(w):
        bad += 0 if _interval_holds(S, l, top) else 1
    if bad:
        for l in range(w):
            if _interval_holds(S, l, top):
                continue
            mach = S[S_MACH * KS + l]
            k = 0
            for j in range(1, nm - 1):
                k += 1 if mach > mach_grid[j] else 0
            S[S_IM * KS + l] = float(k)
            S[S_MLO * KS + l] = mach_grid[k]
            S[S_MHI * KS + l] = mach_grid[k + 1]
    dm = float(na1 * nbeta * nc)
    for l in range(w):
        mach = S[S_MACH * KS + l]
        im = S[S_IM * KS + l]
        lo = S[S_MLO * KS + l]
        tm = (mach - lo) / (S[S_MHI * KS + l] - lo)
        low = mach <= m0
        high = mach >= mlast
        im = 0.0 if low else (nm - 2.0 if high else im)
        tm = 0.0 if low else (1.0 if high else tm)
        S[S_TM * KS + l] = tm
        S[S_BASE * KS + l] += im * dm


@nb.njit(**_LANE_LEAF)
def _lane_corners(S, CC, CBASE, w, coefp, nm, na1, nbeta, nc):
    """Per-lane cache of the current cell's corner values: CC[(8 c + k) * KS + l] holds corner k
    (00, 10, 01, 11 at Mach level im, then at im + 1) of column c for the cell CBASE[l]. A lane
    reloads only when its cell changed (a small fraction of stages: the flow direction moves by
    a fraction of a degree per step)."""
    # unsigned offsets: the table index needs no negative-index wrap-around code
    da = np.uint64(nbeta * nc)
    db = np.uint64(nc)
    dm = np.uint64(na1 * nbeta * nc)
    for l in range(w):
        b = S[S_BASE * KS + l]
        if b == CBASE[l]:
            continue
        CBASE[l] = b
        bu = np.uint64(b)
        for c in range(nc):
            bc = bu + np.uint64(c)
            CC[(8 * c) * KS + l] = coefp[bc]
            CC[(8 * c + 1) * KS + l] = coefp[bc + da]
            CC[(8 * c + 2) * KS + l] = coefp[bc + db]
            CC[(8 * c + 3) * KS + l] = coefp[bc + da + db]
            if nm > 1:
                bc += dm
                CC[(8 * c + 4) * KS + l] = coefp[bc]
                CC[(8 * c + 5) * KS + l] = coefp[bc + da]
                CC[(8 * c + 6) * KS + l] = coefp[bc + db]
                CC[(8 * c + 7) * KS + l] = coefp[bc + da + db]


@nb.njit(**_LANE_LEAF)
def _lane_gather(S, CC, CB, w, nm, ncols):
    """Bilinear (alpha, beta) x linear Mach interpolation of ``ncols`` columns into CB, from
    the corner cache (interp_coefficients' operation order)."""
    for c in range(ncols):
        r = 8 * c
        if nm > 1:
            for l in range(w):
                w00 = S[S_W00 * KS + l]
                w10 = S[S_W10 * KS + l]
                w01 = S[S_W01 * KS + l]
                w11 = S[S_W11 * KS + l]
                v = (w00 * CC[r * KS + l] + w10 * CC[(r + 1) * KS + l] + w01 * CC[(r + 2) * KS + l]
                     + w11 * CC[(r + 3) * KS + l])
                v2 = (w00 * CC[(r + 4) * KS + l] + w10 * CC[(r + 5) * KS + l] + w01 * CC[(r + 6) * KS + l]
                      + w11 * CC[(r + 7) * KS + l])
                tm = S[S_TM * KS + l]
                vb = (1.0 - tm) * v + tm * v2
                CB[c * KS + l] = vb if tm > 0.0 else v
        else:
            for l in range(w):
                CB[c * KS + l] = (S[S_W00 * KS + l] * CC[r * KS + l]
                                  + S[S_W10 * KS + l] * CC[(r + 1) * KS + l]
                                  + S[S_W01 * KS + l] * CC[(r + 2) * KS + l]
                                  + S[S_W11 * KS + l] * CC[(r + 3) * KS + l])


@nb.njit(**_LANE_LEAF)
def _lane_linear(S, CB, w, coef):
    for kk in range(3):
        a0 = coef[0, 0, kk, 0]
        a1 = coef[0, 0, kk, 1]
        a2 = coef[0, 0, kk, 2]
        b0 = coef[0, 0, kk, 3]
        b1 = coef[0, 0, kk, 4]
        b2 = coef[0, 0, kk, 5]
        for l in range(w):
            dx = S[S_DX * KS + l]
            dy = S[S_DY * KS + l]
            dz = S[S_DZ * KS + l]
            inv_u = 1.0 / S[S_SPEED * KS + l]
            CB[kk * KS + l] = (a0 * dx + a1 * dy + a2 * dz) * inv_u
            CB[(3 + kk) * KS + l] = (b0 * dx + b1 * dy + b2 * dz) * inv_u


@nb.njit(**_LANE_LEAF)
def _lane_damping(Y, S, P, CB, w):
    for kk in range(6):
        for l in range(w):
            f = P[P_LEN * KS + l] / S[S_SPEED * KS + l]
            wp = Y[IP * KS + l] * f
            wq = Y[IQ * KS + l] * f
            wr = Y[IR * KS + l] * f
            CB[kk * KS + l] += (CB[(6 + 3 * kk) * KS + l] * wp + CB[(7 + 3 * kk) * KS + l] * wq
                                + CB[(8 + 3 * kk) * KS + l] * wr)


@nb.njit(**_LANE_LEAF)
def _lane_back(Y, OUT, S, P, CB, w, aero_kind, cd, gravity):
    """Loads to inertial forces and body moments, Newton and Euler: the derivative into OUT."""
    for l in range(w):
        qw = Y[IQW * KS + l]
        qx = Y[IQX * KS + l]
        qy = Y[IQY * KS + l]
        qz = Y[IQZ * KS + l]
        p = Y[IP * KS + l]
        q = Y[IQ * KS + l]
        r = Y[IR * KS + l]
        OUT[IX * KS + l] = Y[IVX * KS + l]
        OUT[IY * KS + l] = Y[IVY * KS + l]
        OUT[IZ * KS + l] = Y[IVZ * KS + l]
        OUT[IQW * KS + l] = 0.5 * (-qx * p - qy * q - qz * r)
        OUT[IQX * KS + l] = 0.5 * (qw * p + qy * r - qz * q)
        OUT[IQY * KS + l] = 0.5 * (qw * q - qx * r + qz * p)
        OUT[IQZ * KS + l] = 0.5 * (qw * r + qx * q - qy * p)
        speed = S[S_SPEED * KS + l]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        mx = 0.0
        my = 0.0
        mz = 0.0
        rho = S[S_RHO * KS + l]
        area = P[P_AREA * KS + l]
        if aero_kind == K.AERO_CONSTANT:
            k = -0.5 * rho * speed * cd * area
            fx = k * S[S_UX * KS + l]
            fy = k * S[S_UY * KS + l]
            fz = k * S[S_UZ * KS + l]
        elif aero_kind != K.AERO_NONE:
            qa = 0.5 * rho * speed * speed * area
            fbx = qa * CB[0 * KS + l]
            fby = qa * CB[1 * KS + l]
            fbz = qa * CB[2 * KS + l]
            qal = qa * P[P_LEN * KS + l]
            mx = qal * CB[3 * KS + l]
            my = qal * CB[4 * KS + l]
            mz = qal * CB[5 * KS + l]
            fx = S[(S_C + 0) * KS + l] * fbx + S[(S_C + 1) * KS + l] * fby + S[(S_C + 2) * KS + l] * fbz
            fy = S[(S_C + 3) * KS + l] * fbx + S[(S_C + 4) * KS + l] * fby + S[(S_C + 5) * KS + l] * fbz
            fz = S[(S_C + 6) * KS + l] * fbx + S[(S_C + 7) * KS + l] * fby + S[(S_C + 8) * KS + l] * fbz
        on = speed > 0.0
        fx = fx if on else 0.0
        fy = fy if on else 0.0
        fz = fz if on else 0.0
        mx = mx if on else 0.0
        my = my if on else 0.0
        mz = mz if on else 0.0
        inv_m = P[P_INV_M * KS + l]
        OUT[IVX * KS + l] = fx * inv_m
        OUT[IVY * KS + l] = fy * inv_m
        vz = fz * inv_m
        OUT[IVZ * KS + l] = vz - K.GRAVITY_M_S2 if gravity else vz
        lx = P[(P_I + 0) * KS + l] * p + P[(P_I + 1) * KS + l] * q + P[(P_I + 2) * KS + l] * r
        ly = P[(P_I + 3) * KS + l] * p + P[(P_I + 4) * KS + l] * q + P[(P_I + 5) * KS + l] * r
        lz = P[(P_I + 6) * KS + l] * p + P[(P_I + 7) * KS + l] * q + P[(P_I + 8) * KS + l] * r
        rx = mx - (q * lz - r * ly)
        ry = my - (r * lx - p * lz)
        rz = mz - (p * ly - q * lx)
        OUT[IP * KS + l] = (P[(P_II + 0) * KS + l] * rx + P[(P_II + 1) * KS + l] * ry
                             + P[(P_II + 2) * KS + l] * rz)
        OUT[IQ * KS + l] = (P[(P_II + 3) * KS + l] * rx + P[(P_II + 4) * KS + l] * ry
                             + P[(P_II + 5) * KS + l] * rz)
        OUT[IR * KS + l] = (P[(P_II + 6) * KS + l] * rx + P[(P_II + 7) * KS + l] * ry
                             + P[(P_II + 8) * KS + l] * rz)


@nb.njit(inline="always", **_LANE_LEAF)
def _blend(CC, r, l, w00, w10, w01, w11, tm):
    v = (w00 * CC[r * KS + l] + w10 * CC[(r + 1) * KS + l] + w01 * CC[(r + 2) * KS + l]
         + w11 * CC[(r + 3) * KS + l])
    v2 = (w00 * CC[(r + 4) * KS + l] + w10 * CC[(r + 5) * KS + l] + w01 * CC[(r + 6) * KS + l]
          + w11 * CC[(r + 7) * KS + l])
    vb = (1.0 - tm) * v + tm * v2
    return vb if tm > 0.0 else v


@nb.njit(**_LANE_LEAF)
def _lane_table_back(Y, OUT, S, P, CC, w, gravity):
    """_lane_gather and _lane_back in one loop, for a table without rate derivatives (the six
    coefficients stay in registers). With one Mach value S_TM is 0 and only v counts."""
    for l in range(w):
        w00 = S[S_W00 * KS + l]
        w10 = S[S_W10 * KS + l]
        w01 = S[S_W01 * KS + l]
        w11 = S[S_W11 * KS + l]
        tm = S[S_TM * KS + l]
        cf0 = _blend(CC, 0, l, w00, w10, w01, w11, tm)
        cf1 = _blend(CC, 8, l, w00, w10, w01, w11, tm)
        cf2 = _blend(CC, 16, l, w00, w10, w01, w11, tm)
        cf3 = _blend(CC, 24, l, w00, w10, w01, w11, tm)
        cf4 = _blend(CC, 32, l, w00, w10, w01, w11, tm)
        cf5 = _blend(CC, 40, l, w00, w10, w01, w11, tm)
        qw = Y[IQW * KS + l]
        qx = Y[IQX * KS + l]
        qy = Y[IQY * KS + l]
        qz = Y[IQZ * KS + l]
        p = Y[IP * KS + l]
        q = Y[IQ * KS + l]
        r = Y[IR * KS + l]
        OUT[IX * KS + l] = Y[IVX * KS + l]
        OUT[IY * KS + l] = Y[IVY * KS + l]
        OUT[IZ * KS + l] = Y[IVZ * KS + l]
        OUT[IQW * KS + l] = 0.5 * (-qx * p - qy * q - qz * r)
        OUT[IQX * KS + l] = 0.5 * (qw * p + qy * r - qz * q)
        OUT[IQY * KS + l] = 0.5 * (qw * q - qx * r + qz * p)
        OUT[IQZ * KS + l] = 0.5 * (qw * r + qx * q - qy * p)
        speed = S[S_SPEED * KS + l]
        qa = 0.5 * S[S_RHO * KS + l] * speed * speed * P[P_AREA * KS + l]
        fbx = qa * cf0
        fby = qa * cf1
        fbz = qa * cf2
        qal = qa * P[P_LEN * KS + l]
        mx = qal * cf3
        my = qal * cf4
        mz = qal * cf5
        fx = S[(S_C + 0) * KS + l] * fbx + S[(S_C + 1) * KS + l] * fby + S[(S_C + 2) * KS + l] * fbz
        fy = S[(S_C + 3) * KS + l] * fbx + S[(S_C + 4) * KS + l] * fby + S[(S_C + 5) * KS + l] * fbz
        fz = S[(S_C + 6) * KS + l] * fbx + S[(S_C + 7) * KS + l] * fby + S[(S_C + 8) * KS + l] * fbz
        on = speed > 0.0
        fx = fx if on else 0.0
        fy = fy if on else 0.0
        fz = fz if on else 0.0
        mx = mx if on else 0.0
        my = my if on else 0.0
        mz = mz if on else 0.0
        inv_m = P[P_INV_M * KS + l]
        OUT[IVX * KS + l] = fx * inv_m
        OUT[IVY * KS + l] = fy * inv_m
        vz = fz * inv_m
        OUT[IVZ * KS + l] = vz - K.GRAVITY_M_S2 if gravity else vz
        lx = P[(P_I + 0) * KS + l] * p + P[(P_I + 1) * KS + l] * q + P[(P_I + 2) * KS + l] * r
        ly = P[(P_I + 3) * KS + l] * p + P[(P_I + 4) * KS + l] * q + P[(P_I + 5) * KS + l] * r
        lz = P[(P_I + 6) * KS + l] * p + P[(P_I + 7) * KS + l] * q + P[(P_I + 8) * KS + l] * r
        rx = mx - (q * lz - r * ly)
        ry = my - (r * lx - p * lz)
        rz = mz - (p * ly - q * lx)
        OUT[IP * KS + l] = (P[(P_II + 0) * KS + l] * rx + P[(P_II + 1) * KS + l] * ry
                             + P[(P_II + 2) * KS + l] * rz)
        OUT[IQ * KS + l] = (P[(P_II + 3) * KS + l] * rx + P[(P_II + 4) * KS + l] * ry
                             + P[(P_II + 5) * KS + l] * rz)
        OUT[IR * KS + l] = (P[(P_II + 6) * KS + l] * rx + P[(P_II + 7) * KS + l] * ry
                             + P[(P_II + 8) * KS + l] * rz)


def _lane_derivatives_py(Y, OUT, w, P, S, CB, CC, CBASE, CL, aero, coefp, environment, std_atm, gravity):
    """:func:`fragmodel.flight.kernels.derivatives` for ``w`` lanes: Y (13 * KS) -> OUT (13 * KS), with
    the lanes' parameters P, scratch S, CB, corner cache CC/CBASE and clamp counts CL."""
    aero_kind = aero.kind
    coef = aero.coef
    mach_grid = aero.mach_grid
    use_damping = aero.use_damping
    env = environment.env
    nbeta = coef.shape[2]
    nc = coef.shape[3]
    na1 = coef.shape[1] + 1
    if aero_kind == K.AERO_TABLE:
        if std_atm:
            _lane_atmosphere(Y, S, w, env, environment.atm_params, environment.atm_layers)
        _lane_table_front(Y, S, CL, w, env, mach_grid, aero.alpha0, aero.dalpha, aero.beta0, aero.dbeta,
                          na1, nbeta, nc)
        if mach_grid.shape[0] > 1:
            _lane_mach(S, w, mach_grid, na1, nbeta, nc)
        _lane_corners(S, CC, CBASE, w, coefp, mach_grid.shape[0], na1, nbeta, nc)
        if not use_damping:
            _lane_table_back(Y, OUT, S, P, CC, w, gravity)
            return
        _lane_gather(S, CC, CB, w, mach_grid.shape[0], nc)
    elif aero_kind != K.AERO_NONE:
        _lane_front(Y, S, w, env)
        if std_atm:
            _lane_atmosphere(Y, S, w, env, environment.atm_params, environment.atm_layers)
        if aero_kind == K.AERO_LINEAR:
            _lane_linear(S, CB, w, coef)
    if use_damping and aero_kind != K.AERO_NONE:
        _lane_damping(Y, S, P, CB, w)
    _lane_back(Y, OUT, S, P, CB, w, aero_kind, aero.cd, gravity)


_lane_derivatives = nb.njit(**_LANE_LEAF)(_lane_derivatives_py)


# ----------------------------------------------------------------------------- RK4 stages

@nb.njit(**_LANE_LEAF)
def _stage(Y0, F, YT, w, a):
    """YT = Y0 + a F (a = 0.5 h or h, as the scalar kernel's ``0.5 * h * f`` / ``h * f``)."""
    for c in range(STATE_SIZE):
        for l in range(w):
            YT[c * KS + l] = Y0[c * KS + l] + a * F[c * KS + l]


@nb.njit(**_LANE_LEAF)
def _stage_lanes(Y0, F, YT, w, A):
    """YT = Y0 + A F with a per-lane factor ``A`` (the scaled step's 0.5 h or h)."""
    for c in range(STATE_SIZE):
        for l in range(w):
            YT[c * KS + l] = Y0[c * KS + l] + A[l] * F[c * KS + l]


@nb.njit(**_LANE_LEAF)
def _normalise_lanes(Y1, w):
    """Every lane's quaternion divided by its norm (the scalar kernel's ``_normalise_quaternion``)."""
    for l in range(w):
        n = math.sqrt(Y1[IQW * KS + l] ** 2 + Y1[IQX * KS + l] ** 2 + Y1[IQY * KS + l] ** 2
                      + Y1[IQZ * KS + l] ** 2)
        inv = 1.0 / n
        Y1[IQW * KS + l] *= inv
        Y1[IQX * KS + l] *= inv
        Y1[IQY * KS + l] *= inv
        Y1[IQZ * KS + l] *= inv


@nb.njit(**_LANE_LEAF)
def _combine_lanes(Y0, K1, K2, K3, K4, Y1, w, HL):
    """:func:`_combine` with a per-lane step ``HL``."""
    for c in range(STATE_SIZE):
        for l in range(w):
            i = c * KS + l
            Y1[i] = Y0[i] + HL[l] / 6.0 * (K1[i] + 2.0 * K2[i] + 2.0 * K3[i] + K4[i])
    _normalise_lanes(Y1, w)


@nb.njit(**_LANE_LEAF)
def _lane_step_size(Y0, P, HL, HH, w, dt_max, len_per_step, rad_per_step, wx, wy, wz):
    """Every lane's scaled step ``HL`` and half step ``HH`` from its state ``Y0``: the
    expressions of :func:`fragmodel.flight.kernels.rk4_step_size`, in the same order."""
    for l in range(w):
        ux = Y0[IVX * KS + l] - wx
        uy = Y0[IVY * KS + l] - wy
        uz = Y0[IVZ * KS + l] - wz
        speed = math.sqrt(ux * ux + uy * uy + uz * uz)
        p = Y0[IP * KS + l]
        q = Y0[IQ * KS + l]
        r = Y0[IR * KS + l]
        om = math.sqrt(p * p + q * q + r * r)
        a = len_per_step * P[P_LEN * KS + l] / speed
        b = rad_per_step / om
        h = dt_max
        h = a if a < h else h
        h = b if b < h else h
        HL[l] = h
        HH[l] = 0.5 * h


@nb.njit(**_LANE_LEAF)
def _combine(Y0, K1, K2, K3, K4, Y1, w, h):
    for c in range(STATE_SIZE):
        for l in range(w):
            i = c * KS + l
            Y1[i] = Y0[i] + h / 6.0 * (K1[i] + 2.0 * K2[i] + 2.0 * K3[i] + K4[i])
    # the normalisation stays written out here, as issue 13 tuned this loop (_normalise_lanes
    # serves the scaled step; a 3-run comparison with the call here was 8 % slower once, inside
    # the machine's scatter, so it was not changed)
    for l in range(w):
        n = math.sqrt(Y1[IQW * KS + l] ** 2 + Y1[IQX * KS + l] ** 2 + Y1[IQY * KS + l] ** 2
                      + Y1[IQZ * KS + l] ** 2)
        inv = 1.0 / n
        Y1[IQW * KS + l] *= inv
        Y1[IQX * KS + l] *= inv
        Y1[IQY * KS + l] *= inv
        Y1[IQZ * KS + l] *= inv


@nb.njit(**_LANE_LEAF)
def _lane_screen(Y1, F1, T0, SL, NEXTX, NEXTR2, NEXTREC, FLAG, w, HL, active, thresholds, start_alt,
                 max_steps):
    """Flag the lanes that need the per-lane pass after a step (FLAG 1: a non-finite state or
    derivative, an event function <= 0 at the step's end, a drift station passed, the step
    limit reached, or a history point due); advance time and step count of the others. The event functions are
    ``_event_value``'s expressions, so a lane is flagged exactly when the scalar kernel would
    act on it (a range sphere: ``|r|^2 >= NEXTR2``, a threshold a little below ``R^2``, so a lane
    may be flagged for nothing, never missed; the per-lane pass decides on ``|r|`` itself).
    ``HL`` is every lane's step."""
    on0 = active[0]
    on1 = active[1]
    on2 = active[2]
    on3 = active[3]
    on4 = active[4]
    th0 = thresholds[0]
    th1 = thresholds[1]
    th2 = thresholds[2]
    th4 = thresholds[4]
    for l in range(w):
        FLAG[l] = 0
    for c in range(STATE_SIZE):
        for l in range(w):
            good = math.isfinite(Y1[c * KS + l]) & math.isfinite(F1[c * KS + l])
            FLAG[l] = FLAG[l] if good else 1
    for l in range(w):
        t1 = T0[l] + HL[l]
        x = Y1[IX * KS + l]
        r2 = x * x + Y1[IY * KS + l] * Y1[IY * KS + l] + Y1[IZ * KS + l] * Y1[IZ * KS + l]
        # bitwise, not short-circuit: no branch, so no loop versions per combination of stops
        hit = (x >= NEXTX[l]) | (r2 >= NEXTR2[l]) | (SL[l] + 1 >= max_steps) | (SL[l] + 1 >= NEXTREC[l])
        hit = hit | (on0 & (Y1[IVX * KS + l] - th0 <= 0.0))
        speed = math.sqrt(Y1[IVX * KS + l] ** 2 + Y1[IVY * KS + l] ** 2 + Y1[IVZ * KS + l] ** 2)
        hit = hit | (on1 & (speed - th1 <= 0.0))
        hit = hit | (on2 & (th2 - x <= 0.0))
        hit = hit | (on3 & (start_alt + Y1[IZ * KS + l] <= 0.0))
        hit = hit | (on4 & (th4 - t1 <= 0.0))
        flag = FLAG[l] if not hit else 1
        FLAG[l] = flag
        T0[l] = T0[l] if flag else t1
        SL[l] = SL[l] if flag else SL[l] + 1


@nb.njit(**_LANE_LEAF)
def _event_value_lane(kind, threshold, t, Y, l, start_alt):
    """kernels._event_value on lane ``l`` of a flat (13 * KS) array (same expressions)."""
    if kind == 0:
        return Y[IVX * KS + l] - threshold
    if kind == 1:
        return math.sqrt(Y[IVX * KS + l] ** 2 + Y[IVY * KS + l] ** 2 + Y[IVZ * KS + l] ** 2) - threshold
    if kind == 2:
        return threshold - Y[IX * KS + l]
    if kind == 3:
        return start_alt + Y[IZ * KS + l]
    if kind == 4:
        return threshold - t
    return threshold - Y[IX * KS + l]


@nb.njit(**_LANE_LEAF)
def _lane_out(Y0, Y1, F0, F1, l, y0, y1, f0, f1):
    """Lane ``l``'s states and derivatives at a step's start and end into the scalar kernel's
    vectors (for its event and station routines)."""
    for c in range(STATE_SIZE):
        y0[c] = Y0[c * KS + l]
        y1[c] = Y1[c * KS + l]
        f0[c] = F0[c * KS + l]
        f1[c] = F1[c * KS + l]


@nb.njit(**_LANE_LEAF)
def _range_threshold(ranges, j, nrs):
    """The screen's threshold on ``|r|^2`` for range sphere ``j`` (inf when none is left): a
    relative 1e-12 below ``R^2``, far more than the rounding of ``x^2 + y^2 + z^2`` against the
    per-lane pass's ``sqrt``, so every crossing is flagged."""
    if j >= nrs:
        return np.inf
    return ranges[j] * ranges[j] * (1.0 - 1e-12)


@nb.njit(**_DRIVER)
def _hist_add(H, k, i, t, y):
    """Row k = [member i, time t, state y] of the history buffer, grown (doubled) when full."""
    if k >= H.shape[0]:
        G = np.empty((2 * H.shape[0], H.shape[1]))
        G[:k] = H[:k]
        H = G
    H[k, 0] = i
    H[k, 1] = t
    for c in range(STATE_SIZE):
        H[k, 2 + c] = y[c]
    return H


# ----------------------------------------------------------------------------- driver

@nb.njit(**_DRIVER)
def run_lanes(state, members, aero, coefp, environment, integration, lanes):
    """Integrate every member (all start fresh, RK4 only) in ``lanes`` lanes until it stops.

    The grouped inputs of :func:`fragmodel.flight.kernels.run_batch` (``state.y`` in: initial
    states, out: final states; ``t, f, steps, status, next_station, clamps, st_out`` out; the
    state's adaptive and history fields are not used). ``aero.coef`` is the table as the scalar
    kernel takes it (used for a member's first and last derivative, which are the scalar
    kernel's own), ``coefp`` its padded flat copy (:func:`pad_table`).

    History (``hist_every > 0``): the scalar kernel's points (the start, every ``hist_every``-th
    step, the stop) as rows ``[member, time, state (13)]`` of one buffer grown as needed, rows
    of a member in time order. Returns ``(lane_steps, rows, buffer)``: the lane-steps computed
    (active lanes only) and the first ``rows`` rows of the buffer.
    """
    y = state.y
    t = state.t
    f = state.f
    steps = state.steps
    status = state.status
    next_station = state.next_station
    clamps = state.clamps
    st_out = state.st_out
    next_range = state.next_range
    rs_out = state.rs_out
    mass = members.mass
    inertia = members.inertia
    inv_inertia = members.inv_inertia
    area = members.area
    length = members.length
    coef = aero.coef
    env = environment.env
    atm_params = environment.atm_params
    atm_layers = environment.atm_layers
    integ = integration.integ
    stops = integration.stops
    stations = integration.stations
    hist_every = integration.hist_every
    ranges = integration.ranges
    n = y.shape[0]
    nst = stations.shape[0]
    nrs = ranges.shape[0]
    theta_tol = integ[K.INT_THETA_TOL]
    max_iter = int(integ[K.INT_ROOT_ITER])
    max_steps = stops[K.STOPV_MAX_STEPS]
    start_alt = env[K.ENV_START_ALT]
    h = integ[K.INT_DT]
    half_h = 0.5 * h
    scaled = integ[K.INT_STEP_MODE] == K.STEP_SCALED
    dt_max = integ[K.INT_DT_MAX]
    len_per_step = integ[K.INT_LEN_PER_STEP]
    rad_per_step = integ[K.INT_RAD_PER_STEP]
    wx = env[K.ENV_WX]
    wy = env[K.ENV_WY]
    wz = env[K.ENV_WZ]
    gravity = env[K.ENV_GRAVITY] != 0.0
    std_atm = atm_params[0] != 0.0
    nc = coef.shape[3]
    kl = min(max(1, lanes), KS)

    active = np.zeros(K.N_EVENTS, dtype=np.bool_)
    thresholds = np.zeros(K.N_EVENTS)
    for kind in range(K.N_EVENTS):
        if kind == 3:
            active[kind] = stops[K.STOPV_GROUND] != 0.0 and not math.isnan(stops[K.STOPV_GROUND])
        else:
            active[kind] = not math.isnan(stops[kind if kind < 3 else K.STOPV_TIME])
            thresholds[kind] = stops[kind if kind < 3 else K.STOPV_TIME]

    Y0 = np.zeros(STATE_SIZE * KS)
    F0 = np.zeros(STATE_SIZE * KS)
    YT = np.zeros(STATE_SIZE * KS)
    K2 = np.zeros(STATE_SIZE * KS)
    K3 = np.zeros(STATE_SIZE * KS)
    K4 = np.zeros(STATE_SIZE * KS)
    Y1 = np.zeros(STATE_SIZE * KS)
    F1 = np.zeros(STATE_SIZE * KS)
    P = np.zeros(NPAR * KS)
    S = np.zeros(NS * KS)
    CB = np.zeros(max(nc, 6) * KS)
    CC = np.zeros(8 * nc * KS)
    CBASE = np.full(kl, -1.0)
    CL = np.zeros(kl, dtype=np.int64)
    FLAG = np.zeros(kl, dtype=np.int64)
    DONE = np.zeros(kl, dtype=np.int64)
    SL = np.zeros(kl, dtype=np.int64)
    NEXTX = np.zeros(kl)
    NEXTR2 = np.zeros(kl)
    HL = np.full(kl, h)
    HH = np.full(kl, half_h)
    T0 = np.zeros(kl)
    MEM = np.zeros(kl, dtype=np.int64)
    # constant atmosphere: one evaluation serves every lane (it does not depend on altitude)
    rho_c, a_c, _tc, _pc = K.atmosphere_state(atm_params, atm_layers, start_alt)
    if not std_atm:
        _lane_fill(S, kl, S_RHO, rho_c)
        _lane_fill(S, kl, S_A, a_c)
    if aero.mach_grid.shape[0] > 1:  # every lane's Mach interval starts as (0, grid[0], grid[1])
        _lane_fill(S, kl, S_MLO, aero.mach_grid[0])
        _lane_fill(S, kl, S_MHI, aero.mach_grid[1])

    cbuf = np.zeros(max(nc, 6))
    y0 = np.empty(STATE_SIZE)
    y1 = np.empty(STATE_SIZE)
    f0 = np.empty(STATE_SIZE)
    f1 = np.empty(STATE_SIZE)
    ytmp = np.empty(STATE_SIZE)
    ybuf = np.empty(STATE_SIZE)
    kz = np.zeros(STATE_SIZE)  # Dormand-Prince stages: unused by the RK4 interpolant

    use_hist = hist_every > 0
    never = np.int64(1) << 62
    H = np.zeros((1024 if use_hist else 1, 2 + STATE_SIZE))
    hn = 0
    NEXTREC = np.full(kl, never, dtype=np.int64)
    LASTT = np.zeros(kl)

    lane_steps = 0
    nxt = 0
    w = 0
    while True:
        # ------------------------------------------------------------ fill empty lanes
        while w < kl and nxt < n:
            i = nxt
            nxt += 1
            for c in range(STATE_SIZE):
                y0[c] = y[i, c]
            t0 = t[i]
            K._normalise_quaternion(y0)
            clamps[i] += K.derivatives(y0, f0, mass[i], inertia[i], inv_inertia[i], area[i], length[i], aero,
                                       cbuf, environment)
            if use_hist:
                H = _hist_add(H, hn, i, t0, y0)
                hn += 1
            while next_station[i] < nst and stations[next_station[i]] <= y0[IX]:
                if stations[next_station[i]] == y0[IX]:
                    K._record_station(st_out, i, next_station[i], t0, y0)
                next_station[i] += 1
            r_start = math.sqrt(y0[IX] ** 2 + y0[IY] ** 2 + y0[IZ] ** 2)
            while next_range[i] < nrs and ranges[next_range[i]] <= r_start:
                if ranges[next_range[i]] == r_start:
                    K._record_range(rs_out, i, next_range[i], t0, y0)
                next_range[i] += 1
            for kind in range(K.N_EVENTS):
                if not active[kind]:
                    continue
                g = K._event_value(kind, thresholds[kind], t0, y0, start_alt)
                if g < 0.0 or (g == 0.0 and (kind != 3 or y0[IVZ] <= 0.0)):
                    status[i] = kind + 1
                    break
            if status[i] == RUNNING and steps[i] >= max_steps:
                status[i] = STOP_MAX_STEPS
            if status[i] != RUNNING:
                for c in range(STATE_SIZE):
                    y[i, c] = y0[c]
                    f[i, c] = f0[c]
                t[i] = t0
                continue
            l = w
            w += 1
            MEM[l] = i
            T0[l] = t0
            CL[l] = 0
            CBASE[l] = -1.0
            SL[l] = steps[i]
            if use_hist:
                NEXTREC[l] = hist_every * (steps[i] // hist_every + 1)
                LASTT[l] = t0
            NEXTX[l] = stations[next_station[i]] if next_station[i] < nst else np.inf
            NEXTR2[l] = _range_threshold(ranges, next_range[i], nrs)
            for c in range(STATE_SIZE):
                Y0[c * KS + l] = y0[c]
                F0[c * KS + l] = f0[c]
            P[P_INV_M * KS + l] = 1.0 / mass[i]
            P[P_AREA * KS + l] = area[i]
            P[P_LEN * KS + l] = length[i]
            for a in range(3):
                for b in range(3):
                    P[(P_I + 3 * a + b) * KS + l] = inertia[i, a, b]
                    P[(P_II + 3 * a + b) * KS + l] = inv_inertia[i, a, b]
        if w == 0:
            break
        # ------------------------------------------------------------ one RK4 step, w lanes
        if scaled:
            _lane_step_size(Y0, P, HL, HH, w, dt_max, len_per_step, rad_per_step, wx, wy, wz)
            _stage_lanes(Y0, F0, YT, w, HH)
        else:
            _stage(Y0, F0, YT, w, half_h)
        _lane_derivatives(YT, K2, w, P, S, CB, CC, CBASE, CL, aero, coefp, environment, std_atm, gravity)
        if scaled:
            _stage_lanes(Y0, K2, YT, w, HH)
        else:
            _stage(Y0, K2, YT, w, half_h)
        _lane_derivatives(YT, K3, w, P, S, CB, CC, CBASE, CL, aero, coefp, environment, std_atm, gravity)
        if scaled:
            _stage_lanes(Y0, K3, YT, w, HL)
        else:
            _stage(Y0, K3, YT, w, h)
        _lane_derivatives(YT, K4, w, P, S, CB, CC, CBASE, CL, aero, coefp, environment, std_atm, gravity)
        if scaled:
            _combine_lanes(Y0, F0, K2, K3, K4, Y1, w, HL)
        else:
            _combine(Y0, F0, K2, K3, K4, Y1, w, h)
        _lane_derivatives(Y1, F1, w, P, S, CB, CC, CBASE, CL, aero, coefp, environment, std_atm, gravity)
        _lane_screen(Y1, F1, T0, SL, NEXTX, NEXTR2, NEXTREC, FLAG, w, HL, active, thresholds, start_alt,
                     max_steps)
        lane_steps += w
        # ------------------------------------------------------------ events, stations, per lane
        # Y1/F1 become the lanes' new states (then Y0 <-> Y1 swap); a lane that stops gets its
        # stop state (located event) or keeps its old one (failed step) written into Y1/F1.
        any_done = False
        for l in range(w):
            DONE[l] = 0
        for l in range(w):
            if FLAG[l] == 0:
                continue  # time and step count advanced by _lane_screen
            i = MEM[l]
            finite = True
            for c in range(STATE_SIZE):
                if not (math.isfinite(Y1[c * KS + l]) and math.isfinite(F1[c * KS + l])):
                    finite = False
            if not finite:
                status[i] = STOP_FAILED  # the state stays the one before the failed step
                for c in range(STATE_SIZE):
                    Y1[c * KS + l] = Y0[c * KS + l]
                    F1[c * KS + l] = F0[c * KS + l]
                DONE[l] = 1
                any_done = True
                continue
            t0 = T0[l]
            hl = HL[l]
            t1 = t0 + hl
            theta_end = 1.0
            hit = -1
            copied = False
            for kind in range(K.N_EVENTS):
                if not active[kind]:
                    continue
                g1 = _event_value_lane(kind, thresholds[kind], t1, Y1, l, start_alt)
                if g1 <= 0.0:
                    if not copied:
                        _lane_out(Y0, Y1, F0, F1, l, y0, y1, f0, f1)
                        copied = True
                    g0 = K._event_value(kind, thresholds[kind], t0, y0, start_alt)
                    th = K._locate(kind, thresholds[kind], 0.0, 1.0, g0, g1, t0, hl, start_alt,
                                   K.METHOD_RK4, y0, y1, f0, f1, kz, kz, kz, kz, kz, kz, kz, ybuf,
                                   theta_tol, max_iter)
                    if th < theta_end or hit < 0:
                        theta_end = th
                        hit = kind
            if hit >= 0:
                K._interpolate(K.METHOD_RK4, theta_end, hl, y0, y1, f0, f1, kz, kz, kz, kz, kz, kz, kz, ytmp)
                x_end = ytmp[IX]
            else:
                x_end = Y1[IX * KS + l]
            while next_station[i] < nst and stations[next_station[i]] <= x_end:
                if not copied:
                    _lane_out(Y0, Y1, F0, F1, l, y0, y1, f0, f1)
                    copied = True
                j = next_station[i]
                th = K._crossing(K.EVENT_STATION, stations[j], stations[j] - x_end, theta_end, t0, hl,
                                 start_alt, K.METHOD_RK4, y0, y1, f0, f1, kz, kz, kz, kz, kz, kz, kz, ybuf,
                                 theta_tol, max_iter)
                K._record_station(st_out, i, j, t0 + th * hl, ybuf)
                next_station[i] += 1
            NEXTX[l] = stations[next_station[i]] if next_station[i] < nst else np.inf
            if nrs > 0:
                if hit >= 0:
                    r_end = math.sqrt(ytmp[IX] ** 2 + ytmp[IY] ** 2 + ytmp[IZ] ** 2)
                else:
                    r_end = math.sqrt(Y1[IX * KS + l] ** 2 + Y1[IY * KS + l] ** 2 + Y1[IZ * KS + l] ** 2)
                while next_range[i] < nrs and ranges[next_range[i]] <= r_end:
                    if not copied:
                        _lane_out(Y0, Y1, F0, F1, l, y0, y1, f0, f1)
                        copied = True
                    j = next_range[i]
                    th = K._crossing(K.EVENT_RANGE, ranges[j], ranges[j] - r_end, theta_end, t0, hl,
                                     start_alt, K.METHOD_RK4, y0, y1, f0, f1, kz, kz, kz, kz, kz, kz, kz,
                                     ybuf, theta_tol, max_iter)
                    K._record_range(rs_out, i, j, t0 + th * hl, ybuf)
                    next_range[i] += 1
                NEXTR2[l] = _range_threshold(ranges, next_range[i], nrs)
            SL[l] += 1
            if hit >= 0:
                T0[l] = t0 + theta_end * hl
                clamps[i] += K.derivatives(ytmp, f0, mass[i], inertia[i], inv_inertia[i], area[i], length[i],
                                           aero, cbuf, environment)
                status[i] = hit + 1
                for c in range(STATE_SIZE):
                    Y1[c * KS + l] = ytmp[c]
                    F1[c * KS + l] = f0[c]
                DONE[l] = 1
                any_done = True
            else:
                T0[l] = t1
                if SL[l] >= NEXTREC[l]:
                    for c in range(STATE_SIZE):
                        ybuf[c] = Y1[c * KS + l]
                    H = _hist_add(H, hn, i, t1, ybuf)
                    hn += 1
                    LASTT[l] = t1
                    NEXTREC[l] += hist_every
                if SL[l] >= max_steps:
                    status[i] = STOP_MAX_STEPS
                    DONE[l] = 1
                    any_done = True
        Y0, Y1 = Y1, Y0
        F0, F1 = F1, F0
        if not any_done:
            continue
        # finished members: store them, move the last lane into the hole (masked tail)
        l = 0
        while l < w:
            if DONE[l] == 0:
                l += 1
                continue
            i = MEM[l]
            for c in range(STATE_SIZE):
                y[i, c] = Y0[c * KS + l]
                f[i, c] = F0[c * KS + l]
            t[i] = T0[l]
            clamps[i] += CL[l]
            steps[i] = SL[l]
            if use_hist and LASTT[l] != T0[l]:
                for c in range(STATE_SIZE):
                    ybuf[c] = Y0[c * KS + l]
                H = _hist_add(H, hn, i, T0[l], ybuf)
                hn += 1
            last = w - 1
            if l != last:
                MEM[l] = MEM[last]
                T0[l] = T0[last]
                CL[l] = CL[last]
                CBASE[l] = -1.0
                DONE[l] = DONE[last]
                SL[l] = SL[last]
                NEXTX[l] = NEXTX[last]
                NEXTR2[l] = NEXTR2[last]
                HL[l] = HL[last]
                HH[l] = HH[last]
                NEXTREC[l] = NEXTREC[last]
                LASTT[l] = LASTT[last]
                for c in range(STATE_SIZE):
                    Y0[c * KS + l] = Y0[c * KS + last]
                    F0[c * KS + l] = F0[c * KS + last]
                for c in range(NPAR):
                    P[c * KS + l] = P[c * KS + last]
            w -= 1
            # do not advance l: the moved lane is examined next
    return lane_steps, hn, H
