"""Hazard criteria: what makes a fragment hazardous, the density that sets a distance, P(hit).

Constants (SI; the conversions are exact by definition of the foot, the pound and g_n):

* ``FT_LBF_J`` = 0.3048 m x 0.45359237 kg x 9.80665 m/s^2 = 1.3558179483314004 J (1 ft lbf).
  Not the poundal foot (0.3048 x 0.45359237 x 0.3048 = 0.0421 J, smaller by g_n / (ft/s^2) =
  32.17...): confusing the two is pitfall 4 of the notes.
* ``HAZARDOUS_ENERGY_J`` = 58 ft lbf = 78.6374 J (often written 79 J): a hazardous fragment
  has at least this kinetic energy. Source: US Army subcourse MM0150, citing TM 9-1300-206
  (read in the subcourse).
* ``HAZARDOUS_DENSITY_M2`` = 1 per 600 ft^2 = 1 / 55.741824 m^2 = 0.017940 m^-2: the
  hazardous fragment distance (HFD) is where the hazardous-fragment density falls to this.
  Source: the same (US Army subcourse MM0150, citing TM 9-1300-206).
* ``INJURY_ENERGY_J`` = 11 ft lbf = 14.914 J: serious injury, FAA as quoted (second-hand,
  not read in the primary).
* ``PERSON_AREA_M2`` = 0.58 m^2: presented area of an exposed person, DDESB TP-12 as quoted
  (second-hand); the FAA (AC 437.53-1 as quoted) uses 6 ft^2 = 0.557 m^2
  (``FAA_PERSON_AREA_M2``).

P(hit) is the Poisson probability of at least one strike, ``1 - exp(-q A)`` with ``q`` the
areal density of hazardous fragments (m^-2) summed by the caller and ``A`` the presented area
(m^2): TP-12 as quoted.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from fragmodel.schema.errors import did_you_mean

__all__ = [
    "FT_LBF_J",
    "FT2_M2",
    "HAZARDOUS_ENERGY_J",
    "HAZARDOUS_DENSITY_M2",
    "INJURY_ENERGY_J",
    "PERSON_AREA_M2",
    "FAA_PERSON_AREA_M2",
    "CRITERIA_SOURCES",
    "Criteria",
    "CRITERIA_SETS",
    "criteria",
    "p_hit",
    "kinetic_energy_j",
]

#: 1 ft lbf in J: 0.3048 m x 0.45359237 kg x 9.80665 m/s^2, exact by definition.
FT_LBF_J = 0.3048 * 0.45359237 * 9.80665
#: 1 ft^2 in m^2, exact.
FT2_M2 = 0.3048 ** 2
#: 58 ft lbf = 78.6374 J. US Army subcourse MM0150, citing TM 9-1300-206.
HAZARDOUS_ENERGY_J = 58.0 * FT_LBF_J
#: 1 per 600 ft^2 = 1 / 55.741824 m^2. US Army subcourse MM0150, citing TM 9-1300-206.
HAZARDOUS_DENSITY_M2 = 1.0 / (600.0 * FT2_M2)
#: 11 ft lbf = 14.9140 J, serious injury: FAA as quoted (second-hand).
INJURY_ENERGY_J = 11.0 * FT_LBF_J
#: 0.58 m^2, presented area of a person: DDESB TP-12 as quoted (second-hand).
PERSON_AREA_M2 = 0.58
#: 6 ft^2 = 0.557 m^2: FAA AC 437.53-1 as quoted (second-hand).
FAA_PERSON_AREA_M2 = 6.0 * FT2_M2

#: Where each constant comes from (for hazard.json and the report).
CRITERIA_SOURCES = {
    "hazardous_energy_j": "58 ft lbf: US Army subcourse MM0150, citing TM 9-1300-206",
    "hazardous_density_m2": "1 per 600 ft^2: US Army subcourse MM0150, citing TM 9-1300-206",
    "injury_energy_j": "11 ft lbf: FAA, as quoted (second-hand)",
    "presented_area_m2": "0.58 m^2: DDESB TP-12, as quoted (FAA AC 437.53-1 as quoted: 6 ft^2 = 0.557 m^2)",
    "p_hit": "P = 1 - exp(-q A) (Poisson): DDESB TP-12, as quoted",
}


@dataclass(frozen=True)
class Criteria:
    """One set of hazard criteria.

    Attributes
    ----------
    name : str, the set's name ("hazardous", "injury", "custom")
    energy_j : float, J; a fragment is hazardous when its kinetic energy is >= this
    density_m2 : float, m^-2; the distance is where the hazardous density falls to this
    presented_area_m2 : float, m^2; area of an exposed person for P(hit)
    """

    name: str
    energy_j: float
    density_m2: float
    presented_area_m2: float = PERSON_AREA_M2

    def to_dict(self) -> dict:
        """The fields as a dict (hazard.json's ``criteria``), with ``sources`` of the constants."""
        out = asdict(self)
        out["sources"] = dict(CRITERIA_SOURCES)
        return out


#: The named sets: "hazardous" (58 ft lbf, 1 per 600 ft^2) and "injury" (11 ft lbf, same density).
CRITERIA_SETS: dict[str, Criteria] = {
    "hazardous": Criteria("hazardous", HAZARDOUS_ENERGY_J, HAZARDOUS_DENSITY_M2, PERSON_AREA_M2),
    "injury": Criteria("injury", INJURY_ENERGY_J, HAZARDOUS_DENSITY_M2, PERSON_AREA_M2),
}


def _positive(value, key: str, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"criteria.{key}: must be a number ({unit}), got {value!r}") from None
    if not math.isfinite(x) or x <= 0.0:
        raise ValueError(f"criteria.{key}: must be positive and finite ({unit}), got {value!r}")
    return x


def criteria(name: str = "hazardous", *, energy_j: float | None = None, density_m2: float | None = None,
             presented_area_m2: float | None = None) -> Criteria:
    """A criteria set by name, with any given field overriding the set's.

    Parameters
    ----------
    name : "hazardous" | "injury" | "custom"; "custom" needs ``energy_j`` and takes the
        hazardous density (1 per 55.742 m^2) and the person area (0.58 m^2) unless given
    energy_j : float, J, optional
    density_m2 : float, m^-2, optional
    presented_area_m2 : float, m^2, optional

    Returns
    -------
    Criteria, named ``name`` (the name is kept when a field is overridden).

    Raises
    ------
    ValueError naming ``criteria.set`` (unknown name, with a did-you-mean) or the field
    (``criteria.energy_j: ...``) when a value is not positive and finite.
    """
    if name == "custom":
        if energy_j is None:
            raise ValueError("criteria.energy_j: the custom set needs energy_j (J)")
        base = Criteria("custom", HAZARDOUS_ENERGY_J, HAZARDOUS_DENSITY_M2, PERSON_AREA_M2)
    elif name in CRITERIA_SETS:
        base = CRITERIA_SETS[name]
    else:
        raise ValueError(f"criteria.set: unknown criteria set {name!r}"
                         f"{did_you_mean(name, [*CRITERIA_SETS, 'custom'])}")
    return Criteria(
        name=base.name,
        energy_j=base.energy_j if energy_j is None else _positive(energy_j, "energy_j", "J"),
        density_m2=base.density_m2 if density_m2 is None else _positive(density_m2, "density_m2", "m^-2"),
        presented_area_m2=(base.presented_area_m2 if presented_area_m2 is None
                           else _positive(presented_area_m2, "presented_area_m2", "m^2")),
    )


def p_hit(density_m2, presented_area_m2) -> np.ndarray:
    """Poisson probability of at least one strike, ``1 - exp(-q A)``.

    Parameters
    ----------
    density_m2 : (...) float, m^-2, areal density of hazardous fragments (summed by the caller)
    presented_area_m2 : float or (...) float, m^2

    Returns
    -------
    (...) float in [0, 1] (NaN where the density is NaN); computed as ``-expm1(-q A)`` so
    small products keep their digits.
    """
    q = np.asarray(density_m2, dtype=float)
    a = np.asarray(presented_area_m2, dtype=float)
    return -np.expm1(-q * a)


def kinetic_energy_j(mass_kg, speed_m_s) -> np.ndarray:
    """Kinetic energy ``0.5 m v^2``.

    Parameters
    ----------
    mass_kg : (...) float, kg
    speed_m_s : (...) float, m/s (broadcast against ``mass_kg``)

    Returns
    -------
    (...) float, J
    """
    m = np.asarray(mass_kg, dtype=float)
    v = np.asarray(speed_m_s, dtype=float)
    return 0.5 * m * v * v
