"""The kernels against the kernel they replaced (issue 13): same flights to 1e-12, same steps.

Both kernels take the flow angles from the branch-free :func:`fragmodel.aero.interp.atan2`
(within 2 ulp of libm's, tests/aero/test_atan2.py) since it let the lane kernel vectorise; until
then they called libm's atan2. ``data/kernel_091282e.json`` holds what the scalar kernel of main
at 091282e (libm's atan2) gave for 32 members of the orientation study, with spin, after 2 ms
and 10 ms of flight (made by ``data/make_kernel_091282e.py`` run in a worktree of that commit).
Over these short flights the members are not yet chaotic, so the rounding difference of the
angles stays at the rounding level: the issue's bound is 1e-12 relative per member, measured
5.7e-13 on the angular velocity at 10 ms (1,000 RK4 steps) and ~1e-15 at 2 ms. Full flights of
tumbling fragments amplify last-bit differences (one member of the example study moved 1.9 % in
distance); their distributions are compared by tests/ensemble, not member by member.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fragmodel.aero.build import build_table
from fragmodel.flight import Body, FlightConfig, IntegratorConfig, StopConditions, fly_batch
from fragmodel.geometry import example_fragment

DATA = json.loads((Path(__file__).parent / "data" / "kernel_091282e.json").read_text())
RTOL = 1e-12  # relative to each member's vector magnitude (the per-member bound)


@pytest.fixture(scope="module")
def setup():
    frag = example_fragment()
    table = build_table(frag, [2.5, 4.0, 7.5], 5.0)
    return Body(frag.mass.mass_kg, frag.mass.inertia_kg_m2), table


@pytest.mark.parametrize("kernel", ["lanes", "scalar"])
@pytest.mark.parametrize("t_s", ["0.002", "0.01"])
def test_short_flights_equal_the_libm_kernel(setup, kernel, t_s):
    body, table = setup
    cfg = FlightConfig(stops=StopConditions(time_s=float(t_s)),
                       integrator=IntegratorConfig(method="rk4", dt_s=1e-5))
    got = fly_batch(body, table, np.array(DATA["states"]), cfg, workers=1, kernel=kernel)
    want = DATA[t_s]
    np.testing.assert_array_equal(got.steps, want["steps"])
    for name in ("position_m", "velocity_m_s", "quaternion", "omega_body_rad_s"):
        a = np.array(want[name])
        b = np.asarray(getattr(got, name))
        scale = np.abs(a).max(axis=1, keepdims=True)
        err = (np.abs(b - a) / scale).max()
        assert err <= RTOL, f"{kernel} {name} at {t_s} s: {err:.3g} relative"
        assert name == "position_m" or np.any(a != b) or t_s == "0.002", "a test that can fail"
