"""Ranking quantities against exact results: the terminal speed balances weight and drag; the
range to an energy on an exponential speed decay is the decay's own closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fragmodel.hazard.ranking import G0_M_S2, range_to_energy_m, terminal_energy_j, terminal_speed_m_s


def test_terminal_speed_balances_weight_and_drag():
    m, cda = 0.05, 3e-4
    v = float(terminal_speed_m_s(m, cda))
    # drag 1/2 rho v^2 CdA equals the weight m g (to rounding)
    assert 0.5 * 1.225 * v * v * cda == pytest.approx(m * G0_M_S2, rel=1e-14)
    assert float(terminal_energy_j(m, cda)) == pytest.approx(m * m * G0_M_S2 / (1.225 * cda), rel=1e-14)
    with pytest.raises(ValueError, match="positive"):
        terminal_speed_m_s(0.0, cda)


def test_range_to_energy_on_an_exponential_decay_is_exact():
    m, v0, length = 0.01, 2500.0, 180.0  # v(x) = v0 exp(-x / L)
    e = 78.64
    x_e = length * math.log(v0 / math.sqrt(2 * e / m))
    d = np.array([0.5 * x_e, 2.0 * x_e, 3.0 * x_e])
    vf = v0 * np.exp(-d / length)
    r, censored = range_to_energy_m(np.full(3, m), np.full(3, v0), vf, d, e)
    assert list(censored) == [True, False, False]
    assert r[0] == d[0]  # still hazardous where it stopped: the range is beyond, censored
    assert r[1:] == pytest.approx([x_e, x_e], rel=1e-12)
    # launched below the energy: hazardous nowhere
    r, censored = range_to_energy_m([m], [100.0], [50.0], [10.0], e)
    assert r[0] == 0.0 and not censored[0]
