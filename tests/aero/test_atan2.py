"""The flow angles' atan2 (fragmodel.aero.interp.atan2) against the correctly rounded one.

Both flight kernels and the table's own lookup take alpha and beta from it, so the kernels agree
with each other bit for bit (tests/flight/test_lanes.py); what remains is its distance from
glibc's atan2, which is correctly rounded in practice: at most 2 ulp (Cephes' rational
approximation after a reduction to [0, 0.66]: ~1 ulp of its own, plus the rounding of the
folded argument), and exactly the C99 values at the signed zeros, the axes and infinity-free
quadrant boundaries.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
import pytest

from fragmodel.aero.interp import atan2


@nb.njit(cache=False)
def _many(y, x, out):
    for i in range(y.size):
        out[i] = atan2(y[i], x[i])


def _ulps(got, want):
    return np.abs(got - want) / np.spacing(np.maximum(np.abs(want), np.finfo(float).tiny))


def test_within_two_ulp_of_libm_everywhere():
    rng = np.random.default_rng(20261220)
    n = 400_000
    y = rng.normal(size=n)
    x = rng.normal(size=n)
    # every regime of the folding: ratios near 0, near the 0.66 reduction point, near 1, huge
    y[: n // 8] *= 1e-12
    x[n // 8: n // 4] *= 1e-9
    r = np.tan(rng.uniform(0.55, 0.75, n // 8))
    y[n // 4: 3 * n // 8] = r * np.abs(x[n // 4: 3 * n // 8])
    y[3 * n // 8: n // 2] = x[3 * n // 8: n // 2] * (1 + rng.uniform(-1e-12, 1e-12, n // 8))
    # unit flight directions, as the kernels see them (beta from the horizontal part)
    d = rng.normal(size=(n // 4, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    y[n // 2: 3 * n // 4] = d[:, 1]
    x[n // 2: 3 * n // 4] = np.sqrt(d[:, 0] ** 2 + d[:, 2] ** 2)
    got = np.empty(n)
    _many(y, x, got)
    want = np.arctan2(y, x)
    ulps = _ulps(got, want)
    assert ulps.max() <= 2.0, f"worst {ulps.max()} ulp at y={y[ulps.argmax()]!r}, x={x[ulps.argmax()]!r}"
    assert np.mean(got == want) > 0.5, "most results are the correctly rounded value itself"


@pytest.mark.parametrize("y, x", [
    (0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (-0.0, -0.0), (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0),
    (0.0, -1.0), (-0.0, -1.0), (1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (3e-300, 1.0),
    (1.0, 3e-300), (5e-324, -1.0),
])
def test_special_values_are_c99s(y, x):
    got = np.empty(1)
    _many(np.array([y]), np.array([x]), got)
    want = math.atan2(y, x)
    assert _ulps(got, np.array([want]))[0] <= 1.0
    assert math.copysign(1.0, got[0]) == math.copysign(1.0, want), "the sign of zero and of pi"
    if want in (0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2):
        assert got[0] == want


def test_nan_propagates():
    got = np.empty(2)
    _many(np.array([math.nan, 1.0]), np.array([1.0, math.nan]), got)
    assert np.isnan(got).all()
