"""Everything about a flight except the body, the aerodynamics and the initial state.

:class:`FlightConfig` (stop conditions, environment, integrator, rate damping, drift stations,
history) and its parts :class:`EnvironmentConfig`, :class:`IntegratorConfig` (with
:class:`StepControl`) and :class:`StopConditions`: frozen dataclasses in SI units that check
their values on construction. The TOML sections that describe them are parsed in
:mod:`fragmodel.flight.toml`; the kernels' arrays are built from them in
:mod:`fragmodel.flight.marshal`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fragmodel.aero.analytic import positive_number
from fragmodel.atmosphere import ATMOSPHERES, ConstantAtmosphere, StandardAtmosphere
from fragmodel.flight.state import STATE_GROUPS, STATE_SIZE

__all__ = ["EnvironmentConfig", "StepControl", "IntegratorConfig", "StopConditions", "FlightConfig"]


@dataclass(frozen=True)
class EnvironmentConfig:
    """Atmosphere, gravity and wind.

    Attributes
    ----------
    atmosphere : "constant" or "standard" (U.S. Standard Atmosphere 1976 by altitude)
    temperature_k, pressure_pa, gas_constant_j_kg_k, gamma : the constant atmosphere (report
        Table 3-1 by default: 298 K, 101325 Pa, 287.097 J/(kg K), 1.4 -> rho = 1.184 kg/m^3)
    start_altitude_m : float, m, altitude of the inertial origin; altitude = start + z
    gravity : bool, 9.80665 m/s^2 along -z when on
    wind_m_s : (3,) float, constant wind in inertial axes, m/s
    """

    atmosphere: str = "constant"
    temperature_k: float = 298.0
    pressure_pa: float = 101325.0
    gas_constant_j_kg_k: float = 287.097
    gamma: float = 1.4
    start_altitude_m: float = 0.0
    gravity: bool = False
    wind_m_s: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.atmosphere not in ATMOSPHERES:
            raise ValueError(f"unknown atmosphere {self.atmosphere!r}; expected one of {list(ATMOSPHERES)}")
        wind = np.asarray(self.wind_m_s, dtype=float)
        if wind.shape != (3,) or not np.all(np.isfinite(wind)):
            raise ValueError(f"wind_m_s must be 3 finite numbers, got {self.wind_m_s!r}")
        object.__setattr__(self, "wind_m_s", tuple(float(w) for w in wind))
        alt = float(self.start_altitude_m)
        if not math.isfinite(alt):
            raise ValueError(f"start_altitude_m must be finite, got {self.start_altitude_m!r}")
        if self.atmosphere == "standard" and not (-5000.0 <= alt <= 86000.0):
            raise ValueError(f"start_altitude_m={alt} is outside the standard atmosphere's "
                             "range [-5000, 86000] m")
        object.__setattr__(self, "start_altitude_m", alt)
        if not isinstance(self.gravity, (bool, np.bool_)):
            raise ValueError(f"gravity must be true or false, got {self.gravity!r}")
        self.atmosphere_model()  # validates the constants

    def atmosphere_model(self):
        """The :mod:`fragmodel.atmosphere` model these settings describe."""
        if self.atmosphere == "constant":
            return ConstantAtmosphere(self.temperature_k, self.pressure_pa, self.gas_constant_j_kg_k,
                                      self.gamma)
        return StandardAtmosphere(self.gamma)


@dataclass(frozen=True)
class StepControl:
    """Numerical constants of the integrators and the event locator, in one place.

    Attributes
    ----------
    safety : float, step-size safety factor of the adaptive controller (Hairer's 0.9)
    min_factor, max_factor : float, bounds of the step-size change per step (0.2, 10)
    min_step_s : float, s, an adaptive step below this fails the member (stop reason "failed")
    event_theta_tol : float, events and stations are located to this fraction of a step
        (1e-12 of a 1e-5 s step is 1e-17 s: far below any integration error)
    event_max_iterations : int, Illinois iterations per located event (converges in ~10)
    pi_beta : float, weight of the previous error in the PI step-size controller (Hairer's
        DOPRI5 value 0.04; 0 = the classical controller)
    """

    safety: float = 0.9
    min_factor: float = 0.2
    max_factor: float = 10.0
    min_step_s: float = 1e-13
    event_theta_tol: float = 1e-12
    event_max_iterations: int = 100
    pi_beta: float = 0.04


@dataclass(frozen=True)
class IntegratorConfig:
    """Time integration.

    Attributes
    ----------
    method : "rk4" (the report's fixed step) or "adaptive" (Dormand-Prince 5(4))
    dt_s : float, s, RK4 step (the report's study: 1e-5 s) with ``step = "fixed"``
    step : "fixed" (every RK4 step ``dt_s``) or "scaled": each RK4 step follows the flight,
        ``h = min(dt_max_s, lengths_per_step * L_r / |u|, rad_per_step / |omega|)`` from the state
        at the step's start (L_r the member's reference length, u the airspeed, omega the body
        rate): full flights that slow from km/s to tens of m/s take steps of the flight's own
        time scales (docs/validation.md checks it against the fixed step). Both kernels.
    lengths_per_step : float, reference lengths flown per scaled step
    rad_per_step : float, rad, rotation per scaled step
    rtol : float or dict, relative tolerance of the adaptive method; a dict gives one value per
        state group (keys of ``STATE_GROUPS``: position_m, velocity_m_s, quaternion, omega_rad_s)
    atol : float or dict, absolute tolerance in each group's SI unit (m, m/s, 1, rad/s)
    dt_max_s : float, s, largest adaptive or scaled step
    dt_first_s : float or None, s, first adaptive step (None: chosen automatically)
    max_steps : int, safety limit on the number of steps (stop reason "max_steps")
    control : StepControl
    """

    method: str = "rk4"
    dt_s: float = 1e-5
    step: str = "fixed"
    lengths_per_step: float = 4.0
    rad_per_step: float = 0.2
    rtol: float | dict = 1e-9
    atol: float | dict = field(default_factory=lambda: {"position_m": 1e-7, "velocity_m_s": 1e-7,
                                                         "quaternion": 1e-10, "omega_rad_s": 1e-7})
    dt_max_s: float = 1e-2
    dt_first_s: float | None = None
    max_steps: int = 20_000_000
    control: StepControl = field(default_factory=StepControl)

    def __post_init__(self) -> None:
        if self.method not in ("rk4", "adaptive"):
            raise ValueError(f"unknown integrator method {self.method!r}; expected 'rk4' or 'adaptive'")
        object.__setattr__(self, "dt_s", positive_number(self.dt_s, "integrator dt_s"))
        if self.step not in ("fixed", "scaled"):
            raise ValueError(f"unknown integrator step {self.step!r}; expected 'fixed' or 'scaled'")
        if self.step == "scaled" and self.method != "rk4":
            raise ValueError("integrator step = 'scaled' is an RK4 step rule; the adaptive method "
                             "controls its own step")
        object.__setattr__(self, "lengths_per_step",
                           positive_number(self.lengths_per_step, "integrator lengths_per_step"))
        object.__setattr__(self, "rad_per_step",
                           positive_number(self.rad_per_step, "integrator rad_per_step"))
        object.__setattr__(self, "dt_max_s", positive_number(self.dt_max_s, "integrator dt_max_s"))
        if self.dt_first_s is not None:
            object.__setattr__(self, "dt_first_s", positive_number(self.dt_first_s, "integrator dt_first_s"))
        if not (isinstance(self.max_steps, (int, np.integer)) and self.max_steps > 0):
            raise ValueError(f"integrator max_steps must be a positive integer, got {self.max_steps!r}")
        self.tolerance_vectors()

    def tolerance_vectors(self) -> tuple[np.ndarray, np.ndarray]:
        """(13,) rtol and atol vectors."""
        out = []
        for name, value in (("rtol", self.rtol), ("atol", self.atol)):
            vec = np.empty(STATE_SIZE)
            if isinstance(value, dict):
                unknown = set(value) - set(STATE_GROUPS)
                missing = set(STATE_GROUPS) - set(value)
                if unknown or missing:
                    raise ValueError(f"integrator {name} groups must be exactly {list(STATE_GROUPS)}; "
                                     f"unknown {sorted(unknown)}, missing {sorted(missing)}")
                for g, sl in STATE_GROUPS.items():
                    vec[sl] = positive_number(value[g], f"integrator {name}[{g}]")
            else:
                vec[:] = positive_number(value, f"integrator {name}")
            out.append(vec)
        return out[0], out[1]


@dataclass(frozen=True)
class StopConditions:
    """Stop conditions; any combination, the first reached wins (None / False = off).

    Attributes
    ----------
    horizontal_speed_m_s : float, m/s, stop when the velocity component along the initial
        flight direction (inertial x) falls to this value (the report's 1 km/s)
    speed_m_s : float, m/s, stop when the total speed falls to this value
    distance_m : float, m, stop when x (downrange distance) reaches this value
    ground : bool, stop when the altitude (start altitude + z) reaches 0
    time_s : float, s, stop at this time
    """

    horizontal_speed_m_s: float | None = None
    speed_m_s: float | None = None
    distance_m: float | None = None
    ground: bool = False
    time_s: float | None = None

    def __post_init__(self) -> None:
        for name in ("horizontal_speed_m_s", "speed_m_s", "distance_m", "time_s"):
            v = getattr(self, name)
            if v is None:
                continue
            object.__setattr__(self, name, positive_number(v, f"stop {name}"))
        if not isinstance(self.ground, (bool, np.bool_)):
            raise ValueError(f"stop ground must be true or false, got {self.ground!r}")
        if not self.any():
            raise ValueError("no stop condition: give at least one of horizontal_speed_m_s, speed_m_s, "
                             "distance_m, ground, time_s")

    def any(self) -> bool:
        return bool(self.ground) or any(getattr(self, n) is not None for n in
                                        ("horizontal_speed_m_s", "speed_m_s", "distance_m", "time_s"))


@dataclass(frozen=True)
class FlightConfig:
    """Everything about a flight except the body, the aerodynamics and the initial state.

    Attributes
    ----------
    stops : StopConditions (required: at least one condition)
    environment : EnvironmentConfig
    integrator : IntegratorConfig
    rate_damping : bool, add the table's rate derivatives (C += D @ omega L_r / U)
    drift_stations_m : (k,) float, m, positive, strictly increasing x stations where lateral drift
        sqrt(y^2 + z^2) (eq. 5.1), speed, angular speed and time are recorded
    history_every : int, record every k-th step (and always the first and final point);
        0 = no history
    range_stations_m : (kr,) float, m, positive, strictly increasing radii of spheres about the
        inertial origin: the state at each member's first outward crossing of each is recorded
        (``BatchResult.range_crossings``; the hazard study's in-flight densities). Empty: off,
        and the kernels do no per-step work for it but one comparison
    """

    stops: StopConditions | None = None
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    rate_damping: bool = False
    drift_stations_m: tuple = ()
    history_every: int = 0
    range_stations_m: tuple = ()

    def __post_init__(self) -> None:
        if self.stops is None:
            raise ValueError("no stop condition: FlightConfig needs stops=StopConditions(...)")
        if not isinstance(self.stops, StopConditions):
            raise ValueError(f"stops must be a StopConditions, got {type(self.stops).__name__}")
        st = np.asarray(self.drift_stations_m, dtype=float).reshape(-1)
        if not np.all(np.isfinite(st)) or np.any(st <= 0):
            raise ValueError("drift_stations_m must be positive finite downrange distances x (m; the "
                             f"drift ratio is drift / x), got {st.tolist()}")
        if st.size > 1 and np.any(np.diff(st) <= 0):
            raise ValueError(f"drift_stations_m must be strictly increasing, got {st.tolist()}")
        object.__setattr__(self, "drift_stations_m", tuple(float(s) for s in st))
        rs = np.asarray(self.range_stations_m, dtype=float).reshape(-1)
        if not np.all(np.isfinite(rs)) or np.any(rs <= 0):
            raise ValueError(f"range_stations_m must be positive finite radii (m), got {rs.tolist()}")
        if rs.size > 1 and np.any(np.diff(rs) <= 0):
            raise ValueError(f"range_stations_m must be strictly increasing, got {rs.tolist()}")
        object.__setattr__(self, "range_stations_m", tuple(float(r) for r in rs))
        if not (isinstance(self.history_every, (int, np.integer)) and self.history_every >= 0):
            raise ValueError(f"history_every must be a non-negative integer, got {self.history_every!r}")
        if not isinstance(self.rate_damping, (bool, np.bool_)):
            raise ValueError(f"rate_damping must be true or false, got {self.rate_damping!r}")
