"""Analyses of section 5 built on ensemble results: 1DOF comparisons, spin sweep, size sweep.

Single-drag-coefficient (1DOF) model (Appendix C)
-------------------------------------------------
``m dv/dr = -b v^2`` with ``b = 0.5 C_D rho A_r``: ``v(r) = v0 exp(-b r / m)`` (eq. C.8), so the
distance to slow from ``v0`` to ``v1`` is ``r1 = (m / b) ln(v0 / v1)``. The report uses one
coefficient table at high Mach (section 3.2.2: no Mach dependence above about Mach 3). A table
with several Mach numbers gives a drag coefficient ``C_D(M)`` per Mach; the 1DOF model needs
one number, and the one that reproduces the exact distance of the Mach-dependent 1DOF equation
``m v dv/dr = -0.5 rho A C_D(v/a) v^2`` between ``v0`` and ``v1`` is the harmonic mean over
``ln v``::

    C_eff = ln(v0 / v1) / integral_{v1}^{v0} dv / (v C_D(v / a))

(:func:`effective_cd`, evaluated with the table's own linear interpolation in Mach and the
trapezoid rule on 200 log-spaced speeds). ``mean_cd`` is eq. C.1's sphere average
(:func:`fragmodel.aero.derived.mean_drag`), ``min_cd`` and ``max_cd`` the extremes over
orientation (:func:`fragmodel.aero.derived.drag_extrema`), each turned into one effective value
this way; the per-Mach values are reported too.

Size scaling (eq. C.10-C.12): with mass ``m0 s^3`` and area ``A0 s^2`` for a length
``L = s L0``, ``v(L) = v0 exp(-C / L)`` with ``C = 0.5 rho C_D A0 L0 d / m0``.

Steady tumbling rate (section 5.3)
----------------------------------
Defined here as the median final angular speed of the zero-initial-spin ensemble (the report:
"the most probable final angular velocity for no initial rotation ... approximately 1e5 deg/s").
The sweep value "above which the final rate follows the initial one" is the smallest non-zero
initial angular speed whose median final angular speed lies within a factor
:attr:`AnalysisOptions.follow_factor` of it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["AnalysisOptions", "air_state", "drag_by_mach", "effective_cd", "one_dof_block",
           "one_dof_curve", "size_one_dof", "steady_tumbling", "drag_constant"]


@dataclass(frozen=True)
class AnalysisOptions:
    """Numerical choices of the analyses.

    Attributes
    ----------
    quadrature_points : int, log-spaced speeds of the effective-drag integral (200 resolves a
        piecewise-linear C_D(M) between table Mach numbers to < 1e-4 relative)
    curve_points : int, points of the plotted 1DOF curves
    follow_factor : float, "the final rate follows the initial one" when their ratio is within
        this factor (2: the same octave)
    size_iterations : int, most fixed-point iterations for the speed range of a size case (the
        effective C_D depends on the final speed it predicts; the iteration contracts more slowly
        the more a fragment slows: 4 iterations left a 3e-4 relative error at 0.5 cm, so it runs
        to ``size_rtol`` instead, typically 5-15 iterations)
    size_rtol : float, relative change of the predicted speed at which the iteration stops
    """

    quadrature_points: int = 200
    curve_points: int = 200
    follow_factor: float = 2.0
    size_iterations: int = 200
    size_rtol: float = 1e-12


OPTIONS = AnalysisOptions()


def drag_constant(cd: float, density_kg_m3: float, area_m2: float) -> float:
    """``b = 0.5 C_D rho A`` (eq. C.6), kg/m (:func:`fragmodel.flight.onedof.drag_parameter`)."""
    from fragmodel.flight import onedof

    return float(onedof.drag_parameter(cd, density_kg_m3, area_m2))


def air_state(environment) -> tuple[float, float]:
    """(density kg/m^3, speed of sound m/s) at the start altitude of a flight environment."""
    from fragmodel.atmosphere import ConstantAtmosphere, us1976

    model = environment.atmosphere_model()
    if isinstance(model, ConstantAtmosphere):
        return model.density_kg_m3, model.speed_of_sound_m_s
    st = us1976(environment.start_altitude_m)
    return float(st["density_kg_m3"]), float(st["speed_of_sound_m_s"])


def drag_by_mach(aero) -> dict | None:
    """Mean (eq. C.1), minimum and maximum drag coefficient at each Mach of a model.

    Returns
    -------
    dict with ``mach (nm,)``, ``mean_cd (nm,)``, ``min_cd (nm,)``, ``max_cd (nm,)`` (on the
    model's reference area), ``reference_area_m2``; None for a model without drag (NoAero).
    """
    from fragmodel.aero.derived import drag_extrema, mean_drag
    from fragmodel.aero.table import CoefficientTable
    from fragmodel.flight import ConstantDrag

    if isinstance(aero, CoefficientTable):
        mean = np.array([mean_drag(aero, k) for k in range(aero.mach.size)])
        ext = [drag_extrema(aero, k) for k in range(aero.mach.size)]
        return {"mach": aero.mach.copy(), "mean_cd": mean, "min_cd": np.array([e[0][0] for e in ext]),
                "max_cd": np.array([e[1][0] for e in ext]), "reference_area_m2": aero.reference_area_m2}
    if isinstance(aero, ConstantDrag):
        one = np.array([aero.cd])
        return {"mach": np.array([1.0]), "mean_cd": one, "min_cd": one, "max_cd": one,
                "reference_area_m2": aero.reference_area_m2}
    return None


def _cd_at(mach_grid, cd, mach):
    if mach_grid.size == 1:
        return np.full_like(np.asarray(mach, float), cd[0])
    return np.interp(mach, mach_grid, cd)  # clamped at the ends, as the flight kernel does


def effective_cd(mach_grid, cd, v0: float, v1: float, speed_of_sound: float,
                 options: AnalysisOptions = OPTIONS) -> float:
    """Constant C_D giving the Mach-dependent 1DOF distance from ``v0`` to ``v1`` (m/s).

    Parameters
    ----------
    mach_grid, cd : (nm,) float, drag coefficient per Mach
    v0, v1 : float, m/s, start and end speed (v0 > v1 > 0; equal speeds give C_D(v0))
    speed_of_sound : float, m/s
    """
    mg = np.asarray(mach_grid, float)
    c = np.asarray(cd, float)
    if mg.shape != c.shape:
        raise ValueError(f"mach_grid and cd must have the same shape, got {mg.shape} and {c.shape}")
    if not (v0 > 0 and v1 > 0):
        raise ValueError(f"speeds must be positive, got v0={v0}, v1={v1}")
    if abs(math.log(v0 / v1)) < 1e-12:
        return float(_cd_at(mg, c, np.array([v0 / speed_of_sound]))[0])
    lv = np.linspace(math.log(v1), math.log(v0), int(options.quadrature_points))
    inv = 1.0 / _cd_at(mg, c, np.exp(lv) / speed_of_sound)
    return float((lv[-1] - lv[0]) / np.trapezoid(inv, lv))


def one_dof_block(aero, mass_kg: float, v0: float, v1: float, environment,
                  options: AnalysisOptions = OPTIONS) -> dict | None:
    """Summary ``one_dof`` block: effective mean/min/max C_D and the 1DOF distance to ``v1``.

    Returns
    -------
    dict with ``mean_cd, min_cd, max_cd`` (effective constants), ``distance_mean_cd_m``,
    ``distance_min_cd_m``, ``distance_max_cd_m`` (eq. C.8 inverted), ``per_mach`` (the
    per-Mach values), ``density_kg_m3``, ``reference_area_m2``; None without drag.
    """
    from fragmodel.flight import onedof

    d = drag_by_mach(aero)
    if d is None:
        return None
    rho, a = air_state(environment)
    out = {"per_mach": {"mach": d["mach"].tolist(), "mean_cd": d["mean_cd"].tolist(),
                        "min_cd": d["min_cd"].tolist(), "max_cd": d["max_cd"].tolist()},
           "density_kg_m3": rho, "speed_of_sound_m_s": a, "reference_area_m2": d["reference_area_m2"],
           "v0_m_s": float(v0), "v1_m_s": float(v1)}
    for key in ("mean_cd", "min_cd", "max_cd"):
        cd = effective_cd(d["mach"], d[key], v0, v1, a, options)
        out[key] = cd
        b = drag_constant(cd, rho, d["reference_area_m2"])
        # eq. C.8 solved for r at v = v1
        out[f"distance_{key}_m"] = (float(onedof.distance_to_speed(v1, v0, mass_kg, b)) if b > 0
                                    else float("inf"))
    return out


def one_dof_curve(block: dict, key: str, mass_kg: float, r_max_m: float,
                  options: AnalysisOptions = OPTIONS) -> tuple[np.ndarray, np.ndarray]:
    """(r (m,) m, v (m,) m/s) of eq. C.8 with the block's effective ``key`` coefficient."""
    from fragmodel.flight import onedof

    r = np.linspace(0.0, float(r_max_m), int(options.curve_points))
    b = drag_constant(block[key], block["density_kg_m3"], block["reference_area_m2"])
    return r, np.asarray(onedof.v_of_r(r, block["v0_m_s"], mass_kg, b), dtype=float)


def size_one_dof(aero, mass_kg: float, reference_length_m: float, lengths_m, distance_m: float,
                 v0: float, environment, options: AnalysisOptions = OPTIONS,
                 volume_m3: float | None = None) -> dict | None:
    """1DOF speed after ``distance_m`` for geometrically similar fragments (eq. C.10-C.12).

    Parameters
    ----------
    aero : drag model of the reference fragment (area A0 at length L0)
    mass_kg : float, m0 of the reference fragment
    reference_length_m : float, L0
    lengths_m : (k,) float, lengths L (m)
    distance_m, v0 : float, flight distance d (m) and initial speed (m/s)
    volume_m3 : float or None, V0 (gives rho_s = m0/V0 and c1 = V0/L0^3 of eq. C.12; without it
        only their product m0/L0^3 is known, which is all C needs)

    Returns
    -------
    dict with ``lengths_m (k,)``, ``speed_m_s (k,)``, ``C_m (k,)`` (the constant of eq. C.12,
    m, with the effective mean C_D of each case's speed range), ``mean_cd (k,)``; None without
    drag.
    """
    from fragmodel.flight import onedof

    d = drag_by_mach(aero)
    if d is None:
        return None
    rho, a = air_state(environment)
    L = np.asarray(lengths_m, float).reshape(-1)
    L0 = float(reference_length_m)
    c2 = d["reference_area_m2"] / L0 ** 2
    if volume_m3:
        rho_s, c1 = mass_kg / volume_m3, volume_m3 / L0 ** 3
    else:
        rho_s, c1 = mass_kg / L0 ** 3, 1.0
    speeds, cs, cds = [], [], []
    for Lk in L:
        v1 = v0
        cd = float(_cd_at(d["mach"], d["mean_cd"], np.array([v0 / a]))[0])
        for _ in range(int(options.size_iterations)):
            cd = effective_cd(d["mach"], d["mean_cd"], v0, v1, a, options)
            # eq. C.12 with A = c2 L^2, c2 = A0/L0^2, and rho_s c1 = m0/L0^3
            C = float(onedof.size_constant(rho, cd, distance_m, c2, rho_s, c1))
            v_new = float(onedof.v_of_size(Lk, v0, C))
            done = abs(v_new - v1) <= options.size_rtol * v_new
            v1 = v_new
            if done:
                break
        else:
            raise ValueError(f"size 1DOF speed for L = {Lk} m did not converge in "
                             f"{options.size_iterations} iterations")
        speeds.append(v1)
        cs.append(C)
        cds.append(cd)
    return {"lengths_m": L, "speed_m_s": np.array(speeds), "C_m": np.array(cs), "mean_cd": np.array(cds)}


def steady_tumbling(spin_cases: list[dict], options: AnalysisOptions = OPTIONS) -> dict:
    """Steady tumbling rate and where the final rate starts following the initial one.

    Parameters
    ----------
    spin_cases : list of dicts with ``initial_angular_speed_deg_s`` and the quantile block
        ``final_angular_speed_deg_s``

    Returns
    -------
    dict with ``steady_tumbling_rate_deg_s`` (median final rate of the zero-spin case; NaN if
    there is none), ``follows_initial_from_deg_s`` (None if no case qualifies), ``ratios``
    (median final / initial per non-zero case) and ``definition``.
    """
    steady = float("nan")
    for c in spin_cases:
        if c["initial_angular_speed_deg_s"] == 0:
            steady = float(c["final_angular_speed_deg_s"]["median"])
    ratios = []
    follows = None
    for c in sorted(spin_cases, key=lambda c: c["initial_angular_speed_deg_s"]):
        w0 = float(c["initial_angular_speed_deg_s"])
        if w0 <= 0:
            continue
        r = float(c["final_angular_speed_deg_s"]["median"]) / w0
        ratios.append({"initial_angular_speed_deg_s": w0, "median_final_over_initial": r})
        if follows is None and 1.0 / options.follow_factor <= r <= options.follow_factor:
            follows = w0
    return {"steady_tumbling_rate_deg_s": steady, "follows_initial_from_deg_s": follows, "ratios": ratios,
            "definition": "steady rate = median final angular speed of the zero-initial-spin case; "
                          "follows_initial_from = smallest non-zero initial speed whose median final "
                          f"speed is within a factor {options.follow_factor:g} of it"}
