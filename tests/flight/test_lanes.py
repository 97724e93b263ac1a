"""The batched-lane kernel (fragmodel.flight.lanes) against the scalar kernel, member by member.

Equality is exact (``assert_array_equal``), not a tolerance: the lane kernel performs every
floating-point operation of the scalar kernel in the same order on the same operands (no fused
multiply-add, no reassociation, divisions kept), so any difference in any bit is a bug. The
flights are short (milliseconds of flight, hundreds of steps) so that the whole file runs in
seconds; they cover every model and every stop kind the scalar kernel has.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from fragmodel.aero.table import CoefficientTable
from fragmodel.flight import (
    ConstantDrag,
    EnvironmentConfig,
    FlightConfig,
    IntegratorConfig,
    NoAero,
    StopConditions,
    fly_batch,
)
from fragmodel.flight import kernels as K
from fragmodel.flight import lanes as L
from fragmodel.flight.state import STATE_SIZE, STOP_REASONS
from fragmodel.frames import random_quaternions

from .conftest import linear_field, table_from_field

# Some cases leave the table's Mach range on purpose (the clamp counts are compared).
pytestmark = pytest.mark.filterwarnings("ignore::fragmodel.aero.table.MachClampWarning")

FIELDS = ("stop_code", "time_s", "position_m", "velocity_m_s", "quaternion", "omega_body_rad_s", "steps",
          "rejected_steps", "mach_clamped_evaluations", "station_drift_m", "station_speed_m_s",
          "station_angular_speed_rad_s", "station_time_s", "range_crossings")


def _states(n, seed=7, speed=2500.0, spin=400.0):
    rng = np.random.default_rng(seed)
    y = np.zeros((n, STATE_SIZE))
    y[:, 3] = speed
    y[:, 4:6] = rng.normal(scale=20.0, size=(n, 2))
    y[:, 6:10] = random_quaternions(rng, n)
    y[:, 10:13] = rng.normal(scale=spin, size=(n, 3))
    return y


def _mach_table(damping: bool = False, step_deg: float = 10.0) -> CoefficientTable:
    """A rough table that changes with Mach (4 Mach values), so the cell weights, the Mach
    interval and the blend all matter; optional rate derivatives."""
    base = table_from_field(linear_field(seed=5), step_deg=step_deg, mach=(2.0, 3.0, 5.0, 7.5))
    rng = np.random.default_rng(11)
    coef = base.coefficients * np.array([1.3, 1.0, 0.85, 0.7])[:, None, None, None]
    coef = coef + 0.05 * rng.standard_normal(coef.shape)
    damp = None
    if damping:
        damp = -0.05 + 0.02 * rng.standard_normal(coef.shape[:3] + (6, 3))
    return CoefficientTable(base.mach, base.alpha_deg, base.beta_deg, coef, base.reference_area_m2,
                            base.reference_length_m, damping=damp)


TABLE = _mach_table()
TABLE_DAMPED = _mach_table(damping=True)


def _assert_same(a, b, what):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name),
                                      err_msg=f"{what}: {name} differs between the lane and scalar kernels")


def _compare(body, aero, y, cfg, scale=None, lanes=(4, 16)):
    ref = fly_batch(body, aero, y, cfg, scale=scale, workers=1, kernel="scalar")
    assert ref.kernel == "scalar"
    for k in lanes:
        got = fly_batch(body, aero, y, cfg, scale=scale, workers=1, kernel="lanes", lanes=k)
        assert got.kernel == "lanes" and got.kernel_note is None
        _assert_same(got, ref, f"{k} lanes")
    return ref


T_SHORT = StopConditions(time_s=2e-3)

CASES = {
    # name: (aero, config, states, expected stop reasons)
    "mach table, constant atmosphere, horizontal-speed stop": (
        TABLE, FlightConfig(stops=StopConditions(horizontal_speed_m_s=2300.0, time_s=0.05)),
        _states(13), {"horizontal_speed"}),
    "mach table below its range (clamped), speed stop": (
        TABLE, FlightConfig(stops=StopConditions(speed_m_s=640.0, time_s=0.02)),
        np.where(np.arange(9)[:, None] < 4, _states(9, speed=2300.0), _states(9, speed=650.0, spin=50.0)),
        {"speed", "time"}),
    "rate damping": (
        TABLE_DAMPED, FlightConfig(stops=T_SHORT, rate_damping=True), _states(11, spin=3000.0), {"time"}),
    "standard atmosphere, gravity, wind, ground stop": (
        TABLE, FlightConfig(stops=StopConditions(ground=True, time_s=0.2),
                            environment=EnvironmentConfig(atmosphere="standard", start_altitude_m=40.0,
                                                          gravity=True, wind_m_s=(30.0, -12.0, 4.0))),
        _states(10) + np.r_[np.zeros(5), -900.0, np.zeros(7)], {"ground"}),
    "distance stop with drift stations": (
        TABLE, FlightConfig(stops=StopConditions(distance_m=4.0), drift_stations_m=(0.5, 1.7, 3.0, 4.0, 9.0)),
        _states(7), {"distance"}),
    "max_steps": (
        TABLE, FlightConfig(stops=StopConditions(time_s=1.0), integrator=IntegratorConfig(max_steps=123)),
        _states(6), {"max_steps"}),
    "constant drag, standard atmosphere at altitude": (
        ConstantDrag(1.1, 3.6e-4), FlightConfig(stops=StopConditions(speed_m_s=2400.0),
                                                environment=EnvironmentConfig(atmosphere="standard",
                                                                              start_altitude_m=8000.0)),
        _states(5), {"speed"}),
    "linear coefficients, wind": (
        linear_field(), FlightConfig(stops=T_SHORT, drift_stations_m=(1.0, 2.0),
                                     environment=EnvironmentConfig(wind_m_s=(-50.0, 20.0, 0.0))),
        _states(6), {"time"}),
    "scaled step, range spheres, rate damping, standard atmosphere, gravity, wind, ground": (
        TABLE_DAMPED, FlightConfig(
            stops=StopConditions(ground=True, time_s=0.05), rate_damping=True,
            range_stations_m=(0.5, 1.0, 3.0, 7.0, 15.0, 40.0, 90.0),
            integrator=IntegratorConfig(step="scaled", lengths_per_step=3.0, rad_per_step=0.2),
            environment=EnvironmentConfig(atmosphere="standard", start_altitude_m=1.0, gravity=True,
                                          wind_m_s=(5.0, -3.0, 0.0))),
        _states(12, spin=2000.0) + np.r_[np.zeros(5), -30.0, np.zeros(7)], {"ground", "time"}),
    "no aerodynamics, gravity, ground": (
        NoAero(), FlightConfig(stops=StopConditions(ground=True),
                               environment=EnvironmentConfig(start_altitude_m=0.2, gravity=True)),
        _states(5, speed=30.0), {"ground"}),
}


@pytest.mark.parametrize("name", list(CASES))
def test_lanes_equal_the_scalar_kernel_bit_for_bit(fragment_body, name):
    aero, cfg, y, reasons = CASES[name]
    ref = _compare(fragment_body, aero, y, cfg)
    assert set(ref.stop_reason) == reasons, f"{name}: the case must exercise its stop kind"
    assert np.all(ref.steps > 0)
    if "clamped" in name:
        assert np.any(ref.mach_clamped_evaluations > 0), "the case must leave the table's Mach range"
        assert np.any(ref.mach_clamped_evaluations == 0), "and some members must stay inside it"
    if "stations" in name:
        assert np.isfinite(ref.station_drift_m[:, :4]).all() and np.isnan(ref.station_drift_m[:, 4]).all()


def test_size_scaling_equals(fragment_body):
    y = _states(12)
    scale = np.linspace(0.4, 2.5, 12)
    _compare(fragment_body, TABLE, y, FlightConfig(stops=T_SHORT, drift_stations_m=(2.0,)), scale=scale)


def test_many_mach_values_crossed_in_flight(fragment_body):
    """The kept per-lane Mach interval (lanes._lane_mach): a 9-Mach table, members slowing from
    Mach 7.3 through every grid value to below the table, others starting inside or below it,
    one whose state overflows (a NaN Mach number in its lane); bit for bit the scalar kernel's
    interval search, with lanes refilled and compacted (3 lanes for 11 members)."""
    grid = (1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 7.5)
    base = table_from_field(linear_field(seed=5), step_deg=10.0, mach=grid)
    rng = np.random.default_rng(3)
    coef = base.coefficients * np.linspace(1.4, 0.7, 9)[:, None, None, None]
    coef = coef + 0.05 * rng.standard_normal(coef.shape)
    table = CoefficientTable(base.mach, base.alpha_deg, base.beta_deg, coef, base.reference_area_m2,
                             base.reference_length_m)
    y = _states(11)
    y[3, 3] = 1500.0  # starts inside the table
    y[6, 3] = 300.0  # starts below it
    y[8, 10:13] = 1e160  # overflows in its first step: stop "failed" after 0 steps
    cfg = FlightConfig(stops=StopConditions(speed_m_s=250.0, time_s=0.4))
    scale = np.full(11, 0.05)  # a 2 mm fragment: slows through the whole Mach range in ~3,000 steps
    ref = _compare(fragment_body, table, y, cfg, scale=scale, lanes=(3, 32))
    assert list(ref.stop_reason).count("speed") >= 9 and ref.stop_reason[8] == "failed"
    assert np.all(ref.mach_clamped_evaluations[[0, 1, 2, 4]] > 0), "members must leave the table at the end"


def test_stops_at_the_start_failures_and_stations_at_the_start(fragment_body):
    """A member already past its stop condition, one whose state overflows (stop "failed"), one
    starting exactly on a drift station, mixed with ordinary members: the lane refills around them."""
    y = _states(9)
    y[2, 3] = 900.0  # below the horizontal-speed stop at the start
    y[5, 10:13] = 1e160  # omega x (I omega) overflows: non-finite derivative, stop "failed"
    y[7, 0] = 1.5  # on the first station
    cfg = FlightConfig(stops=StopConditions(horizontal_speed_m_s=1000.0, time_s=1e-3),
                       drift_stations_m=(1.5, 2.0))
    ref = _compare(fragment_body, TABLE, y, cfg, lanes=(1, 3, 16))
    reasons = list(ref.stop_reason)
    assert reasons[2] == "horizontal_speed" and ref.steps[2] == 0
    assert reasons[5] == "failed"
    assert ref.station_time_s[7, 0] == 0.0
    assert reasons.count("time") == 7


def test_masked_tail_lanes_and_refill_do_not_change_members(fragment_body):
    """n not a multiple of the lanes, members of very different lengths (so lanes empty and are
    refilled at different steps, and the last ones run compacted): every lane count gives the
    scalar kernel's bits, and so does each member flown alone."""
    y = _states(37, spin=2000.0)
    y[:, 3] = np.linspace(1200.0, 2600.0, 37)[::-1]
    cfg = FlightConfig(stops=StopConditions(horizontal_speed_m_s=1100.0, time_s=0.1))
    ref = _compare(fragment_body, TABLE, y, cfg, lanes=(1, 5, 8, 32, 64))
    assert ref.steps.max() > 5 * ref.steps.min(), "members must differ in length"
    for i in (0, 17, 36):
        alone = fly_batch(fragment_body, TABLE, y[i:i + 1], cfg, workers=1)
        assert alone.kernel == "lanes"
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(alone, name)[0], getattr(ref, name)[i],
                                          err_msg=f"member {i} alone: {name}")


@pytest.mark.parametrize("parallel", [None, "threads", "processes"])
def test_parallel_lanes_equal_one_worker(fragment_body, parallel):
    """Two workers fly interleaved chunks (members 0, 2, 4, ... and 1, 3, 5, ...); the results,
    stations and histories come back in member order, bit for bit those of one worker. The
    default (None) is threads."""
    y = _states(41)
    y[::3, 10:13] = 5e4  # every third member spins: members of very different lengths
    cfg = FlightConfig(stops=T_SHORT, drift_stations_m=(1.0, 3.0), history_every=50)
    one = fly_batch(fragment_body, TABLE, y, cfg, workers=1)
    two = fly_batch(fragment_body, TABLE, y, cfg, workers=2, parallel=parallel)
    assert one.kernel == two.kernel == "lanes" and two.parallel == (parallel or "threads")
    _assert_same(two, one, f"2 workers, {parallel}")
    np.testing.assert_array_equal(two.station_drift_m, one.station_drift_m)
    assert len(two.histories) == len(one.histories) == 41
    for i, (h2, h1) in enumerate(zip(two.histories, one.histories, strict=True)):
        np.testing.assert_array_equal(h2, h1, err_msg=f"member {i}: history")


@pytest.mark.parametrize("every", [1, 7, 1000])
def test_histories_equal_the_scalar_kernels(fragment_body, every):
    """The same history points (start, every k-th step, the stop), bit for bit, with members
    stopping at the start, failing, and stopping on a located event inside a step."""
    y = _states(11)
    y[2, 3] = 900.0
    y[5, 10:13] = 1e160
    cfg = FlightConfig(stops=StopConditions(horizontal_speed_m_s=2350.0, time_s=5e-3), history_every=every)
    ref = fly_batch(fragment_body, TABLE, y, cfg, workers=1, kernel="scalar")
    for k in (3, 32):
        got = fly_batch(fragment_body, TABLE, y, cfg, workers=1, lanes=k)
        assert got.kernel == "lanes"
        _assert_same(got, ref, f"history every {every}, {k} lanes")
        assert len(got.histories) == len(ref.histories) == 11
        for i, (a, b) in enumerate(zip(got.histories, ref.histories, strict=True)):
            np.testing.assert_array_equal(a, b, err_msg=f"member {i}: history rows")
    assert ref.histories[2].shape[0] == 1, "stopped at the start: one point"
    assert {"horizontal_speed", "time", "failed"} <= set(ref.stop_reason)


def _fly_in_daemon(queue):
    from fragmodel.flight import Body

    from .conftest import table_5_1_inertia

    body = Body(0.045, table_5_1_inertia())
    res = fly_batch(body, TABLE, _states(40), FlightConfig(stops=T_SHORT), workers=2)
    queue.put((res.parallel, res.position_m))


def test_a_daemonic_process_flies_on_threads(fragment_body):
    """A Celery prefork child is daemonic and may not start processes: workers=2 there runs on
    threads (it used to raise) and gives the same members."""
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_fly_in_daemon, args=(queue,), daemon=True)
    proc.start()
    parallel, pos = queue.get(timeout=120)
    proc.join(timeout=30)
    assert parallel == "threads"
    ref = fly_batch(fragment_body, TABLE, _states(40), FlightConfig(stops=T_SHORT), workers=1)
    np.testing.assert_array_equal(pos, ref.position_m)


def test_unsupported_features_fall_back_to_the_scalar_kernel_and_say_so(fragment_body):
    y = _states(3)
    adaptive = FlightConfig(stops=T_SHORT, integrator=IntegratorConfig(method="adaptive"))
    res = fly_batch(fragment_body, TABLE, y, adaptive, workers=1)
    assert res.kernel == "scalar" and "adaptive" in res.kernel_note
    plain = fly_batch(fragment_body, TABLE, y, FlightConfig(stops=T_SHORT), workers=1)
    assert plain.kernel == "lanes" and plain.kernel_note is None, "RK4 is laned by default"
    with pytest.raises(ValueError, match="kernel='lanes' is not possible.*adaptive"):
        fly_batch(fragment_body, TABLE, y, adaptive, workers=1, kernel="lanes")
    with pytest.raises(ValueError, match="kernel must be one of"):
        fly_batch(fragment_body, TABLE, y, adaptive, kernel="simd")
    with pytest.raises(ValueError, match="lanes must be an integer"):
        fly_batch(fragment_body, TABLE, y, plain_cfg := FlightConfig(stops=T_SHORT), lanes=0)
    with pytest.raises(ValueError, match="parallel must be one of"):
        fly_batch(fragment_body, TABLE, y, plain_cfg, parallel="gpu")


def test_lane_support_refuses_a_table_whose_alpha_grid_the_two_selects_cannot_wrap():
    cfg = FlightConfig(stops=T_SHORT)
    coef = np.zeros((1, 36, 19, 6))
    da = 2 * np.pi / 36
    def aero(alpha0):
        return K.Aero(K.AERO_TABLE, 0.0, coef, np.ones(1), alpha0, da, -np.pi / 2, np.pi / 18, False)

    assert L.lane_support(cfg, aero(-np.pi)) is None
    assert "first alpha" in L.lane_support(cfg, aero(3.5 * np.pi))
    padded = L.pad_table(np.arange(2 * 3 * 2 * 1, dtype=float).reshape(2, 3, 2, 1))
    np.testing.assert_array_equal(padded.reshape(2, 4, 2, 1)[:, 3], padded.reshape(2, 4, 2, 1)[:, 0])


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("flags"):
                    return "avx2" in line.split()
    except OSError:
        pass
    return False


@pytest.mark.skipif(not _has_avx2(), reason="the lane kernel's speed needs AVX2 (no avx2 in /proc/cpuinfo)")
def test_lane_kernel_is_at_least_twice_the_scalar_kernel(fragment_body):
    """The guard against numba silently staying scalar (a ratio in the same process, not a time):
    the same 64 members, CPU time of each kernel, the best of interleaved runs (the machine is
    shared; the best run is the one least disturbed). Measured ratio ~2.5-3x (docs/benchmarks.md)."""
    assert L.NOALIAS, "numba's noalias option could not be enabled: the lanes cannot vectorise the gathers"
    y = _states(64)
    cfg = FlightConfig(stops=StopConditions(time_s=1e-2))
    best = {"scalar": np.inf, "lanes": np.inf}
    for kernel in best:
        fly_batch(fragment_body, TABLE, y[:2], cfg, workers=1, kernel=kernel)  # compile / load
    for _ in range(7):
        for kernel in best:
            t0 = time.process_time()
            fly_batch(fragment_body, TABLE, y, cfg, workers=1, kernel=kernel)
            best[kernel] = min(best[kernel], time.process_time() - t0)
    ratio = best["scalar"] / best["lanes"]
    assert ratio >= 2.0, f"lane kernel only {ratio:.2f}x the scalar kernel (CPU s: {best})"


def test_stop_reason_codes_are_the_scalar_kernels():
    assert STOP_REASONS[K.N_EVENTS + 1] == "max_steps"
