"""Kernel inputs: checked Python objects (a :class:`~fragmodel.flight.body.Body`, an aerodynamic
model, a :class:`~fragmodel.flight.config.FlightConfig`) to the named, grouped SI arrays of
:mod:`fragmodel.flight.kernels` (``Members``, ``Aero``, ``Environment``, ``Integration``,
``MemberState``), and the chunk runners that call the compiled kernels with them and return
plain per-member arrays.

This is the only module that builds kernel arrays and the only one that calls the kernels'
drivers (:func:`fragmodel.flight.kernels.run_batch`, :func:`fragmodel.flight.lanes.run_lanes`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from fragmodel.aero.analytic import ConstantDrag, LinearCoefficients, NoAero
from fragmodel.aero.table import CoefficientTable
from fragmodel.atmosphere import atmosphere_arrays
from fragmodel.flight import kernels as K
from fragmodel.flight import lanes as _lanes
from fragmodel.flight.body import Body
from fragmodel.flight.config import EnvironmentConfig, FlightConfig, IntegratorConfig, StopConditions
from fragmodel.flight.state import STATE_SIZE

__all__ = ["AeroModelArrays", "KernelInputs", "ChunkPlan", "aero_arrays", "environment_arrays",
           "integrator_array", "stop_array", "integration_arrays", "prepare", "member_rows", "member_slice",
           "run_chunk"]

HISTORY_CHUNK_ROWS = 2048  # history rows per member and scalar-kernel call (the call then resumes)

_DUMMY_COEF = np.zeros((1, 4, 3, 6))
_DUMMY_MACH = np.ones(1)


class AeroModelArrays(NamedTuple):
    """An aerodynamic model's kernel arrays and its reference area and length (before a
    member's length factor)."""

    aero: K.Aero
    reference_area_m2: float
    reference_length_m: float


class KernelInputs(NamedTuple):
    """Everything a batch of n members hands to the kernels, grouped."""

    members: K.Members
    aero: K.Aero
    environment: K.Environment
    integration: K.Integration


class ChunkPlan(NamedTuple):
    """What every chunk of a batch shares (the process-pool work unit carries it): the grouped
    inputs but the members, and the kernel choice (``kernel`` "scalar" or "lanes"; for lanes
    the lane count and the padded table, :func:`fragmodel.flight.lanes.pad_table`)."""

    aero: K.Aero
    environment: K.Environment
    integration: K.Integration
    kernel: str = "scalar"
    lanes: int = 0
    coefp: np.ndarray | None = None


def aero_arrays(aero, rate_damping: bool) -> AeroModelArrays:
    """The kernel arrays of a :class:`CoefficientTable`, :class:`ConstantDrag`,
    :class:`LinearCoefficients` or :class:`NoAero` (None: no aerodynamics)."""
    if isinstance(aero, NoAero) or aero is None:
        return AeroModelArrays(K.Aero(K.AERO_NONE, 0.0, _DUMMY_COEF, _DUMMY_MACH, -np.pi, np.pi / 2,
                                      -np.pi / 2, np.pi / 2, False), 1.0, 1.0)
    if isinstance(aero, ConstantDrag):
        return AeroModelArrays(K.Aero(K.AERO_CONSTANT, aero.cd, _DUMMY_COEF, _DUMMY_MACH, -np.pi, np.pi / 2,
                                      -np.pi / 2, np.pi / 2, False), aero.reference_area_m2, 1.0)
    if isinstance(aero, LinearCoefficients):
        if rate_damping:
            raise ValueError("rate_damping needs a CoefficientTable with damping derivatives; "
                             "LinearCoefficients has none")
        coef = np.zeros((1, 1, 3, 6))
        coef[0, 0, :, :3] = aero.force_matrix
        coef[0, 0, :, 3:] = aero.moment_matrix
        return AeroModelArrays(K.Aero(K.AERO_LINEAR, 0.0, coef, _DUMMY_MACH, -np.pi, np.pi / 2, -np.pi / 2,
                                      np.pi / 2, False), aero.reference_area_m2, aero.reference_length_m)
    if isinstance(aero, CoefficientTable):
        if rate_damping and aero.damping is None:
            raise ValueError("rate_damping is on but the coefficient table has no damping derivatives "
                             "(build it with rate derivatives or turn rate_damping off)")
        if rate_damping:
            coef, mg, a0, da, b0, db = aero.kernel_arrays()
        else:
            _, mg, a0, da, b0, db = aero.kernel_arrays()
            coef = np.ascontiguousarray(aero.coefficients)
        return AeroModelArrays(K.Aero(K.AERO_TABLE, 0.0, coef, mg, a0, da, b0, db, bool(rate_damping)),
                               aero.reference_area_m2, aero.reference_length_m)
    raise ValueError(f"unknown aerodynamic model {type(aero).__name__}; expected a CoefficientTable, "
                     "ConstantDrag, LinearCoefficients or NoAero")


def environment_arrays(environment: EnvironmentConfig) -> K.Environment:
    """Start altitude, gravity switch and wind (``K.ENV_*``) and the atmosphere's arrays."""
    env = np.zeros(K.ENV_SIZE)
    env[K.ENV_START_ALT] = environment.start_altitude_m
    env[K.ENV_GRAVITY] = 1.0 if environment.gravity else 0.0
    env[K.ENV_WX:K.ENV_WZ + 1] = environment.wind_m_s
    params, layers = atmosphere_arrays(environment.atmosphere_model())
    return K.Environment(env, params, layers)


def integrator_array(integrator: IntegratorConfig) -> np.ndarray:
    """The integrator's constants (``K.INT_*``)."""
    c = integrator.control
    v = np.zeros(K.INT_SIZE)
    v[K.INT_METHOD] = K.METHOD_RK4 if integrator.method == "rk4" else K.METHOD_DOPRI5
    v[K.INT_DT] = integrator.dt_s
    v[K.INT_DT_MAX] = integrator.dt_max_s
    v[K.INT_DT_FIRST] = integrator.dt_first_s or 0.0
    v[K.INT_SAFETY] = c.safety
    v[K.INT_MIN_FACTOR] = c.min_factor
    v[K.INT_MAX_FACTOR] = c.max_factor
    v[K.INT_MIN_STEP] = c.min_step_s
    v[K.INT_THETA_TOL] = c.event_theta_tol
    v[K.INT_ROOT_ITER] = c.event_max_iterations
    v[K.INT_PI_BETA] = c.pi_beta
    v[K.INT_STEP_MODE] = K.STEP_SCALED if integrator.step == "scaled" else K.STEP_FIXED
    v[K.INT_LEN_PER_STEP] = integrator.lengths_per_step
    v[K.INT_RAD_PER_STEP] = integrator.rad_per_step
    return v


def stop_array(stops: StopConditions, max_steps: int) -> np.ndarray:
    """The stop values (``K.STOPV_*``; NaN = condition off)."""
    v = np.full(K.STOPV_SIZE, np.nan)
    for idx, name in ((K.STOPV_HSPEED, "horizontal_speed_m_s"), (K.STOPV_SPEED, "speed_m_s"),
                      (K.STOPV_DISTANCE, "distance_m"), (K.STOPV_TIME, "time_s")):
        val = getattr(stops, name)
        if val is not None:
            v[idx] = val
    v[K.STOPV_GROUND] = 1.0 if stops.ground else 0.0
    v[K.STOPV_MAX_STEPS] = float(max_steps)
    return v


def integration_arrays(config: FlightConfig) -> K.Integration:
    """Integrator, tolerances, stops, drift stations and history stride of a configuration."""
    assert config.stops is not None, "FlightConfig refuses a configuration without stops"
    rtol, atol = config.integrator.tolerance_vectors()
    return K.Integration(
        integ=integrator_array(config.integrator), rtol=rtol, atol=atol,
        stops=stop_array(config.stops, config.integrator.max_steps),
        stations=np.asarray(config.drift_stations_m, dtype=float).reshape(-1),
        hist_every=int(config.history_every),
        ranges=np.asarray(config.range_stations_m, dtype=float).reshape(-1),
    )


def prepare(body: Body, aero, config: FlightConfig, n: int, scale) -> KernelInputs:
    """Check the inputs of a batch of ``n`` members and build its kernel inputs; ``scale`` (n,)
    length factors (None: all 1) give each member mass s^3, inertia s^5, area s^2, length s."""
    if not isinstance(body, Body):
        raise ValueError(f"body must be a fragmodel.flight.Body, got {type(body).__name__}")
    if not isinstance(config, FlightConfig):
        raise ValueError(f"config must be a FlightConfig, got {type(config).__name__}")
    model = aero_arrays(aero, config.rate_damping)
    if scale is None:
        s = np.ones(n)
    else:
        s = np.asarray(scale, dtype=float).reshape(-1)
        if s.shape != (n,):
            raise ValueError(f"scale must have shape (n,) = ({n},), got {np.shape(scale)}")
        bad = ~(np.isfinite(s) & (s > 0))
        if np.any(bad):
            raise ValueError(f"scale[{int(np.argmax(bad))}] must be a positive finite length factor")
    inertia = body.inertia_kg_m2[None, :, :] * (s ** 5)[:, None, None]
    inv_inertia = body.inverse_inertia[None, :, :] * (s ** -5)[:, None, None]
    members = K.Members(mass=body.mass_kg * s ** 3, inertia=np.ascontiguousarray(inertia),
                        inv_inertia=np.ascontiguousarray(inv_inertia), area=model.reference_area_m2 * s ** 2,
                        length=model.reference_length_m * s)
    return KernelInputs(members, model.aero, environment_arrays(config.environment),
                        integration_arrays(config))


def member_rows(members: K.Members, rows) -> K.Members:
    """The members at ``rows``: a slice (views) or an integer index array (C-contiguous copies)."""
    return K.Members(*(v[rows] for v in members))


def member_slice(members: K.Members, a: int, b: int) -> K.Members:
    """Members ``a`` to ``b - 1`` (views)."""
    return member_rows(members, slice(a, b))


def member_state(y0: np.ndarray, n_stations: int, history_rows: int, n_ranges: int = 0) -> K.MemberState:
    """Fresh per-member work and output arrays for initial states ``y0`` (n, 13) (copied), with
    ``n_stations`` drift stations and ``n_ranges`` range spheres."""
    n = y0.shape[0]
    return K.MemberState(
        y=np.ascontiguousarray(y0, dtype=float).copy(), t=np.zeros(n), f=np.zeros((n, STATE_SIZE)),
        hcur=np.zeros(n), err_old=np.full(n, 1e-4), steps=np.zeros(n, dtype=np.int64),
        rejected=np.zeros(n, dtype=np.int64), status=np.zeros(n, dtype=np.int64),
        fresh=np.ones(n, dtype=np.int64), next_station=np.zeros(n, dtype=np.int64),
        clamps=np.zeros(n, dtype=np.int64), st_out=np.full((n, n_stations, 4), np.nan),
        hist=np.zeros((n, history_rows, 1 + STATE_SIZE)), hist_count=np.zeros(n, dtype=np.int64),
        next_range=np.zeros(n, dtype=np.int64), rs_out=np.full((n, n_ranges, K.RS_SIZE), np.nan),
    )


def run_chunk(y0: np.ndarray, members: K.Members, plan: ChunkPlan) -> dict:
    """Integrate one chunk of members in this process or thread (also the process-pool work
    unit) with the kernel named by ``plan.kernel``. Returns per-member arrays ``y, t, steps,
    rejected, status, clamps, st_out`` and ``histories`` (list of (m_i, 14) or None)."""
    if plan.kernel == "lanes":
        return _run_chunk_lanes(y0, members, plan)
    n = y0.shape[0]
    every = plan.integration.hist_every
    state = member_state(y0, plan.integration.stations.size, HISTORY_CHUNK_ROWS if every > 0 else 1,
                         plan.integration.ranges.size)
    pieces: list[list[np.ndarray]] = [[] for _ in range(n)]
    while True:
        K.run_batch(state, members, plan.aero, plan.environment, plan.integration)
        if every > 0:
            for i in range(n):
                if state.hist_count[i]:
                    pieces[i].append(state.hist[i, :state.hist_count[i]].copy())
            state.hist_count[:] = 0
        if not np.any(state.status == 0):
            break
    return dict(y=state.y, t=state.t, steps=state.steps, rejected=state.rejected, status=state.status,
                clamps=state.clamps, st_out=state.st_out, rs_out=state.rs_out,
                histories=[np.concatenate(p) for p in pieces] if every > 0 else None)


def _run_chunk_lanes(y0: np.ndarray, members: K.Members, plan: ChunkPlan) -> dict:
    """One chunk with the lane kernel (:mod:`fragmodel.flight.lanes`; RK4)."""
    n = y0.shape[0]
    every = plan.integration.hist_every
    state = member_state(y0, plan.integration.stations.size, 1, plan.integration.ranges.size)
    _, nrows, buf = _lanes.run_lanes(state, members, plan.aero, plan.coefp, plan.environment,
                                     plan.integration, int(plan.lanes))
    histories = None
    if every > 0:
        rows = buf[:nrows]
        member = rows[:, 0].astype(np.int64)
        order = np.argsort(member, kind="stable")  # a member's rows are in time order
        cuts = np.searchsorted(member[order], np.arange(n + 1))
        histories = [np.ascontiguousarray(rows[order[cuts[i]:cuts[i + 1]], 1:]) for i in range(n)]
    return dict(y=state.y, t=state.t, steps=state.steps, rejected=np.zeros(n, dtype=np.int64),
                status=state.status, clamps=state.clamps, st_out=state.st_out, rs_out=state.rs_out,
                histories=histories)
