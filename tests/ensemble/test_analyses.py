"""1DOF comparisons and the steady tumbling rate, against exact solutions."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fragmodel.ensemble.analyses import drag_constant, effective_cd, one_dof_block, steady_tumbling
from fragmodel.flight import ConstantDrag, EnvironmentConfig


def test_effective_cd_of_a_constant_is_the_constant():
    assert effective_cd([2.0, 4.0], [0.9, 0.9], 2500.0, 1000.0, 346.0) == pytest.approx(0.9, rel=1e-14)
    assert effective_cd([3.0], [1.3], 2500.0, 1000.0, 346.0) == pytest.approx(1.3, rel=1e-14)


def test_effective_cd_reproduces_the_mach_dependent_1dof_distance():
    """C_eff is defined so that the closed form (m/b) ln(v0/v1) equals the distance of
    m v dv/dr = -0.5 rho A C_D(v/a) v^2; check against a direct integration of that ODE."""
    mach, cd = np.array([2.0, 3.0, 5.0, 8.0]), np.array([1.2, 1.0, 0.9, 0.85])
    a, rho, area, m, v0, v1 = 340.0, 1.2, 1e-3, 0.045, 2500.0, 1000.0

    def rhs(r, v):
        return [-0.5 * rho * area * np.interp(v[0] / a, mach, cd) * v[0] / m]

    def hit(r, v):
        return v[0] - v1

    hit.terminal = True
    sol = solve_ivp(rhs, (0, 1e4), [v0], events=hit, rtol=1e-11, atol=1e-9)
    r_ode = sol.t_events[0][0]
    c = effective_cd(mach, cd, v0, v1, a)
    r_closed = m / drag_constant(c, rho, area) * np.log(v0 / v1)
    assert r_closed == pytest.approx(r_ode, rel=2e-5), "trapezoid on 200 log-speeds: < 2e-5 relative"


def test_one_dof_block_for_constant_drag():
    env = EnvironmentConfig()  # 298 K, 101325 Pa: rho = 1.1843 kg/m^3
    blk = one_dof_block(ConstantDrag(1.0, 1e-3), 0.045, 2500.0, 1000.0, env)
    rho = 101325.0 / (287.097 * 298.0)
    assert blk["density_kg_m3"] == pytest.approx(rho, rel=1e-12)
    expected = 0.045 / (0.5 * rho * 1e-3) * np.log(2.5)  # eq. C.8 inverted
    for k in ("mean", "min", "max"):
        assert blk[f"{k}_cd"] == 1.0
        assert blk[f"distance_{k}_cd_m"] == pytest.approx(expected, rel=1e-13)


def test_one_dof_bounds_for_a_table(table, fragment):
    blk = one_dof_block(table, fragment.mass.mass_kg, 2500.0, 1000.0, EnvironmentConfig())
    assert blk["min_cd"] < blk["mean_cd"] < blk["max_cd"]
    assert blk["distance_max_cd_m"] < blk["distance_mean_cd_m"] < blk["distance_min_cd_m"]


def test_steady_tumbling_definition():
    def case(w0, med):
        return {"initial_angular_speed_deg_s": w0, "final_angular_speed_deg_s": {"median": med}}

    s = steady_tumbling([case(0, 1e5), case(1e3, 1.1e5), case(1e4, 1e5), case(1e5, 1.5e5), case(1e6, 9e5)])
    assert s["steady_tumbling_rate_deg_s"] == 1e5
    assert s["follows_initial_from_deg_s"] == 1e5, "1.5e5 is within a factor 2 of 1e5"
    assert s["ratios"][0]["median_final_over_initial"] == pytest.approx(110.0)
    s2 = steady_tumbling([case(1e3, 1e5)])
    assert np.isnan(s2["steady_tumbling_rate_deg_s"]) and s2["follows_initial_from_deg_s"] is None


def test_size_scaling_matches_a_scaled_body():
    """v(L) = v0 exp(-C/L) equals eq. C.8 for the scaled body (m s^3, A s^2), for any volume split."""
    from fragmodel.ensemble.analyses import size_one_dof

    env = EnvironmentConfig()
    rho = 101325.0 / (287.097 * 298.0)
    m0, a0, L0, d, v0 = 0.045, 4e-4, 0.044, 25.0, 2500.0
    L = np.array([0.01, 0.03, 0.05])
    for vol in (None, 5.8e-6):
        res = size_one_dof(ConstantDrag(0.9, a0), m0, L0, L, d, v0, env, volume_m3=vol)
        s = L / L0
        direct = v0 * np.exp(-0.5 * 0.9 * rho * a0 * s ** 2 * d / (m0 * s ** 3))
        assert np.allclose(res["speed_m_s"], direct, rtol=1e-13, atol=0)
        assert np.allclose(res["C_m"], 0.5 * 0.9 * rho * a0 * L0 * d / m0, rtol=1e-13)


def test_history_decimation_estimate():
    from fragmodel.ensemble.study import _history_every
    from fragmodel.flight import IntegratorConfig, StopConditions

    rk4 = IntegratorConfig(method="rk4", dt_s=1e-5)
    m, b, v0 = 0.045, 3.73e-4, 2500.0
    t = m / b * (1 / 1000.0 - 1 / 2500.0)  # eq. C.7 inverted: 0.0724 s
    hs = StopConditions(horizontal_speed_m_s=1000.0)
    assert _history_every(rk4, hs, m, b, v0, 400) == round(t / 1e-5 / 400)
    # no drag: the time stop (or d / v0) bounds the flight, so histories stay small
    assert _history_every(rk4, StopConditions(time_s=1.0), m, 0.0, v0, 400) == 250
    assert _history_every(rk4, StopConditions(distance_m=25.0), m, 0.0, v0, 400) == 2
    assert _history_every(IntegratorConfig(method="adaptive"), StopConditions(time_s=1.0), m, b, v0, 400) == 1


def _mach_table(mach, cd, area_m2, step_deg=15.0):
    """A real CoefficientTable with an orientation-independent drag C_F = -cd_k d at Mach k."""
    from fragmodel.aero.table import CoefficientTable, direction_grid
    from fragmodel.frames import flight_direction

    alpha, beta = direction_grid(step_deg)
    a, b = np.meshgrid(np.deg2rad(alpha), np.deg2rad(beta), indexing="ij")
    d = flight_direction(a, b)
    coef = np.zeros((len(mach),) + d.shape[:2] + (6,))
    coef[..., :3] = -np.asarray(cd, float)[:, None, None, None] * d[None]
    return CoefficientTable(list(mach), alpha, beta, coef, area_m2, 0.044)


@pytest.mark.parametrize("mach, cd", [
    ([2.0, 6.0], [1.3, 0.9]),  # two Mach numbers: C_D linear between, clamped outside (M 7.2 at start)
    ([0.6, 1.0, 1.2, 2.0, 3.0, 5.0, 8.0], [0.5, 0.95, 1.05, 1.2, 1.0, 0.9, 0.85]),  # subsonic drop
])
def test_size_one_dof_with_mach_dependent_drag_solves_the_1dof_ode(mach, cd):
    """With C_D(M) varying (a real multi-Mach table, through drag_by_mach, no stand-in), the size
    curve's speed after d is the solution of m v dv/dr = -0.5 rho A C_D(v/a) v^2 for the scaled
    body (direct integration, the table's linear-in-Mach interpolation clamped at its ends, as the
    flight kernel does); small fragments slow the most, where a fixed 4-iteration loop was 3e-4
    off at 0.5 cm. Bar 1e-5: the 200-point trapezoid of the effective C_D (1.3e-6 at 0.5 cm)."""
    import fragmodel.ensemble.analyses as an

    mach, cd = np.asarray(mach), np.asarray(cd)
    area0 = 4e-4
    table = _mach_table(mach, cd, area0)
    per = an.drag_by_mach(table)
    for key in ("mean_cd", "min_cd", "max_cd"):
        np.testing.assert_allclose(per[key], cd, rtol=1e-12, err_msg=f"{key} per Mach of the table")
    env = EnvironmentConfig()
    rho, a = an.air_state(env)
    m0, L0, d, v0 = 0.045, 0.044, 25.0, 2500.0
    lengths = np.array([0.005, 0.01, 0.02, 0.05])
    got = an.size_one_dof(table, m0, L0, lengths, d, v0, env)["speed_m_s"]
    for Lk, v in zip(lengths, got, strict=True):
        s = Lk / L0
        m, area = m0 * s ** 3, area0 * s ** 2
        k = 0.5 * rho * area / m
        sol = solve_ivp(lambda r, y, k=k: [-k * np.interp(y[0] / a, mach, cd) * y[0]],
                        (0.0, d), [v0], rtol=1e-12, atol=1e-10)
        assert v == pytest.approx(sol.y[0, -1], rel=1e-5), f"L = {Lk} m: {v} vs ODE {sol.y[0, -1]}"


def test_one_dof_block_of_a_two_mach_table_is_the_mach_dependent_distance():
    """The orientation study's 1DOF distances for a real two-Mach table (Mach 2 and 6): the
    effective C_D's closed form must give the distance of m v dv/dr = -0.5 rho A C_D(v/a) v^2
    from 2.5 to 1 km/s (Mach 7.2 -> 2.9: clamped at 6 first, then linear), 2e-5 (trapezoid)."""
    import fragmodel.ensemble.analyses as an

    mach, cd, area, m = np.array([2.0, 6.0]), np.array([1.3, 0.9]), 3.6e-4, 0.045
    env = EnvironmentConfig()
    rho, a = an.air_state(env)
    blk = one_dof_block(_mach_table(mach, cd, area), m, 2500.0, 1000.0, env)
    assert blk["per_mach"]["mach"] == [2.0, 6.0]

    def hit(r, v):
        return v[0] - 1000.0

    hit.terminal = True
    sol = solve_ivp(lambda r, v: [-0.5 * rho * area * np.interp(v[0] / a, mach, cd) * v[0] / m],
                    (0, 1e4), [2500.0], events=hit, rtol=1e-11, atol=1e-9)
    r_ode = sol.t_events[0][0]
    for key in ("mean", "min", "max"):
        assert blk[f"distance_{key}_cd_m"] == pytest.approx(r_ode, rel=2e-5), key
    assert 0.9 < blk["mean_cd"] < 1.3 and blk["mean_cd"] != pytest.approx(0.9, abs=1e-3), (
        "both Mach numbers enter (a first-Mach-only bug gives 1.3, a last-only 0.9)")
