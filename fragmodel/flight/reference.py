"""A straightforward pure-Python implementation of the same equations, with scipy's solve_ivp.

Independent of the compiled kernels (it uses :mod:`fragmodel.frames`, ``table.evaluate`` and
the Python atmosphere functions), it serves two purposes: the baseline of ``bench/bench_flight.py``
(per-trajectory speed of ``solve_ivp(method="DOP853")``) and a cross-check of the kernels'
right-hand side in the tests. It is slow by design: one Python call per stage.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from fragmodel.aero.analytic import ConstantDrag, LinearCoefficients, NoAero
from fragmodel.aero.table import CoefficientTable
from fragmodel.atmosphere import us1976
from fragmodel.flight.body import Body
from fragmodel.flight.config import FlightConfig
from fragmodel.flight.kernels import GRAVITY_M_S2
from fragmodel.flight.state import OMEGA, POSITION, QUATERNION, VELOCITY
from fragmodel.frames import quat_multiply, quat_to_matrix

__all__ = ["python_rhs", "solve_ivp_flight"]


def python_rhs(body: Body, aero, config: FlightConfig):
    """Right-hand side ``f(t, y) -> (13,)`` of eq. 3.9-3.11 and the quaternion kinematics."""
    env = config.environment
    inertia = body.inertia_kg_m2
    inv_inertia = np.linalg.inv(inertia)
    wind = np.asarray(env.wind_m_s, dtype=float)
    const = env.atmosphere_model() if env.atmosphere == "constant" else None

    def air(altitude_m):
        if const is not None:
            return const.density_kg_m3, const.speed_of_sound_m_s
        a = us1976(altitude_m)
        return float(a["density_kg_m3"]), float(a["speed_of_sound_m_s"])

    def rhs(t, y):
        q = y[QUATERNION]
        omega = y[OMEGA]
        v_rel = y[VELOCITY] - wind
        speed = np.linalg.norm(v_rel)
        force = np.zeros(3)
        moment = np.zeros(3)
        if not isinstance(aero, NoAero) and speed > 0:
            rho, a = air(env.start_altitude_m + y[2])
            qdyn = 0.5 * rho * speed**2
            c = quat_to_matrix(q)
            if isinstance(aero, ConstantDrag):
                force = -qdyn * aero.cd * aero.reference_area_m2 * v_rel / speed
            else:
                d_body = c.T @ v_rel
                if isinstance(aero, LinearCoefficients):
                    coef = aero.evaluate(d_body)[0]
                elif isinstance(aero, CoefficientTable):
                    coef = aero.evaluate(d_body, speed / a)
                else:
                    raise ValueError(f"unsupported aerodynamic model {type(aero).__name__}")
                area, length = aero.reference_area_m2, aero.reference_length_m
                force = c @ (qdyn * area * coef[:3])
                moment = qdyn * area * length * coef[3:]
        accel = force / body.mass_kg
        if env.gravity:
            accel = accel - np.array([0.0, 0.0, GRAVITY_M_S2])
        omega_dot = inv_inertia @ (moment - np.cross(omega, inertia @ omega))
        q_dot = 0.5 * quat_multiply(q, np.concatenate([[0.0], omega]))
        out = np.empty(13)
        out[POSITION] = y[VELOCITY]
        out[VELOCITY] = accel
        out[QUATERNION] = q_dot
        out[OMEGA] = omega_dot
        return out

    return rhs


def solve_ivp_flight(body: Body, aero, y0, config: FlightConfig, t_max_s: float, rtol: float = 1e-10,
                     atol: float = 1e-10, method: str = "DOP853"):
    """Integrate one trajectory with ``scipy.integrate.solve_ivp``, stopping on the horizontal
    speed and distance conditions of ``config.stops`` (terminal events) or at ``t_max_s``.

    Returns the ``OdeResult`` (``t_events`` holds the stop time if an event fired).
    """
    rhs = python_rhs(body, aero, config)
    events = []
    stops = config.stops
    assert stops is not None, "FlightConfig refuses a configuration without stops"
    if (hs := stops.horizontal_speed_m_s) is not None:
        def hspeed(t, y):
            return y[3] - hs
        setattr(hspeed, "terminal", True)  # solve_ivp's event attribute  # noqa: B010
        events.append(hspeed)
    if (dist := stops.distance_m) is not None:
        def distance(t, y):
            return dist - y[0]
        setattr(distance, "terminal", True)  # noqa: B010
        events.append(distance)
    return solve_ivp(rhs, (0.0, t_max_s), np.asarray(y0, dtype=float), method=method, rtol=rtol, atol=atol,
                     events=events or None)
