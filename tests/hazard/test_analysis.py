"""analyse(): in-flight and ground densities, the HFD and its interval, warnings.

The members here are built from straight-line geometry (no drag, no gravity): every member
crosses every range sphere at its launch azimuth and elevation with its launch energy. An
isotropic source of N fragments then has the in-flight density N / (4 pi R^2) everywhere.
"""

from __future__ import annotations

import math
import types

import numpy as np
import pytest
from scipy import stats

from fragmodel.hazard.analysis import Analysis, analyse
from fragmodel.hazard.criteria import criteria
from fragmodel.hazard.grid import PolarGrid, distance_where
from fragmodel.hazard.source import IsotropicSource

CRIT = criteria()  # 78.64 J, 1 per 55.742 m^2, 0.58 m^2
SIN10 = math.sin(math.radians(10.0))


def straight_members(field, grid, energy_j=None):
    """A HazardMembers stand-in: straight lines from the origin, nothing lands."""
    n, nr = len(field), grid.n_rings
    d = field.direction
    az = np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 360.0
    el = np.degrees(np.arcsin(np.clip(d[:, 2], -1.0, 1.0)))
    e = 0.5 * field.mass_kg * field.speed_m_s**2 if energy_j is None else np.full(n, energy_j)
    nan = np.full(n, np.nan)
    return types.SimpleNamespace(
        weight=field.weight,
        zone=field.zone,
        mass_kg=field.mass_kg,
        landed=np.zeros(n, bool),
        impact_x_m=nan,
        impact_y_m=nan,
        impact_range_m=nan,
        impact_energy_j=nan,
        cross_energy_j=np.repeat(e[:, None], nr, 1),
        cross_azimuth_deg=np.repeat(az[:, None], nr, 1),
        cross_elevation_deg=np.repeat(el[:, None], nr, 1),
        cross_speed_m_s=np.repeat(field.speed_m_s[:, None], nr, 1),
        range_m=np.asarray(grid.centres_m),
    )


def isotropic(n, n_real=10_000.0, seed=1, grid=None, mass_kg=0.01):
    grid = grid or PolarGrid()
    src = IsotropicSource(n_real, mass_kg, 1000.0)  # 0.01 kg at 1000 m/s: 5000 J, hazardous
    return src, grid, straight_members(src.sample(np.arange(n), seed), grid)


def test_isotropic_inflight_density_is_n_over_4_pi_r2():
    n, N = 20_000, 10_000.0
    _, grid, m = isotropic(n, N)
    a = analyse(m, grid, CRIT, bootstrap=0)
    r = grid.centres_m
    expected = N / (4.0 * math.pi * r**2)
    in_band = n * SIN10  # expected members in the +-10 deg band
    tol = 4.0 / math.sqrt(in_band)
    assert np.allclose(a.hazardous_inflight_pooled_m2 / expected, 1.0, rtol=0, atol=tol), (
        f"pooled density = N/(4 pi R^2) at every ring "
        f"(within {tol:.3f}: 4 Poisson standard errors of the band count)"
    )
    tol_s = 4.0 / math.sqrt(in_band / grid.n_sectors)
    assert np.all(np.abs(a.inflight_density_m2 / expected[:, None] - 1.0) < tol_s), (
        f"and in every sector (within {tol_s:.3f}: 4 Poisson standard errors of a sector's count)"
    )
    counts = a.hazardous_inflight_members[10]
    p = stats.chisquare(counts).pvalue
    assert p > 1e-3, f"sector counts uniform: chi-squared p = {p:.3g} (> 1e-3)"
    wrong = N / (4.0 * r**2)  # pitfall 3
    assert np.allclose(a.hazardous_inflight_pooled_m2 / wrong, 1.0 / math.pi, rtol=tol * 2, atol=0), (
        "against N/(4 R^2) it is off by pi: that formula would fail the check above"
    )
    assert np.array_equal(a.inflight_density_m2, a.hazardous_inflight_density_m2), (
        "all fragments are hazardous"
    )
    assert np.all(a.ground_density_m2 == 0.0), "nothing lands"
    assert np.allclose(a.p_hit, 1.0 - np.exp(-a.hazardous_inflight_density_m2 * 0.58), rtol=0, atol=1e-15), (
        "p_hit = 1 - exp(-q A) (abs 1e-15: rounding of 1 - exp)"
    )


def test_isotropic_hfd_and_its_interval():
    n, N = 20_000, 10_000.0
    _, grid, m = isotropic(n, N, seed=11)
    a = analyse(m, grid, CRIT, bootstrap=200, seed=3)
    true = math.sqrt(N / (4.0 * math.pi * CRIT.density_m2))  # 210.6 m
    tol = 0.5 * 4.0 / math.sqrt(n * SIN10)  # R ~ q^(1/2); log-log interpolation is exact for 1/R^2
    h = a.hfd_m
    assert h["value"] == pytest.approx(true, rel=tol), (
        f"HFD = sqrt(N/(4 pi q)) = {true:.1f} m (rel {tol:.3f}: 4 standard errors of the band count, halved)"
    )
    assert h["ci95"][0] <= true <= h["ci95"][1], f"the bootstrap interval {h['ci95']} contains {true:.1f} m"
    assert h["ci95"][1] - h["ci95"][0] < 4 * tol * true, "and is of the size the sampling error says"
    tol_s = 0.5 * 4.0 / math.sqrt(n * SIN10 / grid.n_sectors)
    assert np.allclose(h["by_sector"], true, rtol=tol_s, atol=0), f"every sector's HFD (rel {tol_s:.3f})"
    assert len(h["by_sector_ci95"]) == grid.n_sectors and h["criterion_m2"] == CRIT.density_m2
    assert h["status"] == "interpolated" and h["n_members"] > 1000 and not a.warnings, "no warnings"
    q_p = -math.log(0.99) / 0.58
    assert a.p_hit_range_m["value"] == pytest.approx(math.sqrt(N / (4 * math.pi * q_p)), rel=tol), (
        f"the P(hit) = 0.01 range likewise (rel {tol:.3f})"
    )
    assert a.p_hit_range_m["p_hit"] == 0.01


def test_bootstrap_interval_coverage():
    # the 95 % interval should hold the true HFD in about 95 % of independent studies
    N, true = 10_000.0, math.sqrt(10_000.0 / (4.0 * math.pi * CRIT.density_m2))
    hits = 0
    for k in range(20):
        _, grid, m = isotropic(2000, N, seed=100 + k)
        lo, hi = analyse(m, grid, CRIT, bootstrap=100, seed=k).hfd_m["ci95"]
        hits += lo <= true <= hi
    assert hits >= 16, f"{hits}/20 intervals hold the true value (>= 16: P < 2 % for a 95 % interval)"


def test_weights_keyword_and_subsets():
    src, grid, m = isotropic(8000, 10_000.0, seed=5)
    a = analyse(m, grid, CRIT, bootstrap=0)
    b = analyse(m, grid, CRIT, weights=2.0 * m.weight, bootstrap=0)
    assert np.allclose(b.inflight_density_m2, 2.0 * a.inflight_density_m2, rtol=1e-14, atol=0), (
        "densities ~ weights"
    )
    assert b.hfd_m["value"] == pytest.approx(math.sqrt(2.0) * a.hfd_m["value"], rel=1e-9), (
        "twice the fragments: sqrt(2) times the HFD (rel 1e-9: an exact 1/R^2 profile)"
    )
    sub = np.arange(0, 8000, 4)
    ms = types.SimpleNamespace(**{k: (v[sub] if k != "range_m" else v) for k, v in vars(m).items()})
    fresh = analyse(ms, grid, CRIT, weights=src.weights(ms.zone), bootstrap=0)
    stale = analyse(ms, grid, CRIT, bootstrap=0)  # the full sample's weights: a quarter of the fragments
    true = math.sqrt(10_000.0 / (4.0 * math.pi * CRIT.density_m2))
    assert fresh.hfd_m["value"] == pytest.approx(true, rel=0.07), (
        "recomputed weights: the true HFD (rel 7 %: 4 standard errors at n = 2000)"
    )
    assert stale.hfd_m["value"] == pytest.approx(fresh.hfd_m["value"] / 2.0, rel=1e-9), (
        "stale weights (sum N/4) would halve it (rel 1e-9)"
    )


def test_few_members_are_warned_about():
    _, grid, m = isotropic(20, 10_000.0, seed=2)
    a = analyse(m, grid, CRIT, bootstrap=20)
    assert a.hfd_m["n_members"] < 10, "about 3.5 of 20 members cross in the band"
    assert any(w.startswith("hfd_m: set by only") for w in a.warnings), (
        "the HFD set by < 10 fragments is warned"
    )
    assert any(w.startswith("hfd_m.by_sector") for w in a.warnings), "and the sectors' distances"


def test_never_reached_and_beyond_the_grid():
    _, grid, m = isotropic(2000, 10_000.0, mass_kg=1e-6)  # 0.5 J: nothing hazardous
    a = analyse(m, grid, CRIT, bootstrap=10)
    assert math.isnan(a.hfd_m["value"]) and a.hfd_m["status"] == "not_reached", "never reached: NaN"
    assert any("never reaches" in w for w in a.warnings), "with a warning"
    assert all(math.isnan(x) for x in a.hfd_m["by_sector"]), "in every sector"
    grid2 = PolarGrid(r_min_m=5.0, r_max_m=500.0)
    _, grid2, m2 = isotropic(2000, 1e9, grid=grid2)  # HFD ~ 67 km
    b = analyse(m2, grid2, CRIT, bootstrap=10)
    assert b.hfd_m["value"] == 500.0 and b.hfd_m["status"] == "beyond_grid", (
        "still above at the last ring: r_max"
    )
    assert any("still above" in w and "grid.r_max_m" in w for w in b.warnings), "with a warning"


def test_ground_density_of_a_descending_stream():
    # A stream descending at g = 5 deg: members cross the spheres in the band and leave it by
    # landing, so that the landings per m^2 of ground are tan(g) times the crossings per m^2 of
    # sphere (q_ground = q_n sin g, q_sphere = q_n cos g). Landing ranges follow
    # N(>R) = N0 (R/r0)^-alpha with alpha = tan(g) / (2 sin 10 deg), which makes it so.
    g = math.radians(5.0)
    grid = PolarGrid(r_min_m=5.0, r_max_m=2000.0, growth=0.1, n_sectors=12)
    alpha = math.tan(g) / (2.0 * SIN10)
    n = 20_000
    n0 = CRIT.density_m2 * 2 * math.pi * 2 * SIN10 * 300.0**2 * (300.0 / 5.0) ** alpha  # in-flight HFD 300 m
    rng = np.random.default_rng(8)
    phi = rng.uniform(0.0, 360.0, n)
    el = np.degrees(np.arcsin(rng.uniform(-SIN10, SIN10, n)))
    rho = 5.0 * (1.0 - rng.random(n)) ** (-1.0 / alpha)
    r = grid.centres_m
    crossed = r[None, :] < rho[:, None]
    nan = np.nan
    m = types.SimpleNamespace(
        weight=np.full(n, n0 / n),
        zone=np.zeros(n, np.int64),
        landed=np.ones(n, bool),
        impact_x_m=rho * np.cos(np.radians(phi)),
        impact_y_m=rho * np.sin(np.radians(phi)),
        impact_range_m=rho,
        impact_energy_j=np.full(n, 1000.0),
        cross_energy_j=np.where(crossed, 1000.0, nan),
        cross_azimuth_deg=np.where(crossed, phi[:, None], nan),
        cross_elevation_deg=np.where(crossed, el[:, None], nan),
        range_m=r,
    )
    a = analyse(m, grid, CRIT, bootstrap=0)
    seen = a.inflight_density_m2 > 0
    assert np.all(a.ground_density_m2[seen] <= a.inflight_density_m2[seen]), (
        "ground density <= in-flight density in every cell (expected ratio tan 5 deg = 0.087)"
    )
    ground_members = np.bincount(grid.ring_index(rho)[grid.ring_index(rho) >= 0], minlength=grid.n_rings)
    pooled_ground = (a.ground_density_m2 * grid.cell_area_m2).sum(1) / grid.cell_area_m2.sum(1)
    pooled_inflight = (a.inflight_density_m2 * grid.sphere_area_m2).sum(1) / grid.sphere_area_m2.sum(1)
    ok = ground_members > 100
    tol = 4.0 / np.sqrt(ground_members[ok]) + 0.01
    ratio = pooled_ground[ok] / pooled_inflight[ok] / math.tan(g)
    assert np.all(np.abs(ratio - 1.0) < tol), (
        "pooled ground / in-flight = tan g (4 Poisson standard errors of the landings + 1 % discretisation)"
    )
    assert a.hfd_m["value"] == pytest.approx(300.0, rel=0.03), (
        "the HFD comes from the in-flight density: 300 m by construction (rel 3 %: ~4 standard errors)"
    )
    d_ground, _, _ = distance_where(r, pooled_ground, CRIT.density_m2)
    assert float(d_ground) < 0.5 * a.hfd_m["value"], (
        f"a ground-only distance ({float(d_ground):.0f} m) would be far shorter (pitfall 8)"
    )


def test_furthest_hazardous():
    grid = PolarGrid(r_min_m=5.0, r_max_m=1000.0, growth=0.2, n_sectors=4)
    nr = grid.n_rings
    e = np.full((3, nr), np.nan)
    e[0, :5] = 100.0  # hazardous up to ring 4
    e[1, :9] = 10.0  # never hazardous
    m = types.SimpleNamespace(
        weight=np.ones(3),
        zone=np.zeros(3, np.int64),
        landed=np.array([True, True, False]),
        impact_x_m=np.array([0.0, 500.0, np.nan]),
        impact_y_m=np.array([123.0, 0.0, np.nan]),
        impact_range_m=np.array([123.0, 500.0, np.nan]),
        impact_energy_j=np.array([80.0, 10.0, np.nan]),
        cross_energy_j=e,
        cross_azimuth_deg=np.where(np.isfinite(e), 45.0, np.nan),
        cross_elevation_deg=np.where(np.isfinite(e), 0.0, np.nan),
    )
    f = analyse(m, grid, CRIT, bootstrap=50).furthest_hazardous_m
    assert f["landing_m"]["value"] == 123.0, "the furthest hazardous landing (the 500 m one is below 78.6 J)"
    assert f["crossing_m"]["value"] == pytest.approx(grid.centres_m[4], rel=1e-15), (
        "the furthest hazardous crossing"
    )
    assert f["value"] == max(123.0, grid.centres_m[4]), "value: the larger"
    assert len(f["ci95"]) == 2


def test_analyses_a_real_hazard_members():
    result = pytest.importorskip("fragmodel.hazard.result")
    src, grid, m = isotropic(3000, 10_000.0, seed=4)
    n, nr = 3000, grid.n_rings
    cols = {name: np.full(n, np.nan) for name in result.MEMBER_COLUMNS}
    cols.update(
        member=np.arange(n),
        shape=np.full(n, "example"),
        zone=m.zone,
        weight=m.weight,
        mass_kg=m.mass_kg,
        landed=m.landed,
        stop_reason=np.full(n, "time"),
        steps=np.zeros(n, np.int64),
        mach_clamped=np.zeros(n, bool),
        subsonic=np.zeros(n, bool),
    )
    crossing = {name: np.full((n, nr), np.nan) for name in result.CROSSING_COLUMNS}
    crossing.update(
        cross_energy_j=m.cross_energy_j,
        cross_azimuth_deg=m.cross_azimuth_deg,
        cross_elevation_deg=m.cross_elevation_deg,
    )
    hm = result.HazardMembers(**cols, **crossing, range_m=grid.centres_m)
    a = analyse(hm, grid, CRIT, bootstrap=0)
    b = analyse(m, grid, CRIT, bootstrap=0)
    assert a.hfd_m["value"] == b.hfd_m["value"], "HazardMembers and the stand-in give the same HFD (exact)"


def test_to_dict_and_maps():
    _, grid, m = isotropic(2000)
    a = analyse(m, grid, CRIT, bootstrap=5)
    assert isinstance(a, Analysis) and a.n_members == 2000
    d = a.to_dict()
    for key in ("hfd_m", "p_hit_range_m", "furthest_hazardous_m", "warnings", "n_members", "criterion_m2"):
        assert key in d, f"to_dict() has {key!r}"
    for key in ("value", "ci95", "by_sector", "by_sector_ci95", "n_members", "criterion_m2"):
        assert key in d["hfd_m"], f"hfd_m has {key!r}"
    assert "inflight_density_m2" not in d and "inflight_density_m2" in a.to_dict(maps=True)
    assert set(a.maps()) == {
        "inflight_density_m2",
        "hazardous_inflight_density_m2",
        "ground_density_m2",
        "hazardous_ground_density_m2",
        "p_hit",
    }
    assert all(v.shape == (grid.n_rings, grid.n_sectors) for v in a.maps().values())


def test_bad_inputs_name_the_key():
    _, grid, m = isotropic(100)
    bad = types.SimpleNamespace(**{**vars(m), "cross_energy_j": m.cross_energy_j[:, :5]})
    with pytest.raises(ValueError, match=r"^members.cross_energy_j: must have shape"):
        analyse(bad, grid, CRIT)
    with pytest.raises(ValueError, match=r"^weights:"):
        analyse(m, grid, CRIT, weights=-m.weight)
    with pytest.raises(ValueError, match=r"^weights: must have shape"):
        analyse(m, grid, CRIT, weights=np.ones((2, 3)))
    with pytest.raises(ValueError, match=r"^members.range_m"):
        analyse(m, PolarGrid(r_max_m=400.0), CRIT)
    with pytest.raises(ValueError, match=r"^p_hit_target"):
        analyse(m, grid, CRIT, p_hit_target=1.5)
    with pytest.raises(ValueError, match=r"^bootstrap"):
        analyse(m, grid, CRIT, bootstrap=-1)


def test_bootstrap_of_100000_members():
    # the size of the speed target (its time is measured in bench/bench_hazard.py, not
    # asserted here: tests do not fail on wall time)
    grid = PolarGrid(r_min_m=5.0, r_max_m=1500.0, growth=0.1)  # 60 rings
    src = IsotropicSource(10_000.0, 0.01, 1000.0)
    m = straight_members(src.sample(np.arange(100_000), 1), grid)
    a = analyse(m, grid, CRIT, bootstrap=200)
    assert grid.n_rings == 60
    assert a.hfd_m["ci95"][0] < a.hfd_m["value"] < a.hfd_m["ci95"][1]
