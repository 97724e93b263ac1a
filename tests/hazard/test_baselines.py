"""TP-12 closed form (both branches) against an independent evaluation; the DoD default distance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fragmodel.hazard.baselines import (
    dod_default_hfd_m,
    tp12_hazardous_density_m2,
    tp12_hfd,
    tp12_l1,
    tp12_lightest_hazardous_mass_kg,
)
from fragmodel.hazard.criteria import criteria

K, CD, RHO, G = 2600.0, 1.28, 1.225, 9.80665
CRIT = criteria()
E = CRIT.energy_j


def _bisect(f, lo, hi, n=200):
    """Plain bisection (independent of brentq): f(lo) < 0 < f(hi)."""
    for _ in range(n):
        mid = 0.5 * (lo + hi)
        if f(mid) < 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def _independent_mass(r, v0):
    """Lightest hazardous mass, evaluated independently in m (not m^(1/3)), by bisection in ln m."""
    l1 = 2.0 * K ** (2.0 / 3.0) / (CD * RHO)
    m_t = (2.0 * E / (G * l1)) ** 0.75

    def f(lnm):
        m = math.exp(lnm)
        return m * v0**2 * math.exp(-2.0 * r / (l1 * m ** (1.0 / 3.0))) - 2.0 * E

    m_s = math.exp(_bisect(f, math.log(1e-12), math.log(1e6)))
    return min(m_s, m_t), ("straight-line" if m_s < m_t else "terminal-velocity"), m_s, m_t


def _independent_q(r, v0, m0, q0):
    m, _, _, _ = _independent_mass(r, v0)
    return q0 / r**2 * math.exp(-math.sqrt(2.0 * m / m0))


def test_l1_is_consistent_si():
    l1 = tp12_l1()
    assert l1 == pytest.approx(2.0 * 2600.0 ** (2 / 3) / (1.28 * 1.225), rel=1e-14), (
        "L1 = 2 k^(2/3)/(C_D rho)"
    )
    # L1 m^(1/3) is the 1/e length of the speed of a fragment with A = (m/k)^(2/3): 2 m / (C_D rho A)
    m = 0.01
    assert l1 * m ** (1 / 3) == pytest.approx(2.0 * m / (CD * RHO * (m / K) ** (2 / 3)), rel=1e-12), (
        "L1 m^(1/3) = 2m/(C_D rho A) (rel 1e-12): the m^(1/3) of the decay (pitfall 5)"
    )


def test_both_branches_against_independent_evaluation():
    v0, m0, q0 = 1500.0, 0.005, 300.0
    r = np.array([5.0, 20.0, 60.0, 150.0, 400.0, 1500.0])
    m, branch = tp12_lightest_hazardous_mass_kg(r, initial_speed_m_s=v0, energy_j=E)
    q = tp12_hazardous_density_m2(
        r, initial_speed_m_s=v0, mean_mass_kg=m0, fragments_per_steradian=q0, criteria=CRIT
    )
    seen = set()
    for i, ri in enumerate(r):
        m_ref, b_ref, _, _ = _independent_mass(ri, v0)
        assert m[i] == pytest.approx(m_ref, rel=1e-9), (
            f"lightest hazardous mass at {ri} m (rel 1e-9: root tolerance)"
        )
        assert branch[i] == b_ref, f"branch at {ri} m"
        assert q[i] == pytest.approx(_independent_q(ri, v0, m0, q0), rel=1e-8), f"q at {ri} m (rel 1e-8)"
        seen.add(b_ref)
    assert seen == {"straight-line", "terminal-velocity"}, "the ranges cover both branches"
    assert branch[0] == "straight-line" and branch[-1] == "terminal-velocity", (
        "near: straight line, far: terminal"
    )


def test_decay_without_cube_root_would_differ():
    # pitfall 5: exp(-2R/L1) instead of exp(-2R/(L1 m^(1/3))) is dimensionally wrong and far off
    v0, r = 1500.0, 60.0
    l1 = tp12_l1()
    m, _ = tp12_lightest_hazardous_mass_kg(r, initial_speed_m_s=v0, energy_j=E)
    wrong = 2.0 * E / (v0**2 * math.exp(-2.0 * r / l1))
    assert abs(wrong / m[0] - 1.0) > 0.5, (
        f"the wrong decay gives {wrong:.3g} kg vs {m[0]:.3g} kg (> 50 % off)"
    )


def test_hfd_straight_line_branch():
    v0, m0, q0 = 1500.0, 0.005, 300.0
    out = tp12_hfd(initial_speed_m_s=v0, mean_mass_kg=m0, fragments_per_steradian=q0, criteria=CRIT)
    r_ref = _bisect(
        lambda r: -(math.log(_independent_q(r, v0, m0, q0)) - math.log(CRIT.density_m2)), 1.0, 1e4, 80
    )
    assert out["hfd_m"] == pytest.approx(r_ref, rel=1e-8), "HFD = independent bisection root (rel 1e-8)"
    assert out["branch"] == "straight-line", "this small source's HFD is set by the straight-line root"
    q_at = tp12_hazardous_density_m2(
        out["hfd_m"], initial_speed_m_s=v0, mean_mass_kg=m0, fragments_per_steradian=q0, criteria=CRIT
    )
    assert float(q_at) == pytest.approx(CRIT.density_m2, rel=1e-8), "q(HFD) = 1/55.742 m^-2 (rel 1e-8)"
    for key in ("hfd_m", "branch", "inputs", "formula"):
        assert key in out, f"the result has {key!r}"


def test_hfd_terminal_branch_closed_form():
    # a source so dense that the distance is far, where the terminal root (fixed m_t) rules:
    # q = Q0/R^2 exp(-sqrt(2 m_t/m0)) = criterion  =>  R = sqrt(Q0 exp(-sqrt(2 m_t/m0)) / criterion)
    v0, m0, q0 = 1500.0, 0.05, 1e7
    out = tp12_hfd(initial_speed_m_s=v0, mean_mass_kg=m0, fragments_per_steradian=q0, criteria=CRIT)
    _, _, _, m_t = _independent_mass(1e4, v0)
    r_ref = math.sqrt(q0 * math.exp(-math.sqrt(2.0 * m_t / m0)) / CRIT.density_m2)
    assert out["branch"] == "terminal-velocity", "the far distance is set by the terminal root"
    assert out["hfd_m"] == pytest.approx(r_ref, rel=1e-9), "closed form of the terminal branch (rel 1e-9)"


def test_hfd_for_p_hit():
    v0, m0, q0 = 1500.0, 0.005, 300.0
    out = tp12_hfd(
        initial_speed_m_s=v0, mean_mass_kg=m0, fragments_per_steradian=q0, criteria=CRIT, p_hit=0.01
    )
    q_target = -math.log(0.99) / 0.58
    assert out["criterion_m2"] == pytest.approx(q_target, rel=1e-14), "q for P = 0.01: -ln(0.99)/A (1e-14)"
    q_at = tp12_hazardous_density_m2(
        out["hfd_m"], initial_speed_m_s=v0, mean_mass_kg=m0, fragments_per_steradian=q0, criteria=CRIT
    )
    assert float(q_at) == pytest.approx(q_target, rel=1e-8), "q(R) = the P(hit) density (rel 1e-8)"


def test_hfd_beyond_bracket_is_flagged():
    out = tp12_hfd(
        initial_speed_m_s=1500.0, mean_mass_kg=0.05, fragments_per_steradian=1e7, criteria=CRIT, r_max_m=100.0
    )
    assert out["hfd_m"] == 100.0 and out["flag"], "still above at r_max_m: r_max_m, flagged"


def test_tp12_bad_input_names_the_key():
    with pytest.raises(ValueError, match=r"^tp12\.mean_mass_kg"):
        tp12_hfd(initial_speed_m_s=1500.0, mean_mass_kg=-1.0, fragments_per_steradian=300.0, criteria=CRIT)
    with pytest.raises(ValueError, match=r"^tp12\.p_hit"):
        tp12_hfd(
            initial_speed_m_s=1500.0,
            mean_mass_kg=0.005,
            fragments_per_steradian=300.0,
            criteria=CRIT,
            p_hit=1.5,
        )


LB = 0.45359237


@pytest.mark.parametrize(
    ("new_lb", "d_ft"),
    [
        (10.0, 291.3 + 79.2 * math.log(10.0)),  # 473.7 ft
        (1.0, 291.3),
        (99.0, 291.3 + 79.2 * math.log(99.0)),
        (100.0, -1133.9 + 389.0 * math.log(100.0)),
        (200.0, -1133.9 + 389.0 * math.log(200.0)),  # 927.1 ft
        (450.0, -1133.9 + 389.0 * math.log(450.0)),
        (451.0, 1250.0),
        (5000.0, 1250.0),
    ],
)
def test_dod_default_distance(new_lb, d_ft):
    out = dod_default_hfd_m(new_lb * LB)
    assert out["hfd_ft"] == pytest.approx(d_ft, rel=1e-12), f"Table E-1 at {new_lb} lb (rel 1e-12)"
    assert out["hfd_m"] == pytest.approx(d_ft * 0.3048, rel=1e-12), "converted with 1 ft = 0.3048 m (1e-12)"
    assert out["net_explosive_weight_lb"] == pytest.approx(new_lb, rel=1e-12), "kg -> lb exact (1e-12)"
    assert out["label"] == "policy" and out["source"] == "14 CFR 420 App. E Table E-1" and out["flag"] is None


def test_dod_ten_pounds_is_473_7_feet():
    assert dod_default_hfd_m(10.0 * LB)["hfd_ft"] == pytest.approx(473.7, abs=0.05), (
        "291.3 + 79.2 ln 10 = 473.7 ft (abs 0.05 ft: one decimal)"
    )


def test_dod_below_half_a_pound_is_flagged():
    out = dod_default_hfd_m(0.1 * LB)
    assert out["hfd_ft"] == pytest.approx(291.3 + 79.2 * math.log(0.5), rel=1e-12), (
        "the value at 0.5 lb (1e-12)"
    )
    assert out["flag"] and "0.5 lb" in out["flag"], "flagged: the table has no value below 0.5 lb"
    none = dod_default_hfd_m(None)
    assert none["hfd_m"] is None and none["flag"], "no NEW: no distance, said so"
    with pytest.raises(ValueError, match="net_explosive_weight_kg"):
        dod_default_hfd_m(-1.0)
