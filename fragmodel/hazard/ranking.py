"""What an analyst ranks fragment classes by before a hazard study: how far a fragment stays
hazardous, and whether it is hazardous falling at its terminal speed.

* :func:`terminal_speed_m_s`: ``v_t = sqrt(2 m g / (rho C_D A))`` for a tumbling fragment of
  orientation-averaged drag area ``C_D A``; its energy ``E_t = m^2 g / (rho C_D A)``. A fragment
  with ``E_t`` above the criterion (78.64 J) stays hazardous however high it goes (TP-12's second
  branch, ``2E = g L1 m^(4/3)``).
* :func:`range_to_energy_m`: the flight distance at which a member's kinetic energy falls to
  ``energy_j``, from its launch speed, its speed at the end of its flight and that flight's
  length, on the straight-line drag decay ``v(x) = v0 exp(-x / L)`` (TP-12's first branch; exact
  for a constant drag area without gravity, the report's orientation study):
  ``L = d / ln(v0 / vf)``, ``x_E = L ln(v0 / v_E)``, ``v_E = sqrt(2 E / m)``. A member still above
  the energy where its flight stopped gives ``d`` and is counted as censored (the range is
  beyond it).
"""

from __future__ import annotations

import numpy as np

__all__ = ["terminal_speed_m_s", "terminal_energy_j", "range_to_energy_m", "SEA_LEVEL_DENSITY_KG_M3",
           "G0_M_S2"]

#: US-1976 standard atmosphere at sea level, kg/m^3
SEA_LEVEL_DENSITY_KG_M3 = 1.225
#: standard gravity, m/s^2
G0_M_S2 = 9.80665


def terminal_speed_m_s(mass_kg, cd_area_m2, *, rho_kg_m3: float = SEA_LEVEL_DENSITY_KG_M3,
                       g_m_s2: float = G0_M_S2):
    """Terminal speed ``sqrt(2 m g / (rho C_D A))``, m/s."""
    m = np.asarray(mass_kg, dtype=float)
    cda = np.asarray(cd_area_m2, dtype=float)
    if np.any(m <= 0) or np.any(cda <= 0):
        raise ValueError("mass_kg and cd_area_m2 must be positive")
    return np.sqrt(2.0 * m * g_m_s2 / (rho_kg_m3 * cda))


def terminal_energy_j(mass_kg, cd_area_m2, *, rho_kg_m3: float = SEA_LEVEL_DENSITY_KG_M3,
                      g_m_s2: float = G0_M_S2):
    """Kinetic energy at the terminal speed, ``m^2 g / (rho C_D A)``, J."""
    v = terminal_speed_m_s(mass_kg, cd_area_m2, rho_kg_m3=rho_kg_m3, g_m_s2=g_m_s2)
    return 0.5 * np.asarray(mass_kg, dtype=float) * v * v


def range_to_energy_m(mass_kg, launch_speed_m_s, final_speed_m_s, distance_m, energy_j: float):
    """Per member: the distance (m) at which its kinetic energy falls to ``energy_j`` on the
    straight-line drag decay through its launch and final speeds, and whether the range is
    censored (still above the energy where its flight stopped: the value is then ``distance_m``).

    Returns ``(range_m (n,), censored (n,) bool)``; a member launched below the energy has 0.
    """
    m = np.asarray(mass_kg, dtype=float)
    v0 = np.asarray(launch_speed_m_s, dtype=float)
    vf = np.asarray(final_speed_m_s, dtype=float)
    d = np.asarray(distance_m, dtype=float)
    if energy_j <= 0:
        raise ValueError(f"energy_j must be positive, got {energy_j}")
    v_e = np.sqrt(2.0 * energy_j / m)
    censored = vf >= v_e
    out = np.zeros_like(d)
    decays = (v0 > v_e) & ~censored & (v0 > vf) & (vf > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        length = d / np.log(v0 / vf)
        out = np.where(decays, length * np.log(v0 / v_e), out)
    out = np.where(censored & (v0 > v_e), d, out)
    return out, censored & (v0 > v_e)
