"""Sources: the explosives table, Gurney, Mott, Taylor, zones, sampling and weights."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from scipy import stats

from fragmodel.hazard import source as S
from fragmodel.hazard.source import (
    EXPLOSIVES,
    CylinderSource,
    IsotropicSource,
    Zone,
    ZoneSource,
    explosive,
    gurney_cylinder_speed_m_s,
    gurney_speed_m_s,
    mott_count,
    mott_masses_kg,
    mott_mean_mass_kg,
    mott_mu_kg,
    read_zones_csv,
    taylor_angle_rad,
    zone_solid_angle_sr,
)

IN, LB = 0.0254, 0.45359237  # exact


def _one_line(err, key):
    msg = str(err.value)
    assert key in msg and "\n" not in msg, f"one line naming {key!r}, got {msg!r}"
    return msg


# ---- explosives table ------------------------------------------------------------------------


def test_table_rows_carry_their_sources():
    for name, e in EXPLOSIVES.items():
        assert e.mott_b is not None and "as quoted" in e.mott_source, (
            f"{name}: Mott B with a second-hand source"
        )
        for value, source in (
            (e.gurney_m_s, e.gurney_source),
            (e.detonation_speed_m_s, e.detonation_source),
            (e.tnt_equivalence, e.tnt_source),
        ):
            assert source, f"{name}: every number has a source string"
            if value is None:
                assert "no value" in source, f"{name}: a missing value says so"
    assert EXPLOSIVES["TNT"].gurney_m_s == 2440.0 and "Cooper" in EXPLOSIVES["TNT"].gurney_source, (
        "TNT sqrt(2E) = 2440 m/s (Cooper, as quoted)"
    )
    assert EXPLOSIVES["TNT"].mott_b == 0.0779 and EXPLOSIVES["TNT"].tnt_equivalence == 1.0, "TNT B, TNT eq 1"
    comp_b = EXPLOSIVES["Comp B"]
    assert (
        comp_b.gurney_m_s == 2774.0 and "IATG" in comp_b.gurney_source and "2700" in comp_b.gurney_source
    ), "Comp B 2774 m/s (IATG, as quoted; about 2700 elsewhere, noted)"
    assert comp_b.mott_b == 0.0554 and "assumed" in comp_b.tnt_source, (
        "Comp B B = 0.0554; TNT eq labelled assumed"
    )
    expected_b = {
        "Cyclotol 75/25": 0.0493,
        "H-6": 0.069,
        "HBX-1": 0.0639,
        "Pentolite 50/50": 0.062,
        "Tetryl": 0.0681,
        "Baratol": 0.128,
    }
    for name, b in expected_b.items():
        assert EXPLOSIVES[name].mott_b == b and EXPLOSIVES[name].gurney_m_s is None, (
            f"{name}: B = {b} from the notes, no Gurney value in the notes"
        )


def test_lookup_is_case_and_punctuation_insensitive():
    assert explosive("comp_b") is EXPLOSIVES["Comp B"] and explosive("COMPOSITION B") is EXPLOSIVES["Comp B"]
    assert explosive("h6") is EXPLOSIVES["H-6"] and explosive("tnt") is EXPLOSIVES["TNT"]
    with pytest.raises(ValueError) as err:
        explosive("TNTT")
    assert "did you mean 'TNT'" in _one_line(err, "source.explosive")


# ---- Gurney ----------------------------------------------------------------------------------


def test_gurney_cooper_example():
    # Cooper (as quoted): M/C = 1, TNT sqrt(2E) = 2440 m/s, cylinder: V = 2440 / sqrt(1 + 1/2)
    v = gurney_cylinder_speed_m_s(2440.0, 1.0, 1.0)
    assert v == pytest.approx(1992.25, abs=0.01), "2440 / sqrt(1.5) = 1992.25 m/s (abs 0.01 m/s: rounding)"


def test_gurney_casing_and_charge_not_swapped():
    # pitfall 6: M is the casing (metal), C the charge; more metal per charge is slower
    heavy_case = gurney_cylinder_speed_m_s(2440.0, casing_mass_kg=2.0, charge_mass_kg=1.0)
    light_case = gurney_cylinder_speed_m_s(2440.0, casing_mass_kg=1.0, charge_mass_kg=2.0)
    assert heavy_case == pytest.approx(2440.0 / math.sqrt(2.5), rel=1e-14), "M/C = 2: 2440/sqrt(2.5) (1e-14)"
    assert light_case == pytest.approx(2440.0 / math.sqrt(1.0), rel=1e-14), "M/C = 1/2: 2440/sqrt(1) (1e-14)"
    assert heavy_case < light_case, (
        "swapping M and C must change the speed the right way (heavier casing slower)"
    )


@pytest.mark.parametrize(("n", "shape_term"), [(1, 1 / 3), (2, 1 / 2), (3, 3 / 5)])
def test_gurney_geometries(n, shape_term):
    v = gurney_speed_m_s(2700.0, 3.0, 2.0, n)
    assert v == pytest.approx(2700.0 / math.sqrt(1.5 + shape_term), rel=1e-14), (
        f"V = sqrt(2E) (M/C + n/(n+2))^(-1/2), n = {n} (rel 1e-14)"
    )


# ---- Mott ------------------------------------------------------------------------------------


def test_mott_worked_example_tnt():
    # TNT, B = 0.0779 lb^1/2 in^-7/6, t = 0.25 in, d = 2 in, written out by hand:
    # 0.25^(5/6) = 0.314980, 2^(1/3) = 1.259921, 1 + t/d = 1.125
    # sqrt(mu) = 0.0779 x 0.314980 x 1.259921 x 1.125 = 0.0347790 lb^1/2, mu = 1.20958e-3 lb = 0.548655 g
    sqrt_mu_lb = 0.0779 * 0.25 ** (5.0 / 6.0) * 2.0 ** (1.0 / 3.0) * (1.0 + 0.25 / 2.0)
    assert sqrt_mu_lb == pytest.approx(0.0347790, abs=5e-8), "hand value of sqrt(mu) (abs 5e-8: 7 decimals)"
    mu = mott_mu_kg(0.0779, 0.25 * IN, 2.0 * IN)
    assert mu == pytest.approx(sqrt_mu_lb**2 * LB, rel=1e-12), "mott_mu_kg in SI = the hand value (rel 1e-12)"
    assert mu == pytest.approx(0.548655e-3, rel=1e-5), "mu = 0.548655 g (rel 1e-5: 6 significant digits)"
    assert mott_mean_mass_kg(mu) == pytest.approx(2.0 * mu, rel=1e-14), (
        "mean mass = 2 mu for beta = 1/2 (pitfall 2: not mu) (rel 1e-14)"
    )
    assert mott_count(1.0, mu) == pytest.approx(1.0 / (2.0 * mu), rel=1e-14), "N0 = M / (2 mu) (rel 1e-14)"


def test_mott_exponent_is_five_sixths_not_five_sixteenths():
    # pitfall 1: Cooper's printed t^(5/16)
    misprint = (0.0779 * 0.25 ** (5.0 / 16.0) * 2.0 ** (1.0 / 3.0) * 1.125) ** 2 * LB
    mu = mott_mu_kg(0.0779, 0.25 * IN, 2.0 * IN)
    assert misprint / mu > 4.0, f"t^(5/16) gives mu {misprint / mu:.2f}x larger: clearly different (> 4x)"


def test_mott_generalised_mean():
    assert mott_mean_mass_kg(1.0, beta=1.0) == pytest.approx(1.0, rel=1e-14), "beta = 1: mean = mu (1e-14)"
    assert mott_mean_mass_kg(1.0, beta=1 / 3) == pytest.approx(6.0, rel=1e-14), (
        "beta = 1/3: Gamma(4) = 6 (1e-14)"
    )


def test_mott_sampled_masses():
    mu = 1e-3
    rng = np.random.default_rng(5)
    m = mott_masses_kg(mu, 1.0 - rng.random(20000))
    se = m.std(ddof=1) / math.sqrt(m.size)
    assert abs(m.mean() - 2.0 * mu) < 3.0 * se, (
        f"sample mean {m.mean():.4g} within 3 standard errors ({se:.2g}) of 2 mu"
    )
    ks = stats.kstest(m, lambda x: 1.0 - np.exp(-np.sqrt(np.maximum(x, 0.0) / mu)))
    assert ks.pvalue > 1e-3, f"KS against F(m) = 1 - exp(-sqrt(m/mu)): p = {ks.pvalue:.3g} (> 1e-3)"
    assert np.median(m) == pytest.approx(math.log(2) ** 2 * mu, rel=0.05), (
        "median (ln 2)^2 mu (rel 5 %: sampling, ~3 standard errors of the median at n = 20000)"
    )
    with pytest.raises(ValueError):
        mott_masses_kg(mu, [0.0])


# ---- Taylor and solid angles -------------------------------------------------------------------


def test_taylor_angle():
    assert taylor_angle_rad(1380.0, 6900.0) == pytest.approx(math.asin(0.1), rel=1e-15), "asin(V0/2D) (1e-15)"
    with pytest.raises(ValueError):
        taylor_angle_rad(14000.0, 6900.0)


def test_solid_angles():
    w = math.radians(15.0)
    belt = zone_solid_angle_sr(math.pi / 2 - w, math.pi / 2 + w)
    assert belt == pytest.approx(4.0 * math.pi * math.sin(w), rel=1e-14), (
        "belt of half-width w: 4 pi sin w (1e-14)"
    )
    assert zone_solid_angle_sr(0.0, math.pi) == pytest.approx(4.0 * math.pi, rel=1e-15), "sphere 4 pi (1e-15)"
    assert Zone(30.0, 45.0, 1.0, 1.0, 1e-3).solid_angle_sr == pytest.approx(
        2.0 * math.pi * (math.cos(math.radians(30)) - math.cos(math.radians(45))), rel=1e-14
    ), "zone 2 pi (cos t1 - cos t2) (1e-14)"


# ---- cylinder ---------------------------------------------------------------------------------


def _cyl(**kw):
    base = dict(
        inner_diameter_m=2.0 * IN,
        wall_thickness_m=0.25 * IN,
        length_m=0.3,
        casing_density_kg_m3=7850.0,
        charge_density_kg_m3=1600.0,
        explosive="TNT",
    )
    base.update(kw)
    return CylinderSource(**base)


def test_cylinder_masses_speed_and_count():
    c = _cyl()
    d, t, L = 2.0 * IN, 0.25 * IN, 0.3
    M = math.pi / 4 * ((d + 2 * t) ** 2 - d**2) * L * 7850.0
    C = math.pi / 4 * d**2 * L * 1600.0
    assert c.casing_mass_kg == pytest.approx(M, rel=1e-14) and c.charge_mass_kg == pytest.approx(
        C, rel=1e-14
    ), "tube and charge masses (rel 1e-14)"
    assert c.initial_speed_m_s == pytest.approx(2440.0 / math.sqrt(M / C + 0.5), rel=1e-14), (
        "Gurney n=2 (1e-14)"
    )
    mu = mott_mu_kg(0.0779, t, d)
    assert c.n_fragments == pytest.approx(M / (2.0 * mu), rel=1e-14), "N0 = M / (2 mu) (rel 1e-14)"
    assert c.net_explosive_weight_kg == pytest.approx(C, rel=1e-14), "TNT: NEW = charge mass (1e-14)"
    assert c.fragments_per_steradian() == pytest.approx(
        c.n_fragments
        / (4 * math.pi * math.cos(math.radians(c.taylor_angle_deg)) * math.sin(math.radians(15))),
        rel=1e-12,
    ), "Q0 = N0 / (4 pi cos(delta) sin(w)) for the deflected belt (rel 1e-12)"
    d_ = c.describe()
    for key in (
        "kind",
        "n_fragments",
        "initial_speed_m_s",
        "mott",
        "casing_mass_kg",
        "charge_mass_kg",
        "net_explosive_weight_kg",
        "tnt_equivalence",
        "gurney_m_s",
        "explosive",
        "zones",
        "sources",
    ):
        assert key in d_, f"describe() has {key!r}"
    assert d_["mott"]["mu_kg"] == pytest.approx(mu, rel=1e-14) and d_["mott"][
        "mean_mass_kg"
    ] == pytest.approx(2 * mu)
    assert "Cooper" in d_["sources"]["gurney_m_s"] and "as quoted" in d_["sources"]["mott_b"], (
        "sources recorded"
    )


def test_cylinder_mass_balance_is_a_count():
    # pitfall 9: N0 is a count of fragments; weights sum to it and weighted masses to the casing mass
    c = _cyl()
    f = c.sample(np.arange(20000), seed=3)
    assert f.weight.sum() == pytest.approx(c.n_fragments, rel=1e-12), (
        "weights sum to N0 (rel 1e-12: rounding)"
    )
    assert (f.weight * f.mass_kg).sum() == pytest.approx(c.casing_mass_kg, rel=0.05), (
        "weighted sample mass = casing mass (rel 5 %: ~3 standard errors of the Mott mean at n = 20000)"
    )
    assert c.n_fragments > 100.0, "a count of ~this casing's fragments (hundreds), not a percentage"
    heavy = 4.0 * c.mu_kg
    n_heavy = f.weight[f.mass_kg > heavy].sum()
    assert n_heavy == pytest.approx(c.n_fragments * math.exp(-2.0), rel=0.05), (
        "N(>4 mu) = N0 exp(-2), a count (rel 5 %: sampling, ~2700 members above)"
    )


def test_cylinder_directions_in_the_deflected_belt():
    c = _cyl(axis=(1.0, 1.0, 0.0), height_m=2.0)
    f = c.sample(np.arange(5000), seed=1)
    a = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    cos_t = f.direction @ a
    delta = math.radians(c.taylor_angle_deg)
    w = math.radians(15.0)
    lo, hi = math.cos(math.pi / 2 - delta + w), math.cos(math.pi / 2 - delta - w)
    assert np.allclose(np.linalg.norm(f.direction, axis=1), 1.0, rtol=0, atol=1e-12), (
        "unit directions (1e-12)"
    )
    assert cos_t.min() >= lo - 1e-12 and cos_t.max() <= hi + 1e-12, (
        "polar angles within 90 - delta +- w (1e-12)"
    )
    # uniform in cos(theta) on [sin(delta - w), sin(delta + w)]: mean sin(delta) cos(w)
    assert cos_t.mean() == pytest.approx(math.sin(delta) * math.cos(w), abs=0.01), (
        "deflected towards +axis: mean cos(theta) = sin(delta) cos(w) (abs 0.01: ~5 standard errors)"
    )
    off = _cyl(taylor_deflection=False).sample(np.arange(5000), seed=1)
    assert abs(off.direction[:, 2].mean()) < 0.01, (
        "no deflection: mean cos(theta) 0 (abs 0.01: ~5 standard errors)"
    )
    assert np.allclose(c.axis, a, rtol=0, atol=1e-15), "the axis is normalised"


def test_directions_uniform_in_cos_theta():
    # pitfall 7: uniform in cos(theta) (equal solid angle), not in theta
    src = IsotropicSource(1000.0, 0.01, 1000.0)
    f = src.sample(np.arange(20000), seed=2)
    counts, _ = np.histogram(f.direction[:, 2], bins=20, range=(-1.0, 1.0))
    p = stats.chisquare(counts).pvalue
    assert p > 1e-3, f"cos(theta) histogram uniform: chi-squared p = {p:.3g} (> 1e-3)"
    theta_uniform = np.random.default_rng(2).uniform(0.0, math.pi, 20000)
    bad, _ = np.histogram(np.cos(theta_uniform), bins=20, range=(-1.0, 1.0))
    assert stats.chisquare(bad).pvalue < 1e-10, (
        "sampling uniform in theta must fail the same test (p < 1e-10)"
    )
    az = np.degrees(np.arctan2(f.direction[:, 1], f.direction[:, 0])) % 360
    counts_az, _ = np.histogram(az, bins=12, range=(0, 360))
    assert stats.chisquare(counts_az).pvalue > 1e-3, "azimuth uniform (chi-squared p > 1e-3)"


@pytest.mark.parametrize(
    ("kw", "key"),
    [
        ({"wall_thickness_m": 1.0 * IN}, "source.wall_thickness_m"),
        ({"wall_thickness_m": 1.5 * IN}, "source.wall_thickness_m"),
        ({"inner_diameter_m": -0.05}, "source.inner_diameter_m"),
        ({"length_m": 0.0}, "source.length_m"),
        ({"casing_density_kg_m3": -1.0}, "source.casing_density_kg_m3"),
        ({"charge_density_kg_m3": 0.0}, "source.charge_density_kg_m3"),
        ({"explosive": "Compb B"}, "source.explosive"),
        ({"explosive": "H-6"}, "source.gurney_m_s"),
        ({"explosive": None, "mott_b": 0.07}, "source.gurney_m_s"),
        ({"explosive": None, "gurney_m_s": 2400.0}, "source.mott_b"),
        ({"explosive": "H-6", "gurney_m_s": 2600.0}, "source.detonation_speed_m_s"),
        ({"axis": (0, 0, 0)}, "source.axis"),
        ({"belt_half_width_deg": 95.0}, "source.belt_half_width_deg"),
    ],
)
def test_cylinder_refusals_name_the_key(kw, key):
    with pytest.raises(ValueError) as err:
        _cyl(**kw)
    msg = _one_line(err, key)
    assert msg.startswith(key), f"the message starts with the key: {msg!r}"


def test_missing_gurney_says_to_give_it():
    with pytest.raises(ValueError, match="give source.gurney_m_s"):
        _cyl(explosive="Baratol")
    c = _cyl(explosive="H-6", gurney_m_s=2600.0, taylor_deflection=False)
    assert c.mott_b == 0.069 and c.describe()["sources"]["gurney_m_s"] == "given in the configuration", (
        "the table's B is used, the given Gurney speed is labelled as given"
    )


# ---- sampling: streams and weights -----------------------------------------------------------------


def test_member_draws_do_not_depend_on_the_others():
    c = _cyl()
    full = c.sample(np.arange(100), seed=7)
    part = c.sample(np.array([57, 3, 99, 12]), seed=7)
    for name in ("mass_kg", "speed_m_s", "direction", "zone"):
        assert np.array_equal(getattr(part, name), getattr(full, name)[[57, 3, 99, 12]]), (
            f"member i's {name} is the same whoever else is sampled (exact)"
        )
    other = c.sample(np.arange(100), seed=8)
    assert not np.array_equal(other.mass_kg, full.mass_kg), "another seed, other draws"


def test_vectorised_streams_equal_numpy_generators():
    idx = np.array([0, 1, 2, 5, 1000, 99999, 2**32 - 1, 2**32, 2**40 + 3, 2**62], dtype=np.int64)
    for seed in (0, 1, 2**31 + 5, 2**64 + 9):
        ref = np.array(
            [np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(i),))).random(4) for i in idx]
        )
        assert np.array_equal(S._uniforms_vectorised(idx, seed, 4), ref), (
            f"the vectorised SeedSequence/PCG64 streams are numpy's, bit for bit (seed {seed})"
        )


def test_sampling_100000_members():
    # the vectorised streams serve the 100,000 members (time measured in
    # bench/bench_hazard.py, not asserted: tests do not fail on wall time)
    c = _cyl()
    f = c.sample(np.arange(100_000), seed=1)
    assert len(f) == 100_000 and math.isclose(float(np.sum(f.weight)), c.n_fragments, rel_tol=1e-12)


def _zones():
    return [
        Zone(0.0, 30.0, 100.0, 1500.0, 1e-3),
        Zone(30.0, 150.0, 900.0, 1200.0, 2e-3, 1.0),
        Zone(150.0, 180.0, 0.5, 800.0, None, 0.5, (0.01, 0.02)),
    ]


def test_zone_weights_sum_to_counts():
    z = ZoneSource(_zones(), axis=(0, 0, 1), height_m=1.0, net_explosive_weight_kg=2.0)
    f = z.sample(np.arange(3000), seed=4)
    for k, zone in enumerate(z.zones):
        sel = f.zone == k
        if sel.any():
            assert f.weight[sel].sum() == pytest.approx(zone.count, rel=1e-12), (
                f"zone {k}'s weights add up to its count (rel 1e-12)"
            )
    assert z.n_fragments == 1000.5 and z.initial_speed_m_s == 1500.0, (
        "N0 = sum of counts; V0 the fastest zone"
    )
    assert z.fragments_per_steradian() == pytest.approx(
        max(100.0 / z.zones[0].solid_angle_sr, 900.0 / z.zones[1].solid_angle_sr), rel=1e-14
    ), "Q0 densest (1e-14)"
    sub = f.zone[::4]
    present = sum(z.zones[k].count for k in np.unique(sub))
    assert z.weights(sub).sum() == pytest.approx(present, rel=1e-12), (
        "weights recomputed for a subset sum to the counts of the zones it holds (rel 1e-12)"
    )
    fz = f.zone
    assert np.all(f.direction[fz == 0, 2] >= math.cos(math.radians(30)) - 1e-12), "zone 0 within 0-30 deg"
    assert np.all(np.abs(f.direction[fz == 1, 2]) <= math.cos(math.radians(30)) + 1e-12), (
        "zone 1 within 30-150"
    )
    m2 = f.mass_kg[fz == 2]
    assert set(np.round(m2, 6)) <= {0.01, 0.02}, "a masses_kg zone draws from its list"


def test_zone_without_members_is_warned():
    z = ZoneSource(_zones(), axis=(0, 0, 1), height_m=1.0)
    f = z.sample(np.arange(50), seed=1)
    if (f.zone == 2).any():  # zone 2 has 0.05 % of the fragments
        pytest.skip("zone 2 drew a member")
    assert any("zone 2" in w for w in f.warnings), "a zone that drew no member is warned about"
    assert f.weight.sum() == pytest.approx(1000.0, rel=1e-12), "the weights miss only that zone's count"


def test_masses_list_drawn_uniformly():
    src = IsotropicSource(10.0, [0.001, 0.002, 0.005, 0.01], 500.0)
    f = src.sample(np.arange(8000), seed=9)
    values, counts = np.unique(f.mass_kg, return_counts=True)
    assert np.allclose(values, [0.001, 0.002, 0.005, 0.01]), "the listed masses only"
    assert stats.chisquare(counts).pvalue > 1e-3, "each listed mass equally likely (chi-squared p > 1e-3)"
    assert f.weight.sum() == pytest.approx(10.0, rel=1e-12), "isotropic weights sum to N (rel 1e-12)"


# ---- zones CSV -------------------------------------------------------------------------------------

GOOD = """theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg,mott_beta,masses_kg
0,30,100,1500,0.001,,
30,150,900,1200,0.002,1.0,
150,180,5,800,,,0.01 0.02
"""


def test_read_zones_csv_sources(tmp_path):
    p = tmp_path / "zones.csv"
    p.write_text(GOOD)
    for src in (p, str(p), GOOD.encode(), io.StringIO(GOOD), io.BytesIO(GOOD.encode())):
        zones = read_zones_csv(src)
        assert [z.count for z in zones] == [100.0, 900.0, 5.0], "three zones read from any kind of input"
    assert zones[1].beta == 1.0 and zones[0].beta == 0.5 and zones[2].masses_kg == (0.01, 0.02), (
        "optional cells"
    )
    z = ZoneSource.from_csv(p, axis=(0, 0, 1), height_m=1.0)
    assert z.n_fragments == 1005.0


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        (
            "theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n0,30,1,1,0.001\n40,60,1,1,0.001\n50,70,1,1,0.001\n",
            "zones.csv row 3: theta1_deg 50 overlaps row 2 (40-60 deg)",
        ),
        ("theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n0,30,-5,1,0.001\n", "zones.csv row 1: count"),
        (
            "theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n0,190,5,1,0.001\n",
            "zones.csv row 1: theta2_deg 190",
        ),
        (
            "theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n-5,30,5,1,0.001\n",
            "zones.csv row 1: theta1_deg -5",
        ),
        (
            "theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n0,30,5,1,0.001\n40,40,5,1,0.001\n",
            "zones.csv row 2: theta2_deg 40 must be greater than theta1_deg 40",
        ),
        ("theta1_deg,theta2_deg,count,mott_mu_kg\n0,30,5,0.001\n", "zones.csv: missing column(s) speed_m_s"),
        ("theta1_deg,theta2_deg,count,speed_m_s\n0,30,5,1\n", "mott_mu_kg or masses_kg"),
        ("theta1_deg,theta2_deg,count,speed_m_s,mott_mu\n0,30,5,1,1\n", "did you mean 'mott_mu_kg'"),
        (
            "theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg,masses_kg\n0,30,5,1,0.001,0.01\n",
            "zones.csv row 1: give",
        ),
        (
            "theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n0,30,five,1,0.001\n",
            "zones.csv row 1: count 'five'",
        ),
    ],
)
def test_read_zones_csv_refusals_name_the_row(text, expect):
    with pytest.raises(ValueError) as err:
        read_zones_csv(io.StringIO(text))
    _one_line(err, expect)


def test_zone_source_refusals():
    with pytest.raises(ValueError) as err:
        ZoneSource([Zone(0, 40, 1, 1, 1e-3), Zone(30, 50, 1, 1, 1e-3)], axis=(0, 0, 1), height_m=1.0)
    _one_line(err, "source.zones[1]: theta1_deg 30 overlaps zones[0]")
    with pytest.raises(ValueError) as err:
        ZoneSource(_zones(), axis=(0, 0, 0), height_m=1.0)
    _one_line(err, "source.axis")
    with pytest.raises(ValueError) as err:
        IsotropicSource(0.0, 0.01, 100.0)
    _one_line(err, "source.n_fragments")
