"""Baselines beside the simulated distance: the TP-12 closed form and the DoD default distance.

TP-12 closed form (DDESB TP-12, Zaker 1975, as quoted), in consistent SI
------------------------------------------------------------------------
1. Initial speed ``V0`` (Gurney or measured), m/s.
2. Mott fit: mean fragment mass ``m0`` (kg) and fragments per steradian ``Q0`` (sr^-1).
3. Lightest hazardous mass at range ``R``: the smaller of the roots of

   * straight line, no gravity: ``2E = m V0^2 exp(-2R / (L1 m^(1/3)))``, and
   * terminal velocity: ``2E = g L1 m^(4/3)``,

   with ``L1 = 2 k^(2/3) / (C_D rho)`` (kg^(-1/3) m), ``k`` the ballistic density in
   ``m = k A^(3/2)`` (A the presented area; 2600 kg/m^3 for forged-steel shell fragments,
   ``C_D = 1.28``: both second-hand, two peers). ``E`` is the criterion's energy (J). The first
   is the drag law ``dv/dx = -(C_D rho A / 2m) v`` with ``A = (m/k)^(2/3)``; the second is
   ``m g = rho C_D A v_t^2 / 2``. The first mass grows with ``R`` (the ``m^(1/3)`` in the decay:
   pitfall 5 is to drop it); the second does not: fragments at least that heavy are hazardous
   even at terminal velocity. ``branch`` says which root is the smaller at the distance.
4. Density of fragments heavier than ``m`` at ``R``: ``q = (Q0 / R^2) exp(-(2m / m0)^(1/2))``
   (Mott's ``N(>m) = N0 exp(-(m/mu)^(1/2))`` with ``mu = m0 / 2``).
5. ``P = 1 - exp(-q A_T)``.
6. The distance solves ``q(R) = criterion`` (``criteria.density_m2``, or
   ``-ln(1 - P) / A_T`` for a chosen ``P``). ``q`` falls strictly with ``R``; the root is
   bracketed in ``[1e-6 m, r_max_m]`` and found by :func:`scipy.optimize.brentq` (never from a
   starting guess), as is the straight-line mass in ``[(2E/V0^2)^(1/3), m_t^(1/3)]`` (in
   ``m^(1/3)``).

DoD default distance (policy, not physics)
------------------------------------------
14 CFR 420 Appendix E Table E-1 (= DoD "Open", HD 1.1), NEW the net explosive weight in lb:
``d = 291.3 + 79.2 ln NEW`` ft for 0.5 < NEW < 100 lb; ``d = -1133.9 + 389 ln NEW`` ft for
100 <= NEW <= 450 lb; 1250 ft above 450 lb. The table has no value at or below 0.5 lb: there
the first formula's value at 0.5 lb (236.4 ft) is returned, flagged.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from fragmodel.hazard.criteria import Criteria

__all__ = [
    "TP12_FORMULA",
    "DOD_SOURCE",
    "tp12_l1",
    "tp12_lightest_hazardous_mass_kg",
    "tp12_hazardous_density_m2",
    "tp12_hfd",
    "dod_default_hfd_m",
]

FOOT_M = 0.3048
POUND_KG = 0.45359237
DOD_SOURCE = "14 CFR 420 App. E Table E-1"
TP12_SOURCE = "DDESB TP-12 (Zaker 1975), as quoted"
TP12_FORMULA = ("q(R) = (Q0/R^2) exp(-(2 m_h/m0)^(1/2)), m_h = min(m_s, m_t): "
                "2E = m_s V0^2 exp(-2R/(L1 m_s^(1/3))), 2E = g L1 m_t^(4/3), L1 = 2 k^(2/3)/(C_D rho); "
                "HFD: q(R) = criterion (brentq)")
_R_LO_M = 1e-6


def _pos(value, key: str, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"tp12.{key}: must be a number ({unit}), got {value!r}") from None
    if not math.isfinite(x) or x <= 0.0:
        raise ValueError(f"tp12.{key}: must be positive and finite ({unit}), got {value!r}")
    return x


def tp12_l1(ballistic_density_kg_m3: float = 2600.0, drag_coefficient: float = 1.28,
            air_density_kg_m3: float = 1.225) -> float:
    """``L1 = 2 k^(2/3) / (C_D rho)``, kg^(-1/3) m: ``L1 m^(1/3)`` is the speed-decay length (m)."""
    k = _pos(ballistic_density_kg_m3, "ballistic_density_kg_m3", "kg/m^3")
    cd = _pos(drag_coefficient, "drag_coefficient", "1")
    rho = _pos(air_density_kg_m3, "air_density_kg_m3", "kg/m^3")
    return 2.0 * k ** (2.0 / 3.0) / (cd * rho)


def tp12_lightest_hazardous_mass_kg(range_m, *, initial_speed_m_s, energy_j, ballistic_density_kg_m3=2600.0,
                                    drag_coefficient=1.28, air_density_kg_m3=1.225,
                                    gravity_m_s2=9.80665) -> tuple[np.ndarray, np.ndarray]:
    """Lightest hazardous mass at each range: the smaller root of step 3.

    Parameters
    ----------
    range_m : (n,) or scalar float, m (>= 0)
    initial_speed_m_s : float, m/s
    energy_j : float, J, the hazardous energy

    Returns
    -------
    mass_kg : (n,) float, kg
    branch : (n,) str, "straight-line" or "terminal-velocity" (the smaller root)
    """
    v0 = _pos(initial_speed_m_s, "initial_speed_m_s", "m/s")
    e = _pos(energy_j, "energy_j", "J")
    g = _pos(gravity_m_s2, "gravity_m_s2", "m/s^2")
    l1 = tp12_l1(ballistic_density_kg_m3, drag_coefficient, air_density_kg_m3)
    r = np.atleast_1d(np.asarray(range_m, dtype=float))
    if np.any(~np.isfinite(r)) or np.any(r < 0.0):
        raise ValueError("tp12.range_m: must be finite and >= 0 (m)")
    m_t = (2.0 * e / (g * l1)) ** 0.75
    s_t = m_t ** (1.0 / 3.0)
    s_0 = (2.0 * e / v0 ** 2) ** (1.0 / 3.0)
    c = 2.0 * math.log(v0) - math.log(2.0 * e)
    mass = np.empty(r.shape)
    branch = np.empty(r.shape, dtype=object)
    for i, ri in enumerate(r.tolist()):

        def h(s, ri=ri):
            # ln(m V0^2 exp(-2R/(L1 m^(1/3))) / 2E) in s = m^(1/3): increasing in s
            return 3.0 * math.log(s) + c - 2.0 * ri / (l1 * s)

        if s_0 >= s_t or h(s_t) <= 0.0:
            mass[i], branch[i] = m_t, "terminal-velocity"
        elif ri == 0.0:
            mass[i], branch[i] = s_0 ** 3, "straight-line"
        else:
            s = brentq(h, s_0, s_t, xtol=1e-15, rtol=1e-13, maxiter=200)
            mass[i], branch[i] = s ** 3, "straight-line"
    return mass, branch.astype(str)


def _inputs(initial_speed_m_s, mean_mass_kg, fragments_per_steradian, criteria, ballistic_density_kg_m3,
            drag_coefficient, air_density_kg_m3, gravity_m_s2) -> dict:
    if not isinstance(criteria, Criteria) and not hasattr(criteria, "energy_j"):
        raise ValueError(f"tp12.criteria: must be a Criteria, got {type(criteria).__name__}")
    return {
        "initial_speed_m_s": _pos(initial_speed_m_s, "initial_speed_m_s", "m/s"),
        "mean_mass_kg": _pos(mean_mass_kg, "mean_mass_kg", "kg"),
        "fragments_per_steradian": _pos(fragments_per_steradian, "fragments_per_steradian", "sr^-1"),
        "energy_j": _pos(criteria.energy_j, "criteria.energy_j", "J"),
        "density_m2": _pos(criteria.density_m2, "criteria.density_m2", "m^-2"),
        "presented_area_m2": _pos(criteria.presented_area_m2, "criteria.presented_area_m2", "m^2"),
        "ballistic_density_kg_m3": _pos(ballistic_density_kg_m3, "ballistic_density_kg_m3", "kg/m^3"),
        "drag_coefficient": _pos(drag_coefficient, "drag_coefficient", "1"),
        "air_density_kg_m3": _pos(air_density_kg_m3, "air_density_kg_m3", "kg/m^3"),
        "gravity_m_s2": _pos(gravity_m_s2, "gravity_m_s2", "m/s^2"),
    }


def _density(r, p: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m, branch = tp12_lightest_hazardous_mass_kg(
        r, initial_speed_m_s=p["initial_speed_m_s"], energy_j=p["energy_j"],
        ballistic_density_kg_m3=p["ballistic_density_kg_m3"], drag_coefficient=p["drag_coefficient"],
        air_density_kg_m3=p["air_density_kg_m3"], gravity_m_s2=p["gravity_m_s2"])
    rr = np.atleast_1d(np.asarray(r, dtype=float))
    with np.errstate(divide="ignore"):
        q = p["fragments_per_steradian"] / rr ** 2 * np.exp(-np.sqrt(2.0 * m / p["mean_mass_kg"]))
    return q, m, branch


def tp12_hazardous_density_m2(range_m, *, initial_speed_m_s, mean_mass_kg, fragments_per_steradian, criteria,
                              ballistic_density_kg_m3=2600.0, drag_coefficient=1.28, air_density_kg_m3=1.225,
                              gravity_m_s2=9.80665) -> np.ndarray:
    """TP-12's density of hazardous fragments at ``range_m``: ``(Q0/R^2) exp(-(2 m_h/m0)^(1/2))``.

    Parameters
    ----------
    range_m : (n,) or scalar float, m (> 0)
    initial_speed_m_s : float, m/s, ``V0``
    mean_mass_kg : float, kg, ``m0``
    fragments_per_steradian : float, sr^-1, ``Q0``
    criteria : Criteria (its ``energy_j`` is ``E``)
    ballistic_density_kg_m3, drag_coefficient, air_density_kg_m3, gravity_m_s2 : float (SI)

    Returns
    -------
    (n,) float, m^-2 (the shape of ``range_m``)
    """
    p = _inputs(initial_speed_m_s, mean_mass_kg, fragments_per_steradian, criteria, ballistic_density_kg_m3,
                drag_coefficient, air_density_kg_m3, gravity_m_s2)
    q, _, _ = _density(range_m, p)
    return q.reshape(np.shape(range_m))


def tp12_hfd(*, initial_speed_m_s, mean_mass_kg, fragments_per_steradian, criteria,
             ballistic_density_kg_m3=2600.0, drag_coefficient=1.28, air_density_kg_m3=1.225,
             gravity_m_s2=9.80665, p_hit=None, r_max_m=1e5) -> dict:
    """The TP-12 closed-form hazardous fragment distance.

    Parameters
    ----------
    initial_speed_m_s, mean_mass_kg, fragments_per_steradian, criteria, ... : as
        :func:`tp12_hazardous_density_m2`
    p_hit : float in (0, 1) or None; given: the distance where ``P(hit) = p_hit`` (density
        ``-ln(1 - p_hit) / criteria.presented_area_m2``) instead of ``criteria.density_m2``
    r_max_m : float, m, the upper end of the bracket

    Returns
    -------
    dict: ``hfd_m`` (m; ``r_max_m`` when the density is still above there, 0.0 when it is below
    already at 1e-6 m: see ``flag``), ``branch`` ("straight-line" | "terminal-velocity": the root
    that sets the lightest hazardous mass at the distance), ``lightest_hazardous_mass_kg``,
    ``criterion_m2``, ``p_hit``, ``flag`` (None or a sentence), ``inputs`` (every input, SI, with
    ``l1``), ``formula``, ``source``.
    """
    p = _inputs(initial_speed_m_s, mean_mass_kg, fragments_per_steradian, criteria, ballistic_density_kg_m3,
                drag_coefficient, air_density_kg_m3, gravity_m_s2)
    r_max = _pos(r_max_m, "r_max_m", "m")
    if p_hit is None:
        crit = p["density_m2"]
    else:
        ph = float(p_hit)
        if not 0.0 < ph < 1.0:
            raise ValueError(f"tp12.p_hit: must be in (0, 1), got {p_hit!r}")
        crit = -math.log1p(-ph) / p["presented_area_m2"]

    def f(r):
        return math.log(float(_density(r, p)[0][0])) - math.log(crit)

    flag = None
    if f(r_max) >= 0.0:
        hfd, flag = r_max, f"the density is still above the criterion at r_max_m = {r_max:g} m"
    elif f(_R_LO_M) <= 0.0:
        hfd, flag = 0.0, f"the density is below the criterion already at {_R_LO_M:g} m"
    else:
        hfd = brentq(f, _R_LO_M, r_max, xtol=1e-9, rtol=1e-12, maxiter=500)
    _, m, branch = _density(max(hfd, _R_LO_M), p)
    return {
        "hfd_m": float(hfd),
        "branch": str(branch[0]),
        "lightest_hazardous_mass_kg": float(m[0]),
        "criterion_m2": crit,
        "p_hit": None if p_hit is None else float(p_hit),
        "flag": flag,
        "inputs": {**p, "l1": tp12_l1(p["ballistic_density_kg_m3"], p["drag_coefficient"],
                                      p["air_density_kg_m3"]), "r_max_m": r_max},
        "formula": TP12_FORMULA,
        "source": TP12_SOURCE + "; k = 2600 kg/m^3 and C_D = 1.28 second-hand (two peers)",
    }


def dod_default_hfd_m(net_explosive_weight_kg) -> dict:
    """The default hazardous fragment distance of 14 CFR 420 App. E Table E-1 (policy).

    Parameters
    ----------
    net_explosive_weight_kg : float, kg (> 0), or None (no explosive weight: no distance)

    Returns
    -------
    dict: ``hfd_m`` (m), ``hfd_ft`` (ft), ``net_explosive_weight_lb``, ``formula`` (the branch
    used), ``flag`` (None, or why the value is not the table's: NEW <= 0.5 lb uses the value at
    0.5 lb), ``source`` ("14 CFR 420 App. E Table E-1"), ``label`` ("policy"). With ``None``:
    ``hfd_m`` and ``hfd_ft`` None and ``flag`` saying why.
    """
    base = {"source": DOD_SOURCE, "label": "policy"}
    if net_explosive_weight_kg is None:
        return {"hfd_m": None, "hfd_ft": None, "net_explosive_weight_lb": None, "formula": None,
                "flag": "no net explosive weight (isotropic source, or not given)", **base}
    try:
        new_kg = float(net_explosive_weight_kg)
    except (TypeError, ValueError):
        raise ValueError(f"net_explosive_weight_kg: must be a number (kg), "
                         f"got {net_explosive_weight_kg!r}") from None
    if not math.isfinite(new_kg) or new_kg <= 0.0:
        raise ValueError(f"net_explosive_weight_kg: must be positive (kg), got {net_explosive_weight_kg!r}")
    new_lb = new_kg / POUND_KG
    flag = None
    if new_lb <= 0.5:
        d_ft = 291.3 + 79.2 * math.log(0.5)
        formula = "291.3 + 79.2 ln(0.5) ft (the first formula's value at 0.5 lb)"
        flag = f"NEW {new_lb:.3g} lb is at or below the table's 0.5 lb: the value at 0.5 lb is used"
    elif new_lb < 100.0:
        d_ft, formula = 291.3 + 79.2 * math.log(new_lb), "291.3 + 79.2 ln NEW ft (0.5 < NEW < 100 lb)"
    elif new_lb <= 450.0:
        d_ft, formula = -1133.9 + 389.0 * math.log(new_lb), "-1133.9 + 389 ln NEW ft (100 <= NEW <= 450 lb)"
    else:
        d_ft, formula = 1250.0, "1250 ft (NEW > 450 lb)"
    return {"hfd_m": d_ft * FOOT_M, "hfd_ft": d_ft, "net_explosive_weight_lb": new_lb, "formula": formula,
            "flag": flag, **base}
