"""Criteria: exact unit conversions, the named sets, P(hit) and kinetic energy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fragmodel.hazard.criteria import (
    CRITERIA_SETS,
    FAA_PERSON_AREA_M2,
    FT2_M2,
    FT_LBF_J,
    HAZARDOUS_DENSITY_M2,
    HAZARDOUS_ENERGY_J,
    INJURY_ENERGY_J,
    PERSON_AREA_M2,
    Criteria,
    criteria,
    kinetic_energy_j,
    p_hit,
)

# 1 ft = 0.3048 m, 1 lb = 0.45359237 kg, g_n = 9.80665 m/s^2, all exact by definition.
FOOT, POUND, G_N = 0.3048, 0.45359237, 9.80665


def test_foot_pound_force_is_exact():
    assert FT_LBF_J == pytest.approx(1.3558179483314004, rel=1e-15), (
        "1 ft lbf = 0.3048 x 0.45359237 x 9.80665 J exactly (rel 1e-15: float rounding only)"
    )
    assert FT2_M2 == pytest.approx(0.09290304, rel=1e-15), "1 ft^2 = 0.09290304 m^2 exactly (rel 1e-15)"


def test_hazardous_energy_is_58_ft_lbf():
    assert HAZARDOUS_ENERGY_J == pytest.approx(78.6374, abs=5e-5), (
        "58 ft lbf = 78.6374 J (abs 5e-5 J: the 4 decimals quoted)"
    )
    assert round(HAZARDOUS_ENERGY_J, 2) == 78.64, "58 ft lbf is quoted as 78.64 J (to 0.01 J)"


def test_hazardous_density_is_one_per_600_square_feet():
    assert 1.0 / HAZARDOUS_DENSITY_M2 == pytest.approx(55.741824, rel=1e-14), (
        "600 ft^2 = 55.741824 m^2 exactly (rel 1e-14: float rounding)"
    )
    assert round(1.0 / HAZARDOUS_DENSITY_M2, 3) == 55.742, "quoted as 1 per 55.742 m^2 (to 0.001 m^2)"


def test_injury_energy_is_11_ft_lbf():
    assert INJURY_ENERGY_J == pytest.approx(14.914, abs=5e-4), "11 ft lbf = 14.914 J (abs 5e-4 J: 3 decimals)"
    assert round(INJURY_ENERGY_J, 2) == 14.91, "quoted as 14.91 J (to 0.01 J)"


def test_foot_pound_force_is_not_the_poundal_foot():
    # pitfall 4: the poundal (lb ft/s^2) is smaller than the pound-force by g_n / (ft/s^2) = 32.174
    poundal_ft = FOOT * POUND * FOOT
    assert FT_LBF_J / poundal_ft == pytest.approx(G_N / FOOT, rel=1e-14), (
        "ft lbf / poundal ft = 9.80665 / 0.3048 = 32.174 (rel 1e-14)"
    )
    assert abs(58.0 * poundal_ft - 78.64) > 70.0, (
        "58 poundal ft is 2.44 J, not 78.64 J: a code using poundals would fail the 78.64 J check by > 70 J"
    )


def test_person_areas():
    assert PERSON_AREA_M2 == 0.58, "TP-12 (as quoted) presented area 0.58 m^2, exactly as quoted"
    assert FAA_PERSON_AREA_M2 == pytest.approx(0.557, abs=5e-4), (
        "FAA 6 ft^2 = 0.557 m^2 (abs 5e-4: 3 decimals)"
    )


def test_named_sets():
    h, i = CRITERIA_SETS["hazardous"], CRITERIA_SETS["injury"]
    assert (h.energy_j, h.density_m2, h.presented_area_m2) == (
        HAZARDOUS_ENERGY_J,
        HAZARDOUS_DENSITY_M2,
        0.58,
    ), "the hazardous set is 58 ft lbf, 1 per 600 ft^2, 0.58 m^2 (exact)"
    assert i.energy_j == INJURY_ENERGY_J and i.density_m2 == HAZARDOUS_DENSITY_M2, (
        "the injury set is 11 ft lbf at the same density (exact)"
    )
    assert criteria() == h and criteria("injury") == i, "criteria(name) gives the named set (exact)"


def test_overrides_and_custom():
    c = criteria("hazardous", density_m2=0.01, presented_area_m2=0.557)
    assert (c.name, c.energy_j, c.density_m2, c.presented_area_m2) == (
        "hazardous",
        HAZARDOUS_ENERGY_J,
        0.01,
        0.557,
    ), "given fields override the set's, the others are kept (exact)"
    u = criteria("custom", energy_j=100.0)
    assert u == Criteria("custom", 100.0, HAZARDOUS_DENSITY_M2, PERSON_AREA_M2), (
        "custom takes the hazardous density and the TP-12 area unless given (exact)"
    )
    assert "sources" in u.to_dict() and u.to_dict()["energy_j"] == 100.0, (
        "to_dict has the fields and the sources"
    )


@pytest.mark.parametrize(
    ("args", "kw", "key"),
    [
        (("custom",), {}, "criteria.energy_j"),
        (("hazrdous",), {}, "criteria.set"),
        (("hazardous",), {"energy_j": -1.0}, "criteria.energy_j"),
        (("hazardous",), {"density_m2": 0.0}, "criteria.density_m2"),
        (("hazardous",), {"presented_area_m2": float("nan")}, "criteria.presented_area_m2"),
    ],
)
def test_bad_criteria_name_the_key(args, kw, key):
    with pytest.raises(ValueError) as err:
        criteria(*args, **kw)
    msg = str(err.value)
    assert msg.startswith(key) and "\n" not in msg, f"one line naming {key}, got {msg!r}"


def test_unknown_set_suggests():
    with pytest.raises(ValueError, match="did you mean 'hazardous'"):
        criteria("hazrdous")


def test_p_hit_is_poisson():
    q = np.array([0.0, 1e-12, HAZARDOUS_DENSITY_M2, 1.0, np.nan])
    p = p_hit(q, 0.58)
    assert p[0] == 0.0, "no fragments, no hit (exact)"
    assert p[1] == pytest.approx(0.58e-12, rel=1e-9), (
        "P ~ q A for small q A (rel 1e-9: expm1 keeps the digits)"
    )
    assert p[2] == pytest.approx(1.0 - math.exp(-0.58 / 55.741824), rel=1e-14), (
        "P = 1 - exp(-q A) at the hazardous density (rel 1e-14)"
    )
    assert p[3] == pytest.approx(1.0 - math.exp(-0.58), rel=1e-14), "P = 1 - exp(-0.58) (rel 1e-14)"
    assert np.isnan(p[4]), "NaN density gives NaN"
    assert p_hit(np.ones((3, 4)), 0.5).shape == (3, 4), "the shape of the density is kept"


def test_kinetic_energy():
    e = kinetic_energy_j([1.0, 0.01], [2.0, 1000.0])
    assert np.allclose(e, [2.0, 5000.0], rtol=1e-15, atol=0), "0.5 m v^2 (rel 1e-15)"
    # a 10 g fragment at 125.4 m/s has the hazardous energy
    v = math.sqrt(2.0 * HAZARDOUS_ENERGY_J / 0.01)
    assert float(kinetic_energy_j(0.01, v)) == pytest.approx(HAZARDOUS_ENERGY_J, rel=1e-14), (
        "round trip (1e-14)"
    )
