"""run_hazard / fly_members: the whole chain (source -> shapes and tables -> 6DOF flights that
record range-sphere crossings -> members -> analysis) on real flights.

The isotropic validation source (vacuum, no gravity, no ground) has an exact answer: the
in-flight density at range R is N0 / (4 pi R^2) in every sector, every crossing carries the
launch energy, and the hazardous fragment distance is sqrt(N0 / (4 pi q_crit)). The cylinder
cases use a small table and a few hundred members so that the file runs in seconds.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import stats

from fragmodel.hazard.config import parse_hazard
from fragmodel.hazard.criteria import HAZARDOUS_DENSITY_M2
from fragmodel.hazard.run import build_shapes, fly_members, run_hazard

pytestmark = pytest.mark.filterwarnings("ignore::fragmodel.aero.table.MachClampWarning")

ISO = {
    "source": {"kind": "isotropic", "n_fragments": 5000.0, "mass_kg": 0.01, "speed_m_s": 1000.0},
    "aero": {"kind": "none"},
    "flight": {"gravity": False, "ground": False, "step": "fixed", "dt_s": 2e-3},
    "ensemble": {"n": 12000, "seed": 3},
    "grid": {"r_min_m": 20.0, "r_max_m": 400.0, "sectors": 8},
    "output": {"bootstrap": 100},
}

CYL = {
    "source": {"kind": "cylinder", "inner_diameter_m": 0.05, "wall_thickness_m": 0.005, "length_m": 0.15,
               "casing_density_kg_m3": 7850.0, "charge_density_kg_m3": 1630.0, "explosive": "TNT",
               "height_m": 1.0},
    "shapes": [{"kind": "example", "fraction": 0.6}, {"kind": "chunky", "seed": 1, "fraction": 0.4}],
    "aero": {"kind": "table", "mach": [0.5, 1.2, 3.0, 6.0], "step_deg": 30.0, "rate_damping": True},
    "flight": {},
    "ensemble": {"n": 120, "seed": 5},
    "grid": {"r_min_m": 5.0, "r_max_m": 1500.0, "sectors": 4},
    "output": {"bootstrap": 50},
}


@pytest.fixture(scope="module")
def iso():
    return run_hazard(parse_hazard(ISO), progress=False)


def test_isotropic_source_gives_the_inverse_square_law_sector_by_sector(iso):
    a = iso.analysis
    grid = iso.grid
    n0 = ISO["source"]["n_fragments"]
    expected = n0 / (4.0 * math.pi * grid.centres_m[:, None] ** 2)
    # Poisson counts per cell: members in the cell = q * band area * n / N0; chi-squared over
    # the cells at the 0.1 % level (a /(4 R^2) density, pitfall 3, is off by pi: chi2 ~ 1e5).
    n = iso.n
    band = grid.sphere_area_m2
    observed = a.inflight_density_m2 * band * n / n0
    exp_counts = expected * band * n / n0
    chi2 = float(np.sum((observed - exp_counts) ** 2 / exp_counts))
    dof = observed.size
    assert chi2 < stats.chi2.ppf(0.999, dof), f"chi2 {chi2:.1f} over {dof} cells"
    np.testing.assert_array_equal(a.inflight_density_m2, a.hazardous_inflight_density_m2,
                                  err_msg="every crossing carries 5000 J: all hazardous")
    assert not np.any(iso.members.landed) and np.all(a.ground_density_m2 == 0)


def test_isotropic_hfd_follows_from_the_density(iso):
    n0 = ISO["source"]["n_fragments"]
    exact = math.sqrt(n0 / (4.0 * math.pi * HAZARDOUS_DENSITY_M2))  # 149.0 m
    hfd = iso.analysis.to_dict()["hfd_m"]
    lo, hi = hfd["ci95"]
    # The interval is a 95 % one: the exact value may fall outside it 1 time in 20; 3 % is 4
    # standard errors of the pooled count of ~2,000 members in the band at that ring.
    assert abs(hfd["value"] - exact) / exact < 0.03, (hfd, exact)
    assert lo < hfd["value"] < hi
    assert iso.to_summary()["hfd_m"]["value"] == hfd["value"]


def test_crossings_are_the_straight_lines(iso):
    m = iso.members
    r = m.range_m
    np.testing.assert_allclose(m.cross_time_s, np.broadcast_to(r / 1000.0, m.cross_time_s.shape), rtol=1e-9)
    np.testing.assert_allclose(m.cross_elevation_deg, np.repeat(m.launch_elevation_deg[:, None], r.size, 1),
                               atol=1e-7)
    d = np.abs((m.cross_azimuth_deg - m.launch_azimuth_deg[:, None] + 180.0) % 360.0 - 180.0)
    assert np.all(d < 1e-7)
    np.testing.assert_allclose(m.cross_energy_j, 5000.0, rtol=1e-12)


@pytest.fixture(scope="module")
def cylinder():
    cfg = parse_hazard(CYL)
    return cfg, run_hazard(cfg, progress=False)


def test_weights_add_up_to_the_fragment_count(cylinder):
    cfg, res = cylinder
    n0 = res.source["n_fragments"]
    assert math.isclose(float(np.sum(res.members.weight)), n0, rel_tol=1e-12)
    assert set(np.unique(res.members.shape)) == {"example", "chunky-1"}


def test_full_flights_land_with_their_impacts(cylinder):
    _, res = cylinder
    m = res.members
    assert np.count_nonzero(m.landed) == m.n, "every member of a full flight reaches the ground"
    np.testing.assert_allclose(m.impact_range_m, np.hypot(m.impact_x_m, m.impact_y_m))
    assert np.all(m.impact_angle_deg > 0), "fragments arrive going down"
    e = 0.5 * m.mass_kg * m.impact_speed_m_s ** 2
    np.testing.assert_allclose(m.impact_energy_j, e)
    # the grid's ring areas are exact: the ground density integrates back to the landings inside it
    a = res.analysis
    inside = (m.impact_range_m >= res.grid.edges_m[0]) & (m.impact_range_m < res.grid.edges_m[-1])
    total = float(np.sum(a.ground_density_m2 * res.grid.cell_area_m2))
    assert math.isclose(total, float(np.sum(m.weight[inside])), rel_tol=1e-9)


def test_summary_has_the_keys_scripts_rely_on(cylinder):
    _, res = cylinder
    s = res.to_summary()
    for path in ("source.n_fragments", "source.initial_speed_m_s", "source.mott.mu_kg",
                 "source.mott.mean_mass_kg", "hfd_m.value", "hfd_m.ci95", "hfd_m.by_sector", "tp12.hfd_m",
                 "policy.hfd_m", "warnings"):
        d = s
        for k in path.split("."):
            assert k in d, path
            d = d[k]
    assert len(s["hfd_m"]["by_sector"]) == 4
    assert s["policy"]["label"] == "policy" and s["policy"]["hfd_m"] > 0
    assert s["convergence"]["n"] == [30, 120]
    assert any("subsonic" in w for w in s["warnings"]), "flights below the computed Mach are flagged"


def test_a_member_does_not_depend_on_the_study_size():
    # The first n members of a study of 3n are a study of n, bit for bit (issue 24's extension).
    cfg = parse_hazard({**CYL, "ensemble": {"n": 30, "seed": 5}})
    source, grid = cfg.source_object(), cfg.grid_object()
    shapes = build_shapes(cfg)
    small, _ = fly_members(cfg, source, shapes, grid, np.arange(10), progress=False)
    big, _ = fly_members(cfg, source, shapes, grid, np.arange(30), progress=False)
    part = big.subset(slice(0, 10))
    for f in dataclasses.fields(small):
        if f.name == "weight":
            continue  # zone count / members of the zone: depends on the size by definition
        a, b = getattr(small, f.name), getattr(part, f.name)
        np.testing.assert_array_equal(a, b, err_msg=f.name)


def test_rate_damping_is_on_for_full_flights_and_slows_the_spin():
    # Without rate damping a 6 g plate flown to the ground landed at 684,000 deg/s (issue 22).
    cfg = parse_hazard({**CYL, "ensemble": {"n": 24, "seed": 5}})
    assert cfg.aero.rate_damping, "the default for full flights"
    source, grid = cfg.source_object(), cfg.grid_object()
    spins = {}
    for damping in (True, False):
        c = dataclasses.replace(cfg, aero=dataclasses.replace(cfg.aero, rate_damping=damping))
        m, _ = fly_members(c, source, build_shapes(c), grid, np.arange(24), progress=False)
        spins[damping] = float(np.median(m.final_angular_speed_deg_s))
    assert spins[True] < 0.5 * spins[False], spins


def test_constant_drag_energy_decay_and_range_to_the_criterion_match_the_closed_form():
    # Constant drag coefficient, constant air, no gravity: v(x) = v0 exp(-x / lam) along a
    # straight line, lam = 2 m / (rho C_D A), so the kinetic energy at range R is
    # E0 exp(-2 R / lam) and the range to 78.64 J is (lam / 2) ln(E0 / 78.64 J).
    tree = {
        "source": {"kind": "isotropic", "n_fragments": 1000.0, "mass_kg": 0.02, "speed_m_s": 1200.0},
        "aero": {"kind": "constant_drag", "cd": 1.1},
        "flight": {"gravity": False, "ground": False, "atmosphere": "constant", "step": "fixed",
                   "dt_s": 1e-4, "time_s": 4.0},
        "ensemble": {"n": 40, "seed": 2},
        "grid": {"r_min_m": 5.0, "r_max_m": 2000.0},
        "output": {"bootstrap": 0},
    }
    res = run_hazard(parse_hazard(tree), progress=False)
    m = res.members
    shape = res.shapes[0]
    from fragmodel.flight import EnvironmentConfig

    rho = EnvironmentConfig().atmosphere_model().density_kg_m3  # the constant atmosphere, 1.184 kg/m^3
    area = shape["surface_area_m2"] / 4.0 * m.scale ** 2  # Cauchy: mean presented area S/4
    lam = 2.0 * m.mass_kg / (rho * 1.1 * area)
    e0 = 0.5 * 0.02 * 1200.0 ** 2
    expected = e0 * np.exp(-2.0 * m.range_m[None, :] / lam[:, None])
    crossed = np.isfinite(m.cross_energy_j)
    # RK4 at 1e-4 s on a decay time lam / v >= 0.05 s: truncation ~ (dt / tau)^4 ~ 1e-11 relative
    np.testing.assert_allclose(m.cross_energy_j[crossed], np.broadcast_to(expected, crossed.shape)[crossed],
                               rtol=1e-8, err_msg="E(R) = E0 exp(-2 R / lam)")
    r_star = 0.5 * lam * np.log(e0 / res.criteria.energy_j)
    far = res.analysis.to_dict()["furthest_hazardous_m"]["crossing_m"]["value"]
    # the furthest hazardous crossing is the last ring centre inside r*: within one ring (10 %)
    assert r_star.max() / 1.1 <= far <= r_star.max(), (far, r_star.max())


def test_cylinder_hfd_against_the_dod_default_distance(cylinder):
    # The DoD default distance is a policy for untested items, not a prediction: the computed
    # HFD is expected below it and within a factor of 3 for a small cased charge (the example
    # cylinder: 78 m against 140 m with 2,000 members, docs/validation.md). Not asserted equal.
    _, res = cylinder
    hfd = res.analysis.to_dict()["hfd_m"]["value"]
    policy = res.policy["hfd_m"]
    assert policy / 3.0 < hfd < 3.0 * policy, (hfd, policy)
