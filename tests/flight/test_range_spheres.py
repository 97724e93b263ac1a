"""Range spheres (``FlightConfig.range_stations_m``: the state at the first outward crossing of
``|r| = R``) and the scaled RK4 step (``IntegratorConfig(step="scaled")``), against exact results
and against the fixed step. Lane and scalar kernels agree bit for bit on both
(tests/flight/test_lanes.py, the "scaled step, range spheres" case)."""

from __future__ import annotations

import numpy as np
import pytest

from fragmodel.flight import (
    Body,
    ConstantDrag,
    EnvironmentConfig,
    FlightConfig,
    IntegratorConfig,
    NoAero,
    StopConditions,
    fly_batch,
)
from fragmodel.flight import kernels as K
from fragmodel.flight.state import STATE_SIZE
from fragmodel.frames import random_quaternions

from .conftest import linear_field, table_5_1_inertia

G = K.GRAVITY_M_S2
BODY = Body(0.045, table_5_1_inertia())


def _directions(n, seed=1):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1)[:, None]


@pytest.mark.parametrize("kernel", ["scalar", "lanes"])
@pytest.mark.parametrize("step", ["fixed", "scaled"])
def test_straight_line_crossings_are_exact(kernel, step):
    n = 9
    d = _directions(n)
    y = np.zeros((n, STATE_SIZE))
    y[:, 3:6] = 800.0 * d
    y[:, 6:10] = random_quaternions(np.random.default_rng(2), n)
    y[:, 10:13] = 50.0
    radii = np.array([3.0, 10.0, 33.3, 250.0])
    integ = IntegratorConfig(step=step, dt_max_s=1e-3) if step == "scaled" else IntegratorConfig(dt_s=1e-4)
    cfg = FlightConfig(stops=StopConditions(time_s=0.5), integrator=integ, range_stations_m=tuple(radii))
    r = fly_batch(BODY, NoAero(), y, cfg, workers=1, kernel=kernel, progress=False)
    rc = r.range_crossings
    assert rc.shape == (n, radii.size, K.RS_SIZE)
    np.testing.assert_array_equal(r.ranges_m, radii)
    # Straight lines at constant speed: RK4 and its Hermite interpolant are exact for them; the
    # root finder stops at 1e-12 of a step (event_theta_tol), so 1e-10 relative covers it.
    np.testing.assert_allclose(rc[:, :, K.RS_TIME], np.broadcast_to(radii / 800.0, (n, radii.size)),
                               rtol=1e-10, err_msg="crossing time R / v (straight line, exact)")
    np.testing.assert_allclose(rc[:, :, K.RS_X:K.RS_Z + 1], radii[None, :, None] * d[:, None, :], rtol=1e-9,
                               atol=1e-9, err_msg="crossing point R d")
    np.testing.assert_allclose(rc[:, :, K.RS_SPEED], 800.0, rtol=1e-13, err_msg="speed is constant")


@pytest.mark.parametrize("kernel", ["scalar", "lanes"])
def test_only_the_first_outward_crossing_is_recorded(kernel):
    # Straight up at 30 m/s in vacuum from 5 m above the ground: |r| = |z| rises to 30^2 / 2g =
    # 45.9 m and falls back through the 40 and 10 m spheres to the ground (|r| = 5 m); each is
    # recorded once, on the way up, and 50 m never.
    v0 = 30.0
    y = np.zeros((1, STATE_SIZE))
    y[0, 5] = v0
    y[0, 6] = 1.0
    cfg = FlightConfig(stops=StopConditions(ground=True), range_stations_m=(10.0, 40.0, 50.0),
                       environment=EnvironmentConfig(gravity=True, start_altitude_m=5.0),
                       integrator=IntegratorConfig(dt_s=1e-4))
    r = fly_batch(BODY, NoAero(), y, cfg, workers=1, kernel=kernel, progress=False)
    rc = r.range_crossings[0]
    t_up = (v0 - np.sqrt(v0 ** 2 - 2 * G * np.array([10.0, 40.0]))) / G  # smaller root of v t - g t^2/2 = R
    # RK4 integrates the constant-acceleration motion exactly (a polynomial of degree 2).
    np.testing.assert_allclose(rc[:2, K.RS_TIME], t_up, rtol=1e-9, err_msg="the crossing on the way up")
    np.testing.assert_allclose(rc[:2, K.RS_VZ], v0 - G * t_up, rtol=1e-9)
    assert np.all(np.isnan(rc[2])), "the 50 m sphere is never reached (apex 45.9 m)"
    assert r.stop_reason[0] == "ground"


def test_range_spheres_do_not_change_the_flight():
    aero = linear_field()
    n = 7
    y = np.zeros((n, STATE_SIZE))
    y[:, 3:6] = 2000.0 * _directions(n, seed=4)
    y[:, 6:10] = random_quaternions(np.random.default_rng(5), n)
    y[:, 10:13] = np.random.default_rng(6).normal(scale=500.0, size=(n, 3))
    base = FlightConfig(stops=StopConditions(time_s=0.02), drift_stations_m=(5.0, 20.0))
    with_spheres = FlightConfig(stops=StopConditions(time_s=0.02), drift_stations_m=(5.0, 20.0),
                                range_stations_m=tuple(np.geomspace(1.0, 60.0, 30)))
    for kernel in ("scalar", "lanes"):
        a = fly_batch(BODY, aero, y, base, workers=1, kernel=kernel, progress=False)
        b = fly_batch(BODY, aero, y, with_spheres, workers=1, kernel=kernel, progress=False)
        for name in ("time_s", "position_m", "velocity_m_s", "quaternion", "omega_body_rad_s", "steps",
                     "station_drift_m", "station_time_s"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name),
                                          err_msg=f"{kernel}: recording spheres changed {name}")
        assert a.range_crossings.shape == (n, 0, K.RS_SIZE)
        assert np.isfinite(b.range_crossings[:, :, K.RS_TIME]).sum() > 0


def _ballistic(step: str, **kw):
    """A sphere-like constant-drag body fired at 1000 m/s, 20 deg up, in the standard atmosphere
    with gravity, to the ground: smooth (no tumbling), so step errors show cleanly."""
    y = np.zeros((1, STATE_SIZE))
    el = np.radians(20.0)
    y[0, 3:6] = 1000.0 * np.array([np.cos(el), 0.0, np.sin(el)])
    y[0, 6] = 1.0
    integ = IntegratorConfig(step=step, **kw) if step == "scaled" else IntegratorConfig(**kw)
    cfg = FlightConfig(stops=StopConditions(ground=True), integrator=integ,
                       environment=EnvironmentConfig(atmosphere="standard", gravity=True,
                                                     start_altitude_m=1.0),
                       range_stations_m=(100.0, 400.0))
    return fly_batch(Body(0.01, np.eye(3) * 1e-7), ConstantDrag(1.0, 1.3e-4), y, cfg, workers=1,
                     progress=False)


def test_scaled_step_converges_to_the_fixed_step_at_fourth_order():
    ref = _ballistic("fixed", dt_s=1e-4)
    x_ref = ref.position_m[0, 0]
    errs = []
    for c in (1.6, 0.8, 0.4):  # ConstantDrag's reference length is 1 m: h = c / |u|, 1.6 ms at 1 km/s
        r = _ballistic("scaled", lengths_per_step=c, dt_max_s=0.05)
        errs.append(abs(r.position_m[0, 0] - x_ref))
        assert r.steps[0] < ref.steps[0] / 4, "the scaled step follows the slowing body: far fewer steps"
    # RK4: halving the step divides the error by ~16; 8..40 allows the error of the reference and
    # of the located ground event (1e-12 of a step).
    for a, b in zip(errs[:-1], errs[1:], strict=True):
        assert 8.0 < a / b < 40.0, f"errors {errs} do not fall at 4th order"
    assert errs[-1] / x_ref < 1e-7, f"range {x_ref} m: scaled-step error {errs[-1]} m"


def test_scaled_step_bounds_rotation_per_step():
    # A body spinning at 5,000 rad/s with no aerodynamics: the step is rad_per_step / omega.
    y = np.zeros((1, STATE_SIZE))
    y[0, 3] = 100.0
    y[0, 6] = 1.0
    y[0, 10] = 5000.0  # about a principal axis of a diagonal inertia: constant rate
    cfg = FlightConfig(stops=StopConditions(time_s=0.01),
                       integrator=IntegratorConfig(step="scaled", rad_per_step=0.25, dt_max_s=1.0))
    r = fly_batch(Body(0.01, np.diag([1e-6, 2e-6, 3e-6])), NoAero(), y, cfg, workers=1, progress=False)
    # 200 steps of 0.25 rad at 5,000 rad/s, and one of rounding (200 x 5e-5 s falls short of 0.01 s)
    assert r.steps[0] in (200, 201), "steps of 0.25 rad at 5,000 rad/s"


def test_bad_step_settings_are_refused():
    with pytest.raises(ValueError, match="step"):
        IntegratorConfig(step="auto")
    with pytest.raises(ValueError, match="adaptive"):
        IntegratorConfig(method="adaptive", step="scaled")
    with pytest.raises(ValueError, match="lengths_per_step"):
        IntegratorConfig(step="scaled", lengths_per_step=0.0)
    with pytest.raises(ValueError, match="range_stations_m"):
        FlightConfig(stops=StopConditions(time_s=1.0), range_stations_m=(10.0, 5.0))
