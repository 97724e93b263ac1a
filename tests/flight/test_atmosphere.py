"""Atmospheres: the report's constant free stream and the U.S. Standard Atmosphere 1976."""

from __future__ import annotations

import numpy as np
import pytest

from fragmodel.atmosphere import ConstantAtmosphere, us1976

# U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562), Table I, geometric altitude:
# z (m): T (K), p (Pa), rho (kg/m^3); printed to 5-6 significant figures.
PUBLISHED = {
    0.0: (288.150, 101325.0, 1.2250),
    5000.0: (255.676, 54048.0, 0.73643),
    11000.0: (216.774, 22700.0, 0.36480),
    20000.0: (216.650, 5529.3, 0.088910),
    32000.0: (228.490, 889.06, 0.013555),
    50000.0: (270.650, 79.779, 1.0269e-3),
    80000.0: (198.639, 1.0524, 1.8458e-5),
}


@pytest.mark.parametrize("z", sorted(PUBLISHED))
def test_us1976_against_published_table(z):
    t, p, rho = PUBLISHED[z]
    got = us1976(z)
    # 1e-4: the table prints 5-6 significant digits (rounding <= 5e-5 relative; the correct model is
    # within 7e-5 everywhere here). 5e-4 passed the constant atmosphere's R = 287.097 J/(kg K) in
    # place of the standard's R*/M0 = 287.0529 (errors up to 2.8e-4).
    rel = 1e-4
    assert float(got["temperature_k"]) == pytest.approx(t, rel=rel), f"T at {z} m"
    assert float(got["pressure_pa"]) == pytest.approx(p, rel=rel), f"p at {z} m"
    assert float(got["density_kg_m3"]) == pytest.approx(rho, rel=rel), f"rho at {z} m"


def test_us1976_sea_level_sound_speed_and_geopotential():
    assert float(us1976(0.0)["speed_of_sound_m_s"]) == pytest.approx(340.294, abs=1e-3)
    # Layer bases are geopotential: 11 km geopotential is the tropopause (216.65 K exactly).
    assert float(us1976(11000.0, geopotential=True)["temperature_k"]) == pytest.approx(216.65, abs=1e-9)
    assert float(us1976(11000.0, geopotential=True)["pressure_pa"]) == pytest.approx(22632.06, rel=1e-6)


def test_us1976_continuous_across_layers_and_range_checked():
    bases_h = np.array([11000.0, 20000.0, 32000.0, 47000.0, 51000.0, 71000.0])
    for h in bases_h:
        lo = us1976(h - 1e-6, geopotential=True)
        hi = us1976(h + 1e-6, geopotential=True)
        for k in ("temperature_k", "pressure_pa"):
            assert float(lo[k]) == pytest.approx(float(hi[k]), rel=1e-9), f"{k} continuous at H = {h} m"
    with pytest.raises(ValueError, match="86000"):
        us1976(90000.0)


def test_constant_atmosphere_defaults_and_validation():
    a = ConstantAtmosphere()
    assert a.density_kg_m3 == pytest.approx(1.18433, rel=1e-5), "Table 3-1: p / (R T)"
    assert a.speed_of_sound_m_s == pytest.approx(np.sqrt(1.4 * 287.097 * 298.0))
    with pytest.raises(ValueError, match="temperature_k"):
        ConstantAtmosphere(temperature_k=-1.0)
