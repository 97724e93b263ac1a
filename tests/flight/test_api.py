"""API behaviour: validation, batching and chunking, histories, scaling, environment options."""

from __future__ import annotations

import numpy as np
import pytest

from fragmodel.aero.table import CoefficientTable
from fragmodel.atmosphere import us1976
from fragmodel.flight import (
    Body,
    ConstantDrag,
    EnvironmentConfig,
    FlightConfig,
    InitialState,
    IntegratorConfig,
    NoAero,
    StopConditions,
    fly,
    fly_batch,
)
from fragmodel.flight.state import STATE_SIZE
from fragmodel.frames import random_quaternions

from .conftest import TOL, linear_field, table_5_1_inertia, table_from_field

STOP = StopConditions(horizontal_speed_m_s=1000.0)


def _states(n, seed=1):
    rng = np.random.default_rng(seed)
    y = np.zeros((n, STATE_SIZE))
    y[:, 3] = 2500.0
    y[:, 6:10] = random_quaternions(rng, n)
    y[:, 10:13] = rng.normal(scale=500.0, size=(n, 3))
    return y


@pytest.mark.parametrize("make,match", [
    (lambda: IntegratorConfig(dt_s=-1e-5), "dt_s"),
    (lambda: IntegratorConfig(method="euler"), "unknown integrator method"),
    (lambda: IntegratorConfig(method="adaptive", atol={"position_m": 1e-6}), "missing"),
    (lambda: StopConditions(), "no stop condition"),
    (lambda: StopConditions(distance_m=-3.0), "distance_m"),
    (lambda: FlightConfig(), "no stop condition"),
    (lambda: EnvironmentConfig(atmosphere="martian"), "unknown atmosphere"),
    (lambda: EnvironmentConfig(wind_m_s=(1.0, 2.0)), "wind_m_s"),
    (lambda: FlightConfig(stops=STOP, drift_stations_m=(20.0, 10.0)), "strictly increasing"),
    (lambda: FlightConfig(stops=STOP, drift_stations_m=(0.0, 20.0)), "drift_stations_m must be positive"),
    (lambda: FlightConfig(stops=STOP, history_every=-1), "history_every"),
    (lambda: Body(-1.0, np.eye(3)), "mass_kg"),
    (lambda: Body(1.0, np.eye(2)), r"shape \(3, 3\)"),
    (lambda: Body(1.0, np.diag([1.0, 1.0, 3.0])), "triangle inequality"),
    (lambda: Body(1.0, [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]]), "symmetric"),
    (lambda: ConstantDrag(-1.0, 1e-4), "cd"),
    (lambda: InitialState(velocity_m_s=(1.0, 2.0)), "velocity_m_s"),
])
def test_bad_configuration_is_refused_with_a_named_error(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_batch_inputs(fragment_body):
    cfg = FlightConfig(stops=STOP)
    with pytest.raises(ValueError, match=r"shape \(n, 13\)"):
        fly_batch(fragment_body, NoAero(), np.zeros((3, 12)), cfg)
    y = _states(3)
    y[1, 4] = np.nan
    with pytest.raises(ValueError, match="row 1"):
        fly_batch(fragment_body, NoAero(), y, cfg)
    with pytest.raises(ValueError, match=r"scale must have shape \(n,\) = \(3,\)"):
        fly_batch(fragment_body, NoAero(), _states(3), cfg, scale=[1.0, 2.0])
    with pytest.raises(ValueError, match=r"scale\[2\]"):
        fly_batch(fragment_body, NoAero(), _states(3), cfg, scale=[1.0, 2.0, 0.0])
    with pytest.raises(ValueError, match="damping"):
        fly_batch(fragment_body, table_from_field(linear_field()), _states(1),
                  FlightConfig(stops=STOP, rate_damping=True))


@pytest.mark.parametrize("kernel", ["lanes", "scalar"])
def test_an_empty_batch_gives_empty_results(fragment_body, kernel):
    """No members is not an error: every per-member array comes back with 0 rows (it used to
    raise numpy's 'need at least one array to concatenate')."""
    cfg = FlightConfig(stops=STOP, drift_stations_m=(20.0,), history_every=10)
    res = fly_batch(fragment_body, table_from_field(linear_field()), np.zeros((0, STATE_SIZE)), cfg,
                    kernel=kernel)
    assert res.kernel == kernel
    assert res.position_m.shape == (0, 3) and res.steps.shape == (0,) and res.station_drift_m.shape == (0, 1)
    assert res.histories == []


@pytest.mark.slow
def test_results_do_not_depend_on_chunking_or_processes(fragment_body):
    table = table_from_field(linear_field())
    y = _states(40)
    cfg = FlightConfig(stops=STOP, drift_stations_m=(20.0, 40.0, 60.0))
    one = fly_batch(fragment_body, table, y, cfg, workers=1)
    pool = fly_batch(fragment_body, table, y, cfg, workers=2)
    part = fly_batch(fragment_body, table, y[13:17], cfg, workers=1)
    for name in ("position_m", "velocity_m_s", "quaternion", "omega_body_rad_s", "time_s", "steps",
                 "station_drift_m"):
        ref = getattr(one, name)
        np.testing.assert_array_equal(getattr(pool, name), ref, err_msg=f"{name}: 2 processes")
        np.testing.assert_array_equal(getattr(part, name), ref[13:17], err_msg=f"{name}: subset")


@pytest.mark.parametrize("method", ["rk4", "adaptive"])
def test_history_resumes_across_buffer_refills_without_changing_the_result(fragment_body, method):
    """history_every = 1 over thousands of steps fills the 2048-row buffer several times; the
    kernel pauses and resumes (with the adaptive step size and controller memory), and the
    trajectory is bit-identical to a run without history."""
    aero = linear_field()
    y = _states(2)
    integ = IntegratorConfig(method=method, rtol=1e-11, atol=1e-11)
    plain = fly_batch(fragment_body, aero, y, FlightConfig(stops=STOP, integrator=integ), workers=1)
    hist = fly_batch(fragment_body, aero, y, FlightConfig(stops=STOP, integrator=integ, history_every=1),
                     workers=1)
    assert plain.steps.min() > 2 * 2048, "the buffer must refill at least twice"
    np.testing.assert_array_equal(hist.position_m, plain.position_m)
    np.testing.assert_array_equal(hist.steps, plain.steps)
    np.testing.assert_array_equal(hist.rejected_steps, plain.rejected_steps)
    for i, h in enumerate(hist.histories):
        assert h.shape == (plain.steps[i] + 1, 14), "initial point, every step, the stop point"
        assert np.all(np.diff(h[:, 0]) > 0), "history times increase"
        assert h[-1, 0] == hist.time_s[i]
    every = fly_batch(fragment_body, aero, y, FlightConfig(stops=STOP, integrator=integ, history_every=100),
                      workers=1)
    for h_all, h_dec in zip(hist.histories, every.histories, strict=True):
        np.testing.assert_array_equal(h_dec[:-1], h_all[:-1][::100], err_msg="every 100th step")


def test_scale_equals_flying_the_scaled_body(fragment_body):
    table = table_from_field(linear_field())
    y = _states(2)
    s = 0.6
    scaled = fly_batch(fragment_body, table, y, FlightConfig(stops=STOP), scale=[s, s], workers=1)
    body_s = Body(fragment_body.mass_kg * s**3, fragment_body.inertia_kg_m2 * s**5)
    table_s = CoefficientTable(table.mach, table.alpha_deg, table.beta_deg, table.coefficients,
                               table.reference_area_m2 * s**2, table.reference_length_m * s)
    direct = fly_batch(body_s, table_s, y, FlightConfig(stops=STOP), workers=1)
    np.testing.assert_allclose(scaled.position_m, direct.position_m, rtol=1e-12, atol=1e-12)


def test_rate_damping_gives_the_exponential_spin_decay(fragment_body):
    """Only a roll damping derivative Cl_p = D (per p L / U): with no force U is constant and
    I_xx dp/dt = q A L^2 D p / U when the body spins about a principal axis, so
    p(t) = p0 exp(0.5 rho U A L^2 D t / I_xx)."""
    body = Body(0.045, np.diag([25e-7, 79.2e-7, 57.8e-7]))
    base = table_from_field(linear_field())  # only its grid is used
    damping = np.zeros(base.coefficients.shape[:3] + (6, 3))
    d_lp = -0.3
    damping[..., 3, 0] = d_lp
    table = CoefficientTable(base.mach, base.alpha_deg, base.beta_deg, np.zeros_like(base.coefficients),
                             3.6e-4, 0.044, damping=damping)
    u, p0, t_end = 2000.0, 3000.0, 0.01
    cfg = FlightConfig(stops=StopConditions(time_s=t_end), rate_damping=True)
    r = fly(body, table, InitialState(velocity_m_s=(u, 0, 0), omega_body_rad_s=(p0, 0, 0)), cfg)
    rho = 101325.0 / (287.097 * 298.0)
    k = 0.5 * rho * u * 3.6e-4 * 0.044**2 * d_lp / 25e-7
    assert r.omega_body_rad_s[0] == pytest.approx(p0 * np.exp(k * t_end), rel=1e-10), "roll damping decay"
    off = fly(body, table, InitialState(velocity_m_s=(u, 0, 0), omega_body_rad_s=(p0, 0, 0)),
              FlightConfig(stops=StopConditions(time_s=t_end)))
    assert off.omega_body_rad_s[0] == pytest.approx(p0, rel=1e-12), "rate_damping off ignores the derivatives"


@pytest.mark.parametrize("altitude,wind", [(10000.0, 0.0), (0.0, 150.0), (0.0, -150.0)])
def test_standard_atmosphere_and_wind_in_the_closed_form(fragment_body, altitude, wind):
    """Constant drag flying level along x at altitude h (standard atmosphere density) with a wind
    w along x: the relative speed u = v - w obeys m du/dt = -b u^2, so the stop on v = 1000 m/s
    is at t = m/b (1/(1000 - w) - 1/(2500 - w))."""
    cd, area = 1.0, 3.6e-4
    env = EnvironmentConfig(atmosphere="standard", start_altitude_m=altitude, wind_m_s=(wind, 0, 0))
    r = fly(fragment_body, ConstantDrag(cd, area), InitialState(velocity_m_s=(2500.0, 0, 0)),
            FlightConfig(stops=STOP, environment=env))
    rho = float(us1976(altitude)["density_kg_m3"])
    b = 0.5 * cd * rho * area
    m = fragment_body.mass_kg
    assert r.time_s == pytest.approx(m / b * (1 / (1000 - wind) - 1 / (2500 - wind)), rel=TOL.closed_form)
    assert r.distance_m == pytest.approx(wind * r.time_s + m / b * np.log((2500 - wind) / (1000 - wind)),
                                         rel=TOL.closed_form)


def test_to_dict_has_the_cli_keys(fragment_body):
    cfg = FlightConfig(stops=STOP, drift_stations_m=(20.0,))
    d = fly(fragment_body, NoAero(), InitialState(velocity_m_s=(900.0, 0, 0)), cfg).to_dict()
    for key in ("stop_reason", "time_s", "distance_m", "final_speed_m_s", "final_angular_speed_deg_s",
                "position_m", "velocity_m_s", "angular_velocity_body_rad_s", "steps", "quaternion",
                "stations"):
        assert key in d
    assert len(d["position_m"]) == 3 and len(d["angular_velocity_body_rad_s"]) == 3


def test_mach_outside_the_table_warns(fragment_body):
    from fragmodel.aero.table import MachClampWarning

    base = table_from_field(linear_field())
    table = CoefficientTable([2.0, 3.0], base.alpha_deg, base.beta_deg,
                             np.concatenate([base.coefficients] * 2), base.reference_area_m2,
                             base.reference_length_m)
    with pytest.warns(MachClampWarning, match="Mach range"):
        fly(fragment_body, table, InitialState(velocity_m_s=(2500.0, 0, 0)), FlightConfig(stops=STOP))


def test_adaptive_and_rk4_agree_on_a_table_flight():
    body = Body(0.045, table_5_1_inertia())
    table = table_from_field(linear_field())
    y = _states(3)
    rk4 = IntegratorConfig(dt_s=5e-6)
    adaptive = IntegratorConfig(method="adaptive", rtol=1e-9)
    rk = fly_batch(body, table, y, FlightConfig(stops=STOP, integrator=rk4), workers=1)
    ad = fly_batch(body, table, y, FlightConfig(stops=STOP, integrator=adaptive), workers=1)
    np.testing.assert_allclose(ad.distance_m, rk.distance_m, rtol=1e-5,
                               err_msg="two integrators on the same table: the bilinear table's kinks at "
                                       "cell edges limit both to ~1e-6 relative here (smooth fields: 1e-10)")


@pytest.mark.slow
def test_process_pool_is_reused_and_replaced_when_broken(fragment_body):
    """Consecutive parallel batches share one pool (no start cost per call); a pool whose worker
    was killed is replaced and the batch still gives the same result."""
    import os
    import signal

    from fragmodel.flight import pool as flight_pool

    y = _states(8)
    cfg = FlightConfig(stops=STOP)
    ref = fly_batch(fragment_body, linear_field(), y, cfg, workers=1)
    flight_pool.shutdown_pool()
    # explicitly the process pool: with parallel=None a caller that already runs threads (any
    # test process after the service tests) flies on threads instead of spawning a pool
    first = fly_batch(fragment_body, linear_field(), y, cfg, workers=2, parallel="processes")
    pool = flight_pool._POOL["pool"]
    second = fly_batch(fragment_body, linear_field(), y, cfg, workers=2, parallel="processes")
    assert flight_pool._POOL["pool"] is pool, "the second parallel call reuses the pool"
    for res in (first, second):
        np.testing.assert_array_equal(res.position_m, ref.position_m)
    victim = next(iter(pool._processes))
    os.kill(victim, signal.SIGKILL)
    third = fly_batch(fragment_body, linear_field(), y, cfg, workers=2, parallel="processes")
    np.testing.assert_array_equal(third.position_m, ref.position_m)
    assert flight_pool._POOL["pool"] is not pool, "a broken pool is replaced"
    flight_pool.shutdown_pool()
    assert "pool" not in flight_pool._POOL


def test_a_caller_owned_progress_bar_is_advanced_and_left_open(fragment_body):
    """A caller may fly several batches under one bar of n members: fly_batch advances a bar it
    is given by the members it flies and does not close it."""

    class Bar:
        def __init__(self):
            self.n, self.closed = 0, False

        def update(self, k):
            self.n += k

        def close(self):
            self.closed = True

    bar = Bar()
    # a time stop: without aerodynamics the horizontal-speed STOP is never reached, and the
    # members flew to the 20-million-step limit (25 s of the suite for a test of a counter)
    cfg = FlightConfig(stops=StopConditions(time_s=1e-3))
    fly_batch(fragment_body, NoAero(), _states(5), cfg, workers=1, progress=bar)
    fly_batch(fragment_body, NoAero(), _states(3), cfg, workers=1, progress=bar)
    assert bar.n == 8 and not bar.closed, f"bar advanced by {bar.n} (expected 8), closed={bar.closed}"
