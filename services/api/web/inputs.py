"""What an ensemble was asked to fly, in words, for its block on the fragment page: members and
seed, launch speed and its spreads, attitude and spin, stop conditions, atmosphere, gravity and
wind, aerodynamics and integrator. Read from the stored spec as the v2 tree
(``EnsemblePublic.spec``: defaults filled in, units in the names)."""

from __future__ import annotations

import math
from typing import Any


def _g(x: Any, digits: int = 4) -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    return f"{v:.{digits}g}" if math.isfinite(v) else str(v)


def _vector(v: Any, unit: str) -> str:
    return "(" + ", ".join(_g(c) for c in (v or [])) + f") {unit}"


def _distribution(d: Any, unit: str) -> str:
    if d is None:
        return "none"
    if not isinstance(d, dict):
        return f"{_g(d)} {unit}".strip()
    kind = d.get("kind")
    if kind == "fixed":
        return f"{_g(d.get('value'))} {unit}".strip()
    if kind in ("uniform", "loguniform"):
        return f"{kind} {_g(d.get('low'))} to {_g(d.get('high'))} {unit}".strip()
    if kind == "normal":
        return f"normal, mean {_g(d.get('mean'))}, sigma {_g(d.get('sigma'))} {unit}".strip()
    if kind == "lognormal":
        return f"lognormal, median {_g(d.get('median'))}, sigma(ln) {_g(d.get('sigma'))} {unit}".strip()
    if kind == "list":
        values = list(d.get("values") or [])
        shown = ", ".join(_g(v) for v in values[:6]) + (", ..." if len(values) > 6 else "")
        return f"one of {shown} {unit}".strip()
    return str(d)


def _stop(stop: dict) -> str:
    parts = []
    if stop.get("horizontal_speed_m_s") is not None:
        parts.append(f"velocity along x below {_g(stop['horizontal_speed_m_s'])} m/s")
    if stop.get("speed_m_s") is not None:
        parts.append(f"speed below {_g(stop['speed_m_s'])} m/s")
    if stop.get("distance_m") is not None:
        parts.append(f"x beyond {_g(stop['distance_m'])} m")
    if stop.get("ground"):
        parts.append("the ground (altitude 0)")
    if stop.get("time_s") is not None:
        parts.append(f"time {_g(stop['time_s'])} s")
    return ("the first of: " if len(parts) > 1 else "") + "; ".join(parts) if parts else "-"


def _atmosphere(env: dict) -> str:
    altitude = float(env.get("start_altitude_m") or 0.0)
    if env.get("atmosphere") == "standard":
        return f"U.S. Standard Atmosphere 1976 from {_g(altitude)} m altitude"
    t, p, r = env.get("temperature_k"), env.get("pressure_pa"), env.get("gas_constant_j_kg_k")
    try:
        pressure = f"{float(p) / 1000.0:.5g} kPa"  # type: ignore[arg-type]  # None: TypeError, below
        rho = f", density {float(p) / (float(r) * float(t)):.4g} kg/m^3"  # type: ignore[arg-type]
    except (TypeError, ValueError, ZeroDivisionError):
        return f"constant: {t} K, {p} Pa"
    return f"constant: {_g(t)} K, {pressure}{rho}"


def _aero(aero: dict, aero_database_id: int | None) -> str:
    kind = aero.get("kind")
    damping = ", rate damping" if aero.get("rate_damping") else ""
    if kind == "constant_drag":
        return f"constant drag, C_D {_g(aero.get('cd'))} on {_g(aero.get('reference_area_m2'))} m^2{damping}"
    if kind == "none":
        return "none (vacuum)"
    if aero_database_id is not None:
        return f"coefficient table {aero_database_id}{damping}"
    return f"{kind}{damping}"


def ensemble_inputs(spec: dict | None, *, n_requested: int, aero_database_id: int | None = None
                    ) -> list[tuple[str, str]]:
    """``(label, value)`` pairs describing the ensemble's inputs (``spec``: the v2 tree)."""
    spec = spec or {}
    initial = spec.get("initial") or {}
    velocity = [float(c) for c in (initial.get("velocity_m_s") or [0.0, 0.0, 0.0])]
    speed = math.sqrt(sum(c * c for c in velocity))
    launch = f"{_g(speed)} m/s"
    if speed > 0 and (velocity[1] or velocity[2] or velocity[0] < 0):
        launch += " along " + _vector([c / speed for c in velocity], "").strip()
    elif speed > 0:
        launch += " along +x"
    if float(spec.get("speed_sigma_m_s") or 0.0) > 0:
        launch += f", sigma {_g(spec['speed_sigma_m_s'])} m/s"
    if float(spec.get("direction_cone_deg") or 0.0) > 0:
        launch += f", within a {_g(spec['direction_cone_deg'])} deg cone"
    if any(float(c) for c in (initial.get("position_m") or [])):
        launch += ", from " + _vector(initial["position_m"], "m")
    uniform = spec.get("attitude", "uniform") == "uniform"
    attitude = "uniform on SO(3)" if uniform else "fixed (initial.quaternion)"
    if spec.get("angular_speed_deg_s") is not None:
        spin = _distribution(spec["angular_speed_deg_s"], "deg/s") + " about a random body axis"
    else:
        spin = _vector(initial.get("angular_velocity_body_rad_s"), "rad/s") + " (body axes)"
    env = spec.get("environment") or {}
    wind = env.get("wind_m_s") or []
    integ = spec.get("integrator") or {}
    if integ.get("method") == "adaptive":
        rtol = integ.get("rtol")
        integrator = "adaptive Dormand-Prince 5(4), " + (
            "per-group tolerances" if isinstance(rtol, dict) else f"rtol {_g(rtol)}"
        )
    else:
        integrator = f"RK4, step {_g(integ.get('dt_s'))} s"
    rows = [
        ("Members", f"{n_requested} (seed {spec.get('seed', 0)})"),
        ("Launch speed", launch),
        ("Attitude", attitude),
        ("Initial spin", spin),
        ("Stop", _stop(spec.get("stop") or {})),
        ("Atmosphere", _atmosphere(env)),
        ("Gravity", "9.80665 m/s^2 along -z" if env.get("gravity") else "off"),
    ]
    if any(float(c) for c in wind):
        rows.append(("Wind", _vector(wind, "m/s")))
    scale = spec.get("scale")
    if isinstance(scale, dict) and not (scale.get("kind") == "fixed" and float(scale.get("value", 1)) == 1.0):
        rows.append(("Size scale", _distribution(scale, "")))
    rows += [
        ("Aerodynamics", _aero(spec.get("aero") or {}, aero_database_id)),
        ("Integrator", integrator),
    ]
    return rows
