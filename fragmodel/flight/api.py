"""Python API of the 6DOF integrator: bodies, aerodynamic models, configuration, fly, fly_batch.

This layer validates inputs, converts them to the plain SI arrays of
:mod:`fragmodel.flight.kernels` and back, and spreads large batches over processes. It does no
per-step work.
"""

from __future__ import annotations

import atexit
import math
import multiprocessing
import os
import sys
import threading
import warnings
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context

import numpy as np

from fragmodel.aero.table import CoefficientTable, MachClampWarning
from fragmodel.atmosphere import ATMOSPHERES, ConstantAtmosphere, StandardAtmosphere, atmosphere_arrays
from fragmodel.flight import kernels as K
from fragmodel.flight import lanes as _lanes
from fragmodel.flight.results import HISTORY_COLUMNS, BatchResult, FlightResult
from fragmodel.flight.state import (
    OMEGA,
    POSITION,
    QUATERNION,
    STATE_GROUPS,
    STATE_SIZE,
    VELOCITY,
    InitialState,
    pack_states,
)

__all__ = [
    "Body",
    "ConstantDrag",
    "NoAero",
    "LinearCoefficients",
    "EnvironmentConfig",
    "IntegratorConfig",
    "StepControl",
    "StopConditions",
    "FlightConfig",
    "FlightResult",
    "BatchResult",
    "fly",
    "fly_batch",
    "STATE_GROUPS",
    "HISTORY_COLUMNS",
    "shutdown_pool",
    "pool_start_method",
]

_HISTORY_CHUNK_ROWS = 2048
_CHUNK_MEMBERS = 64  # members per kernel call (progress granularity, process work unit)
_LANE_CHUNK_MEMBERS = 256  # members per lane-kernel call: lanes refill within a call (docs/benchmarks.md)
KERNELS = ("lanes", "scalar")
PARALLEL = ("threads", "processes")
_MIN_MEMBERS_FOR_PROCESSES = 32  # below this a process pool costs more than it saves


def _positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


# ----------------------------------------------------------------------------- bodies, models

@dataclass(frozen=True)
class Body:
    """Rigid body: mass and inertia tensor about the centre of mass in body axes.

    Attributes
    ----------
    mass_kg : float, kg
    inertia_kg_m2 : (3, 3) float, kg m^2, symmetric positive definite; off-diagonal entries are
        the tensor's (``-integral x y dm``, eq. 3.12), so body axes need not be principal.
    """

    mass_kg: float
    inertia_kg_m2: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_kg", _positive(self.mass_kg, "mass_kg"))
        inertia = np.array(self.inertia_kg_m2, dtype=float)
        if inertia.shape != (3, 3):
            raise ValueError(f"inertia_kg_m2 must have shape (3, 3), got {inertia.shape}")
        if not np.all(np.isfinite(inertia)):
            raise ValueError("inertia_kg_m2 must be finite")
        scale = np.max(np.abs(inertia))
        if scale == 0 or not np.allclose(inertia, inertia.T, rtol=0, atol=1e-9 * scale):
            raise ValueError(f"inertia_kg_m2 must be a symmetric non-zero matrix, got {inertia.tolist()}")
        inertia = 0.5 * (inertia + inertia.T)
        moments = np.linalg.eigvalsh(inertia)
        if moments[0] <= 0:
            raise ValueError("inertia_kg_m2 must be positive definite "
                             f"(principal moments {moments.tolist()})")
        if moments[0] + moments[1] < moments[2] * (1 - 1e-9):
            raise ValueError("inertia_kg_m2 violates the triangle inequality of a rigid body "
                             f"(principal moments {moments.tolist()})")
        inertia.setflags(write=False)
        object.__setattr__(self, "inertia_kg_m2", inertia)

    @property
    def inverse_inertia(self) -> np.ndarray:
        """(3, 3) float, 1/(kg m^2)."""
        return np.linalg.inv(self.inertia_kg_m2)

    @classmethod
    def from_mass_properties(cls, mass) -> Body:
        """From a :class:`fragmodel.geometry.MassProperties` (or anything with ``mass_kg`` and
        ``inertia_kg_m2``)."""
        return cls(mass.mass_kg, mass.inertia_kg_m2)

    @classmethod
    def from_fragment(cls, fragment) -> Body:
        """From a :class:`fragmodel.geometry.Fragment`."""
        return cls.from_mass_properties(fragment.mass)


@dataclass(frozen=True)
class ConstantDrag:
    """Orientation-independent drag (report Appendix C): ``F = -0.5 rho |u| C_D A u`` with
    ``u`` the velocity relative to the air; no side force, no moment.

    Attributes
    ----------
    cd : float, drag coefficient (>= 0)
    reference_area_m2 : float, m^2
    """

    cd: float
    reference_area_m2: float

    def __post_init__(self) -> None:
        cd = float(self.cd)
        if not (math.isfinite(cd) and cd >= 0):
            raise ValueError(f"cd must be a non-negative number, got {self.cd!r}")
        object.__setattr__(self, "cd", cd)
        object.__setattr__(self, "reference_area_m2", _positive(self.reference_area_m2,
                                                                "reference_area_m2"))


@dataclass(frozen=True)
class LinearCoefficients:
    """Smooth analytic coefficient field, linear in the unit flight direction ``u`` (body axes):
    ``C_F = A u``, ``C_M = B u``. Used for verification: it has side forces and moments, is
    infinitely smooth (unlike an interpolated table) and rotates exactly (``A' = Q A Q^T``).
    The drag ``-u . C_F = -u^T A u`` is positive at every attitude when the symmetric part of
    ``A`` is negative definite.

    Attributes
    ----------
    force_matrix : (3, 3) float, A
    moment_matrix : (3, 3) float, B
    reference_area_m2 : float, m^2
    reference_length_m : float, m
    """

    force_matrix: np.ndarray
    moment_matrix: np.ndarray
    reference_area_m2: float
    reference_length_m: float

    def __post_init__(self) -> None:
        for name in ("force_matrix", "moment_matrix"):
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != (3, 3) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be a finite (3, 3) matrix, got shape {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "reference_area_m2", _positive(self.reference_area_m2, "reference_area_m2"))
        object.__setattr__(self, "reference_length_m", _positive(self.reference_length_m,
                                                                 "reference_length_m"))

    def evaluate(self, directions) -> np.ndarray:
        """Coefficients (n, 6) at body-axis flight directions (n, 3) (any length > 0)."""
        d = np.atleast_2d(np.asarray(directions, dtype=float))
        if d.ndim != 2 or d.shape[1] != 3:
            raise ValueError(f"directions must have shape (n, 3), got {d.shape}")
        u = d / np.linalg.norm(d, axis=1, keepdims=True)
        return np.concatenate([u @ self.force_matrix.T, u @ self.moment_matrix.T], axis=1)


@dataclass(frozen=True)
class NoAero:
    """No aerodynamic loads (torque-free rotation, ballistic flight in vacuum)."""


# ----------------------------------------------------------------------------- configuration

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
        if self.atmosphere == "constant":
            return ConstantAtmosphere(self.temperature_k, self.pressure_pa, self.gas_constant_j_kg_k,
                                      self.gamma)
        return StandardAtmosphere(self.gamma)

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        env = np.zeros(K.ENV_SIZE)
        env[K.ENV_START_ALT] = self.start_altitude_m
        env[K.ENV_GRAVITY] = 1.0 if self.gravity else 0.0
        env[K.ENV_WX:K.ENV_WZ + 1] = self.wind_m_s
        params, layers = atmosphere_arrays(self.atmosphere_model())
        return env, params, layers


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
    dt_s : float, s, RK4 step (the report's study: 1e-5 s)
    rtol : float or dict, relative tolerance of the adaptive method; a dict gives one value per
        state group (keys of ``STATE_GROUPS``: position_m, velocity_m_s, quaternion, omega_rad_s)
    atol : float or dict, absolute tolerance in each group's SI unit (m, m/s, 1, rad/s)
    dt_max_s : float, s, largest adaptive step
    dt_first_s : float or None, s, first adaptive step (None: chosen automatically)
    max_steps : int, safety limit on the number of steps (stop reason "max_steps")
    control : StepControl
    """

    method: str = "rk4"
    dt_s: float = 1e-5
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
        object.__setattr__(self, "dt_s", _positive(self.dt_s, "integrator dt_s"))
        object.__setattr__(self, "dt_max_s", _positive(self.dt_max_s, "integrator dt_max_s"))
        if self.dt_first_s is not None:
            object.__setattr__(self, "dt_first_s", _positive(self.dt_first_s, "integrator dt_first_s"))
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
                    vec[sl] = _positive(value[g], f"integrator {name}[{g}]")
            else:
                vec[:] = _positive(value, f"integrator {name}")
            out.append(vec)
        return out[0], out[1]

    def kernel_array(self) -> np.ndarray:
        c = self.control
        v = np.zeros(K.INT_SIZE)
        v[K.INT_METHOD] = K.METHOD_RK4 if self.method == "rk4" else K.METHOD_DOPRI5
        v[K.INT_DT] = self.dt_s
        v[K.INT_DT_MAX] = self.dt_max_s
        v[K.INT_DT_FIRST] = self.dt_first_s or 0.0
        v[K.INT_SAFETY] = c.safety
        v[K.INT_MIN_FACTOR] = c.min_factor
        v[K.INT_MAX_FACTOR] = c.max_factor
        v[K.INT_MIN_STEP] = c.min_step_s
        v[K.INT_THETA_TOL] = c.event_theta_tol
        v[K.INT_ROOT_ITER] = c.event_max_iterations
        v[K.INT_PI_BETA] = c.pi_beta
        return v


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
            object.__setattr__(self, name, _positive(v, f"stop {name}"))
        if not isinstance(self.ground, (bool, np.bool_)):
            raise ValueError(f"stop ground must be true or false, got {self.ground!r}")
        if not self.any():
            raise ValueError("no stop condition: give at least one of horizontal_speed_m_s, speed_m_s, "
                             "distance_m, ground, time_s")

    def any(self) -> bool:
        return bool(self.ground) or any(getattr(self, n) is not None for n in
                                        ("horizontal_speed_m_s", "speed_m_s", "distance_m", "time_s"))

    def kernel_array(self, max_steps: int) -> np.ndarray:
        v = np.full(K.STOPV_SIZE, np.nan)
        for idx, name in ((K.STOPV_HSPEED, "horizontal_speed_m_s"), (K.STOPV_SPEED, "speed_m_s"),
                          (K.STOPV_DISTANCE, "distance_m"), (K.STOPV_TIME, "time_s")):
            val = getattr(self, name)
            if val is not None:
                v[idx] = val
        v[K.STOPV_GROUND] = 1.0 if self.ground else 0.0
        v[K.STOPV_MAX_STEPS] = float(max_steps)
        return v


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
    """

    stops: StopConditions | None = None
    environment: EnvironmentConfig = field(default_factory=EnvironmentConfig)
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    rate_damping: bool = False
    drift_stations_m: tuple = ()
    history_every: int = 0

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
        if not (isinstance(self.history_every, (int, np.integer)) and self.history_every >= 0):
            raise ValueError(f"history_every must be a non-negative integer, got {self.history_every!r}")
        if not isinstance(self.rate_damping, (bool, np.bool_)):
            raise ValueError(f"rate_damping must be true or false, got {self.rate_damping!r}")


# ----------------------------------------------------------------------------- running

_DUMMY_COEF = np.zeros((1, 4, 3, 6))
_DUMMY_MACH = np.ones(1)


def _aero_arrays(aero, rate_damping: bool) -> tuple:
    """(kind, cd, coef, mach_grid, a0, da, b0, db, use_damping, area_m2, length_m)."""
    if isinstance(aero, NoAero) or aero is None:
        return (K.AERO_NONE, 0.0, _DUMMY_COEF, _DUMMY_MACH, -np.pi, np.pi / 2, -np.pi / 2, np.pi / 2,
                False, 1.0, 1.0)
    if isinstance(aero, ConstantDrag):
        return (K.AERO_CONSTANT, aero.cd, _DUMMY_COEF, _DUMMY_MACH, -np.pi, np.pi / 2, -np.pi / 2,
                np.pi / 2, False, aero.reference_area_m2, 1.0)
    if isinstance(aero, LinearCoefficients):
        if rate_damping:
            raise ValueError("rate_damping needs a CoefficientTable with damping derivatives; "
                             "LinearCoefficients has none")
        coef = np.zeros((1, 1, 3, 6))
        coef[0, 0, :, :3] = aero.force_matrix
        coef[0, 0, :, 3:] = aero.moment_matrix
        return (K.AERO_LINEAR, 0.0, coef, _DUMMY_MACH, -np.pi, np.pi / 2, -np.pi / 2, np.pi / 2,
                False, aero.reference_area_m2, aero.reference_length_m)
    if isinstance(aero, CoefficientTable):
        if rate_damping and aero.damping is None:
            raise ValueError("rate_damping is on but the coefficient table has no damping derivatives "
                             "(build it with rate derivatives or turn rate_damping off)")
        if rate_damping:
            coef, mg, a0, da, b0, db = aero.kernel_arrays()
        else:
            _, mg, a0, da, b0, db = aero.kernel_arrays()
            coef = np.ascontiguousarray(aero.coefficients)
        return (K.AERO_TABLE, 0.0, coef, mg, a0, da, b0, db, bool(rate_damping),
                aero.reference_area_m2, aero.reference_length_m)
    raise ValueError(f"unknown aerodynamic model {type(aero).__name__}; expected a CoefficientTable, "
                     "ConstantDrag, LinearCoefficients or NoAero")


def _prepare(body: Body, aero, config: FlightConfig, n: int, scale):
    if not isinstance(body, Body):
        raise ValueError(f"body must be a fragmodel.flight.Body, got {type(body).__name__}")
    if not isinstance(config, FlightConfig):
        raise ValueError(f"config must be a FlightConfig, got {type(config).__name__}")
    a = _aero_arrays(aero, config.rate_damping)
    if scale is None:
        s = np.ones(n)
    else:
        s = np.asarray(scale, dtype=float).reshape(-1)
        if s.shape != (n,):
            raise ValueError(f"scale must have shape (n,) = ({n},), got {np.shape(scale)}")
        bad = ~(np.isfinite(s) & (s > 0))
        if np.any(bad):
            raise ValueError(f"scale[{int(np.argmax(bad))}] must be a positive finite length factor")
    mass = body.mass_kg * s ** 3
    inertia = body.inertia_kg_m2[None, :, :] * (s ** 5)[:, None, None]
    inv_inertia = body.inverse_inertia[None, :, :] * (s ** -5)[:, None, None]
    area = a[9] * s ** 2
    length = a[10] * s
    env, atm_p, atm_l = config.environment.kernel_arrays()
    rtol, atol = config.integrator.tolerance_vectors()
    common = dict(
        aero_kind=a[0], cd=a[1], coef=a[2], mach_grid=a[3], alpha0=a[4], dalpha=a[5], beta0=a[6],
        dbeta=a[7], use_damping=a[8], env=env, atm_params=atm_p, atm_layers=atm_l,
        stops=config.stops.kernel_array(config.integrator.max_steps),
        stations=np.asarray(config.drift_stations_m, dtype=float).reshape(-1),
        integ=config.integrator.kernel_array(), rtol=rtol, atol=atol,
        hist_every=int(config.history_every),
    )
    per_member = dict(mass=mass, inertia=np.ascontiguousarray(inertia),
                      inv_inertia=np.ascontiguousarray(inv_inertia), area=area, length=length)
    return common, per_member


def _run_chunk(y0: np.ndarray, per_member: dict, common: dict) -> dict:
    """Integrate one chunk of members in this process or thread (also the process-pool work
    unit), with the kernel named by ``common["kernel"]`` (default the scalar one)."""
    if common.get("kernel") == "lanes":
        return _run_chunk_lanes(y0, per_member, common)
    n = y0.shape[0]
    y = np.ascontiguousarray(y0, dtype=float).copy()
    t = np.zeros(n)
    f = np.zeros((n, STATE_SIZE))
    hcur = np.zeros(n)
    err_old = np.full(n, 1e-4)
    steps = np.zeros(n, dtype=np.int64)
    rejected = np.zeros(n, dtype=np.int64)
    status = np.zeros(n, dtype=np.int64)
    fresh = np.ones(n, dtype=np.int64)
    next_station = np.zeros(n, dtype=np.int64)
    clamps = np.zeros(n, dtype=np.int64)
    stations = common["stations"]
    st_out = np.full((n, stations.size, 4), np.nan)
    every = common["hist_every"]
    cap = _HISTORY_CHUNK_ROWS if every > 0 else 1
    hist = np.zeros((n, cap, 1 + STATE_SIZE))
    hist_count = np.zeros(n, dtype=np.int64)
    pieces: list[list[np.ndarray]] = [[] for _ in range(n)]
    while True:
        K.run_batch(y, t, f, hcur, err_old, steps, rejected, status, fresh, next_station, clamps,
                    per_member["mass"], per_member["inertia"], per_member["inv_inertia"],
                    per_member["area"], per_member["length"],
                    common["aero_kind"], common["cd"], common["coef"], common["mach_grid"],
                    common["alpha0"], common["dalpha"], common["beta0"], common["dbeta"],
                    common["use_damping"], common["env"], common["atm_params"], common["atm_layers"],
                    common["stops"], stations, st_out, common["integ"], common["rtol"], common["atol"],
                    hist, hist_count, every)
        if every > 0:
            for i in range(n):
                if hist_count[i]:
                    pieces[i].append(hist[i, :hist_count[i]].copy())
            hist_count[:] = 0
        if not np.any(status == 0):
            break
    return dict(y=y, t=t, steps=steps, rejected=rejected, status=status, clamps=clamps, st_out=st_out,
                histories=[np.concatenate(p) for p in pieces] if every > 0 else None)


def _run_chunk_lanes(y0: np.ndarray, per_member: dict, common: dict) -> dict:
    """One chunk with the lane kernel (:mod:`fragmodel.flight.lanes`; RK4)."""
    n = y0.shape[0]
    y = np.ascontiguousarray(y0, dtype=float).copy()
    t = np.zeros(n)
    f = np.zeros((n, STATE_SIZE))
    steps = np.zeros(n, dtype=np.int64)
    status = np.zeros(n, dtype=np.int64)
    next_station = np.zeros(n, dtype=np.int64)
    clamps = np.zeros(n, dtype=np.int64)
    stations = common["stations"]
    st_out = np.full((n, stations.size, 4), np.nan)
    every = int(common["hist_every"])
    _, nrows, buf = _lanes.run_lanes(y, t, f, steps, status, next_station, clamps,
                     per_member["mass"], per_member["inertia"], per_member["inv_inertia"],
                     per_member["area"], per_member["length"],
                     common["aero_kind"], common["cd"], common["coef"], common["coefp"], common["mach_grid"],
                     common["alpha0"], common["dalpha"], common["beta0"], common["dbeta"],
                     common["use_damping"], common["env"], common["atm_params"], common["atm_layers"],
                     common["stops"], stations, st_out, common["integ"], int(common["lanes"]), every)
    histories = None
    if every > 0:
        rows = buf[:nrows]
        member = rows[:, 0].astype(np.int64)
        order = np.argsort(member, kind="stable")  # a member's rows are in time order
        cuts = np.searchsorted(member[order], np.arange(n + 1))
        histories = [np.ascontiguousarray(rows[order[cuts[i]:cuts[i + 1]], 1:]) for i in range(n)]
    return dict(y=y, t=t, steps=steps, rejected=np.zeros(n, dtype=np.int64), status=status, clamps=clamps,
                st_out=st_out, histories=histories)


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _pool_context():
    """'fork' when this process runs a single thread (fast: the compiled kernels are inherited,
    and no ``if __name__ == "__main__"`` guard is needed in user scripts); 'spawn' otherwise,
    since forking a multi-threaded process can deadlock (the workers then load the kernels from
    numba's on-disk cache instead of compiling)."""
    if threading.active_count() == 1 and "fork" in multiprocessing.get_all_start_methods():
        return get_context("fork")
    return get_context("spawn")


_POOL_LOCK = threading.Lock()
_POOL: dict = {}  # {"pool": ProcessPoolExecutor, "workers": int, "pid": int, "method": str}


def _shared_pool(workers: int) -> ProcessPoolExecutor:
    """One process pool per process, reused by every :func:`fly_batch` call with the same
    number of workers (a study or a service process flies many batches; starting a pool costs
    0.03 s with fork and 3-4 s with spawn, see docs/benchmarks.md). A pool inherited through a
    fork (another pid) or broken by a dead worker is replaced; it is shut down at exit."""
    with _POOL_LOCK:
        cur = _POOL.get("pool")
        if cur is not None and _POOL["workers"] == workers and _POOL["pid"] == os.getpid() \
                and not getattr(cur, "_broken", False):
            return cur
        if cur is not None and _POOL["pid"] == os.getpid():
            cur.shutdown(wait=False, cancel_futures=True)
        ctx = _pool_context()
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
        _POOL.update(pool=pool, workers=workers, pid=os.getpid(), method=ctx.get_start_method())
        return pool


def pool_start_method(workers: int) -> str:
    """How a parallel :func:`fly_batch` with ``workers`` processes would get its pool now:
    ``"running"`` (the shared pool exists: no start cost), ``"fork"`` (~0.03 s) or ``"spawn"``
    (fresh interpreters importing numpy/numba: 3-4 s). With ``parallel=None``, :func:`fly_batch`
    does not spawn: where this says "spawn" it runs the batch on threads (no start cost)."""
    with _POOL_LOCK:
        cur = _POOL.get("pool")
        if cur is not None and _POOL["workers"] == workers and _POOL["pid"] == os.getpid() \
                and not getattr(cur, "_broken", False):
            return "running"
    return _pool_context().get_start_method()


_THREADS: dict = {}  # {"pool": ThreadPoolExecutor, "workers": int, "pid": int}


def _shared_threads(workers: int) -> ThreadPoolExecutor:
    """One thread pool per process for parallel lane batches (the kernels release the GIL, so
    the threads share the table and the inputs; no start cost worth measuring)."""
    with _POOL_LOCK:
        cur = _THREADS.get("pool")
        if cur is not None and _THREADS["workers"] == workers and _THREADS["pid"] == os.getpid():
            return cur
        if cur is not None and _THREADS["pid"] == os.getpid():
            cur.shutdown(wait=False)
        pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="fly-batch")
        _THREADS.update(pool=pool, workers=workers, pid=os.getpid())
        return pool


def shutdown_pool() -> None:
    """Shut down the shared process pool and thread pool of :func:`fly_batch` (if any); the
    next parallel call starts a new one."""
    with _POOL_LOCK:
        cur = _POOL.pop("pool", None)
        if cur is not None and _POOL.get("pid") == os.getpid():
            cur.shutdown(wait=True, cancel_futures=True)
        _POOL.clear()
        cur = _THREADS.pop("pool", None)
        if cur is not None and _THREADS.get("pid") == os.getpid():
            cur.shutdown(wait=True)
        _THREADS.clear()


atexit.register(shutdown_pool)


def progress_bar(total: int, progress):
    if hasattr(progress, "update"):  # a bar owned by the caller (e.g. one bar over several calls)
        return progress
    show = progress if progress is not None else sys.stderr.isatty()
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="traj", desc="trajectories", file=sys.stderr)


def fly_batch(body: Body, aero, initial_states, config: FlightConfig, scale=None, workers: int | None = None,
              progress=None, kernel: str | None = None, lanes: int | None = None,
              parallel: str | None = None) -> BatchResult:
    """Integrate many trajectories (same body shape, aerodynamics and configuration).

    Parameters
    ----------
    body : Body
    aero : CoefficientTable, ConstantDrag or NoAero
    initial_states : (n, 13) float, rows ``[position_m (3), velocity_m_s (3), quaternion (4),
        omega_body_rad_s (3)]`` (quaternions normalised here)
    config : FlightConfig
    scale : (n,) float or None
        Per-member length factors s (report section 5.4): mass s^3, inertia s^5, reference area
        s^2, reference length s; coefficients unchanged.
    workers : int or None
        Cores: None = all local cores (in-process for fewer than 32 members), 1 = in this
        process. A member's result does not depend on the chunking, the kernel's lanes or the
        workers (each member is integrated on its own with the same arithmetic).
    progress : bool, None or a tqdm-like bar
        True/False: a tqdm bar on stderr or none (None: only when stderr is a terminal); an object
        with ``update(k)`` is advanced by the members flown and left open for its owner.
    kernel : None, "lanes" or "scalar"
        None: the batched-lane kernel (:mod:`fragmodel.flight.lanes`, several members advanced
        together, the same results bit for bit) when the configuration allows it, else the
        scalar kernel (the adaptive integrator: ``BatchResult.kernel_note`` says why). "lanes"
        insists (ValueError naming the reason when impossible); "scalar" is the
        one-member-at-a-time kernel of :mod:`fragmodel.flight.kernels`. With None the
        environment variable ``FRAGMODEL_FLIGHT_KERNEL`` (lanes / scalar), when set, chooses: a
        way to compare whole studies (``fragmodel study``) kernel against kernel.
    lanes : int or None
        Members per lane group of the lane kernel (None: ``lanes.DEFAULT_LANES``).
    parallel : None, "threads" or "processes"
        How ``workers > 1`` run: threads of this process (both kernels release the GIL; one
        table and one copy of the inputs) or the shared process pool (started once per process
        and reused, :func:`shutdown_pool` ends it). None: the process pool when it is running or
        can fork (as fast as threads, measured in docs/benchmarks.md issue 13), threads when it
        would have to be spawned (a multi-threaded caller: 3-4 s to start a spawned pool) or
        cannot be started (a daemonic process).

    Returns
    -------
    BatchResult
    """
    y0 = pack_states(initial_states)
    n = y0.shape[0]
    common, per_member = _prepare(body, aero, config, n, scale)
    if kernel is None:
        env_kernel = os.environ.get("FRAGMODEL_FLIGHT_KERNEL") or None
        if env_kernel not in (None,) + KERNELS:
            raise ValueError(f"FRAGMODEL_FLIGHT_KERNEL must be one of {list(KERNELS)} or unset, "
                             f"got {env_kernel!r}")
        kernel = "scalar" if env_kernel == "scalar" else None  # "lanes" there: lanes where possible
    if kernel not in (None, "auto") + KERNELS:
        raise ValueError(f"kernel must be one of {list(KERNELS)} or None, got {kernel!r}")
    if parallel not in (None,) + PARALLEL:
        raise ValueError(f"parallel must be one of {list(PARALLEL)} or None, got {parallel!r}")
    if lanes is None:
        lanes = _lanes.DEFAULT_LANES
    if not (isinstance(lanes, (int, np.integer)) and 1 <= lanes <= 4096):
        raise ValueError(f"lanes must be an integer in [1, 4096], got {lanes!r}")
    note = None
    if kernel != "scalar":
        note = _lanes.lane_support(config, (common["aero_kind"], common["cd"], common["coef"],
                                            common["mach_grid"], common["alpha0"], common["dalpha"]))
        if note is not None and kernel == "lanes":
            raise ValueError(f"kernel='lanes' is not possible for this batch: {note}")
    used = "lanes" if (kernel != "scalar" and note is None) else "scalar"
    if used == "lanes":
        common["kernel"] = "lanes"
        common["lanes"] = int(lanes)
        common["coefp"] = _lanes.pad_table(common["coef"])
    daemon = multiprocessing.current_process().daemon
    if workers is None:
        # A daemonic process (e.g. a Celery prefork child) may not start children: stay in-process.
        workers = _available_cores() if (n >= _MIN_MEMBERS_FOR_PROCESSES and not daemon) else 1
    if not (isinstance(workers, (int, np.integer)) and workers >= 1):
        raise ValueError(f"workers must be a positive integer or None, got {workers!r}")
    if parallel is None:
        # a daemonic process (e.g. a Celery prefork child) may not start children: threads
        forkable = not daemon and pool_start_method(int(min(workers, max(1, n)))) in ("running", "fork")
        parallel = "processes" if forkable else "threads"
    if workers > 1 and daemon and parallel == "processes":
        raise ValueError("workers > 1 with processes is not possible inside a daemonic process (e.g. a "
                         "Celery worker child); use workers=1 or parallel='threads'")
    workers = int(min(workers, max(1, n)))
    if used == "lanes":
        per_call = _LANE_CHUNK_MEMBERS if workers == 1 else max(
            4 * int(lanes), min(_LANE_CHUNK_MEMBERS, math.ceil(n / (2 * workers))))
    else:
        per_call = _CHUNK_MEMBERS if workers == 1 else max(
            1, min(_CHUNK_MEMBERS, math.ceil(n / (4 * workers))))
    bounds = [(a, min(n, a + per_call)) for a in range(0, n, per_call)]

    def members(a, b):
        return {k: v[a:b] for k, v in per_member.items()}

    bar = progress_bar(n, progress)
    results = [None] * len(bounds)
    try:
        if workers == 1:
            for j, (a, b) in enumerate(bounds):
                results[j] = _run_chunk(y0[a:b], members(a, b), common)
                if bar is not None:
                    bar.update(b - a)
        elif parallel == "threads":
            from concurrent.futures import as_completed

            pool = _shared_threads(workers)
            futures = {pool.submit(_run_chunk, y0[a:b], members(a, b), common): j
                       for j, (a, b) in enumerate(bounds)}
            for fut in as_completed(futures):
                j = futures[fut]
                results[j] = fut.result()
                if bar is not None:
                    a, b = bounds[j]
                    bar.update(b - a)
        else:
            from concurrent.futures import as_completed
            from concurrent.futures.process import BrokenProcessPool

            for attempt in range(2):
                pool = _shared_pool(workers)
                try:
                    futures = {pool.submit(_run_chunk, y0[a:b], members(a, b), common): j
                               for j, (a, b) in enumerate(bounds) if results[j] is None}
                    for fut in as_completed(futures):
                        j = futures[fut]
                        results[j] = fut.result()
                        if bar is not None:
                            a, b = bounds[j]
                            bar.update(b - a)
                    break
                except BrokenProcessPool:
                    # a worker died (e.g. killed): replace the pool once and fly what is missing
                    if attempt == 1:
                        raise
    finally:
        if bar is not None and bar is not progress:
            bar.close()

    def cat(key):
        return np.concatenate([r[key] for r in results])

    y = cat("y")
    st = cat("st_out")
    clamps = cat("clamps")
    if np.any(clamps):
        warnings.warn(f"{int(np.count_nonzero(clamps))} of {n} trajectories evaluated the coefficient "
                      "table outside its Mach range (end values used)", MachClampWarning, stacklevel=2)
    histories = None
    if config.history_every > 0:
        histories = [h for r in results for h in r["histories"]]
    return BatchResult(
        stop_code=cat("status"), time_s=cat("t"), position_m=y[:, POSITION].copy(),
        velocity_m_s=y[:, VELOCITY].copy(), quaternion=y[:, QUATERNION].copy(),
        omega_body_rad_s=y[:, OMEGA].copy(), steps=cat("steps"), rejected_steps=cat("rejected"),
        mach_clamped_evaluations=clamps, stations_m=common["stations"].copy(),
        station_drift_m=st[:, :, K.ST_DRIFT], station_speed_m_s=st[:, :, K.ST_SPEED],
        station_angular_speed_rad_s=st[:, :, K.ST_OMEGA], station_time_s=st[:, :, K.ST_TIME],
        histories=histories, kernel=used, kernel_note=note,
        parallel="none" if workers == 1 else parallel,
    )


def fly(body: Body, aero, initial: InitialState, config: FlightConfig) -> FlightResult:
    """Integrate one trajectory in this process; see :func:`fly_batch`."""
    if not isinstance(initial, InitialState):
        raise ValueError(f"initial must be an InitialState, got {type(initial).__name__}")
    res = fly_batch(body, aero, initial.to_array()[None, :], config, workers=1, progress=False)
    return res.member(0)
