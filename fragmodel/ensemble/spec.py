"""Ensemble specification and per-member sampling of initial conditions.

An ensemble is a fragment, an aerodynamic model (a :class:`~fragmodel.aero.table.CoefficientTable`
or an analytic model of :mod:`fragmodel.flight`), distributions of the initial conditions, the
flight options (:class:`fragmodel.flight.FlightConfig`: environment, integrator, stops, drift
stations, history), a root seed and a member count.

Reproducibility
---------------
Member ``i`` draws every random number it needs from its own generator
``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))``. Its initial state
therefore depends only on ``(spec, i)``: not on the batch it is run in, the order, the process,
or ``n``; growing an ensemble from N to N+K members leaves the first N bit-identical.

Draw order (fixed; every member consumes the same numbers whatever the distributions):

1. attitude: 4 standard normals (:func:`fragmodel.frames.random_quaternions`: uniform on SO(3));
   discarded when the attitude is fixed;
2. spin axis: 3 standard normals (:func:`fragmodel.frames.random_unit_vectors`, body axes);
3. angular speed magnitude: one open uniform, through the distribution's inverse CDF;
4. speed: one open uniform -> ``speed0 + speed_sigma * Phi^-1(u)``;
5. direction: two open uniforms -> uniform on the spherical cap of half-angle
   ``direction_cone_deg`` about the nominal direction;
6. size scale factor: one open uniform, through its inverse CDF.

Because the order is fixed, the cases of a study that differ only in, say, the angular speed
share each member's orientation and spin axis (common random numbers), so differences between
the cases are not sampling noise between different orientation sets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from fragmodel import frames
from fragmodel.ensemble.distributions import Distribution, open_uniform

if TYPE_CHECKING:
    from fragmodel.flight import FlightConfig
    from fragmodel.geometry import Fragment

__all__ = ["EnsembleSpec", "sample_members", "member_rng", "SPEC_VERSION", "ATTITUDES"]

SPEC_VERSION = 2  # = fragmodel.schema.SCHEMA_VERSION, the version of to_dict()'s tree
ATTITUDES = ("uniform", "fixed")


def member_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of member ``index``: ``default_rng(SeedSequence(seed, spawn_key=(index,)))``."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index),)))


def _vec(x, n: int, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {x!r}") from None
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _real(v, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
        raise ValueError(f"{name} must be a number, got {v!r}")
    return float(v)


def _perp_basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing the unit vector ``d`` to a right-handed basis."""
    a = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(a, d)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return e1, e2


@dataclass(frozen=True, eq=False)
class EnsembleSpec:
    """Everything that defines an ensemble's members.

    Attributes
    ----------
    fragment : fragmodel.geometry.Fragment
        Mass properties (the 6DOF body) and characteristic length (size study).
    aero : CoefficientTable or an analytic model (ConstantDrag, NoAero)
    config : fragmodel.flight.FlightConfig
        Environment, integrator, stop conditions, drift stations, history decimation.
    n : int
        Number of members (indices 0..n-1).
    seed : int
        Root seed (>= 0).
    position_m : (3,) float, nominal initial position, inertial axes, m
    velocity_m_s : (3,) float
        Nominal initial velocity, inertial axes, m/s; its norm is the nominal speed and its
        direction the axis of the direction cone.
    attitude : "uniform" | "fixed"
        Uniform on SO(3) (the report's default) or the fixed ``quaternion``.
    quaternion : (4,) float, ``[w, x, y, z]`` body -> inertial, used when attitude is fixed
    angular_speed_deg_s : Distribution or None
        Magnitude of the initial angular velocity, deg/s, about a uniformly random axis
        (section 5.3). None keeps the fixed body-axis vector ``omega_body_rad_s``.
    omega_body_rad_s : (3,) float, rad/s, used when ``angular_speed_deg_s`` is None
    speed_sigma_m_s : float, standard deviation of a normal spread of the speed, m/s (>= 0)
    direction_cone_deg : float
        Half-angle of a uniform spread of the velocity direction about its nominal direction,
        degrees, in [0, 90].
    scale : Distribution
        Size scale factor s (dimensionless): mass s^3, inertia s^5, reference area s^2,
        reference length s (:meth:`fragmodel.geometry.MassProperties.scaled`).
    label : str
        Case name in a study ("orientation", "spin 1000 deg/s", ...); not part of the physics.

    Specs compare by identity (they hold arrays and objects); compare ``to_dict()`` for content.
    """

    fragment: Fragment
    aero: object
    config: FlightConfig
    n: int
    seed: int
    position_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity_m_s: np.ndarray = field(default_factory=lambda: np.array([2500.0, 0.0, 0.0]))
    attitude: str = "uniform"
    quaternion: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    angular_speed_deg_s: Distribution | None = None
    omega_body_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    speed_sigma_m_s: float = 0.0
    direction_cone_deg: float = 0.0
    scale: Distribution = field(default_factory=lambda: Distribution.fixed(1.0))
    label: str = "ensemble"

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, int | np.integer) or self.n < 1:
            raise ValueError(f"ensemble n must be a positive integer, got {self.n!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer) or self.seed < 0:
            raise ValueError(f"ensemble seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "n", int(self.n))
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "position_m", _vec(self.position_m, 3, "position_m"))
        v = _vec(self.velocity_m_s, 3, "velocity_m_s")
        if np.linalg.norm(v) <= 0:
            raise ValueError("the nominal initial velocity must be non-zero")
        object.__setattr__(self, "velocity_m_s", v)
        if self.attitude not in ATTITUDES:
            raise ValueError(f"attitude must be one of {ATTITUDES}, got {self.attitude!r}")
        q = _vec(self.quaternion, 4, "quaternion")
        object.__setattr__(self, "quaternion", frames.quat_normalize(q))
        object.__setattr__(self, "omega_body_rad_s", _vec(self.omega_body_rad_s, 3, "omega_body_rad_s"))
        if self.angular_speed_deg_s is not None:
            if not isinstance(self.angular_speed_deg_s, Distribution):
                object.__setattr__(self, "angular_speed_deg_s",
                                   Distribution.from_dict(self.angular_speed_deg_s, "angular_speed_deg_s"))
            if self.angular_speed_deg_s.support_min() < 0:
                raise ValueError("angular_speed_deg_s is a magnitude: its distribution must not give "
                                 "negative values")
        if not isinstance(self.scale, Distribution):
            object.__setattr__(self, "scale", Distribution.from_dict(self.scale, "scale"))
        if not (self.scale.kind == "lognormal" or self.scale.support_min() > 0):
            raise ValueError("the size scale factor must be positive (its distribution's smallest "
                             f"value is {self.scale.support_min()})")
        s = _real(self.speed_sigma_m_s, "speed_sigma_m_s")
        if not (math.isfinite(s) and s >= 0):
            raise ValueError(f"speed_sigma_m_s must be >= 0, got {self.speed_sigma_m_s!r}")
        object.__setattr__(self, "speed_sigma_m_s", s)
        c = _real(self.direction_cone_deg, "direction_cone_deg")
        if not (math.isfinite(c) and 0 <= c <= 90):
            raise ValueError(f"direction_cone_deg must be in [0, 90], got {self.direction_cone_deg!r}")
        object.__setattr__(self, "direction_cone_deg", c)

    # ------------------------------------------------------------------ derived
    @property
    def speed_m_s(self) -> float:
        """Nominal initial speed, m/s."""
        return float(np.linalg.norm(self.velocity_m_s))

    def with_(self, **changes) -> EnsembleSpec:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    # ------------------------------------------------------------------ canonical dict
    def to_dict(self) -> dict:
        """The canonical ensemble tree, version 2 (:mod:`fragmodel.schema`), without the fragment
        and the coefficient table objects.

        Every field is filled; the catalogue hashes its :func:`fragmodel.schema.canonical_json`
        together with the identities of the fragment and the table, and re-creates the spec with
        :meth:`from_dict`. Analytic aerodynamic models are included (``aero``); a table by kind
        and identity fields only.
        """
        from fragmodel.schema import ensemble_tree

        return ensemble_tree(self)

    @classmethod
    def from_dict(cls, d: dict, fragment, aero=None) -> EnsembleSpec:
        """Re-create a spec from an ensemble tree (:meth:`to_dict` output, version 2, or a
        version-1 spec stored before issue 11) plus the fragment (and table) objects.

        Parameters
        ----------
        d : dict, the ensemble tree (decoded by :func:`fragmodel.schema.decode_ensemble`)
        fragment : fragmodel.geometry.Fragment
        aero : CoefficientTable or None
            Required when ``d["aero"]["kind"] == "table"``; analytic models come from ``d``.

        Raises
        ------
        fragmodel.schema.SchemaError (a ValueError) naming the path of the refused field.
        """
        from fragmodel.schema import ensemble_spec

        return ensemble_spec(d, fragment, aero)


def _check_indices(indices, n: int | None = None) -> np.ndarray:
    idx = np.asarray(indices)
    if idx.ndim == 0:
        idx = idx[None]
    if idx.ndim != 1:
        raise ValueError(f"indices must have shape (k,), got {idx.shape}")
    if idx.size and not np.issubdtype(idx.dtype, np.integer):
        if not np.all(np.equal(np.mod(idx, 1), 0)):
            raise ValueError("member indices must be integers")
    idx = idx.astype(np.int64)
    if np.any(idx < 0):
        raise ValueError(f"member indices must be >= 0, got {int(idx.min())}")
    return idx


def sample_members(spec: EnsembleSpec, indices) -> tuple[np.ndarray, np.ndarray]:
    """Initial states and size scale factors of the given members.

    Parameters
    ----------
    spec : EnsembleSpec
    indices : (k,) int, member indices (>= 0; indices beyond ``spec.n`` are allowed, which is
        how an ensemble is extended)

    Returns
    -------
    initial_states : (k, 13) float, ``[position (3) m, velocity (3) m/s, quaternion (4), omega_body
        (3) rad/s]`` (the layout of :mod:`fragmodel.flight.state`)
    scale : (k,) float, size scale factors
    """
    idx = _check_indices(indices)
    out = np.empty((idx.size, 13))
    scale = np.empty(idx.size)
    speed0 = spec.speed_m_s
    d0 = spec.velocity_m_s / speed0
    e1, e2 = _perp_basis(d0)
    cos_h = math.cos(math.radians(spec.direction_cone_deg))
    for row, i in enumerate(idx):
        rng = member_rng(spec.seed, int(i))
        q = frames.random_quaternions(rng)                      # 1. attitude
        axis = frames.random_unit_vectors(rng)                  # 2. spin axis (body)
        u_spin = open_uniform(rng)                              # 3. angular speed
        u_speed = open_uniform(rng)                             # 4. speed
        u_c1, u_c2 = open_uniform(rng), open_uniform(rng)       # 5. direction
        u_scale = open_uniform(rng)                             # 6. scale
        if spec.attitude == "fixed":
            q = spec.quaternion
        if spec.angular_speed_deg_s is None:
            omega = spec.omega_body_rad_s
        else:
            omega = math.radians(spec.angular_speed_deg_s.ppf(u_spin)) * axis
        speed = speed0
        if spec.speed_sigma_m_s > 0:
            from scipy.special import ndtri

            speed = speed0 + spec.speed_sigma_m_s * float(ndtri(u_speed))
            if speed <= 0:
                raise ValueError(f"member {int(i)} drew a non-positive initial speed ({speed:.6g} m/s): "
                                 f"speed_sigma_m_s={spec.speed_sigma_m_s} is too large for "
                                 f"the nominal speed {speed0} m/s")
        d = d0
        if spec.direction_cone_deg > 0:
            ct = 1.0 - u_c1 * (1.0 - cos_h)
            st = math.sqrt(max(0.0, 1.0 - ct * ct))
            ph = 2.0 * math.pi * u_c2
            d = ct * d0 + st * (math.cos(ph) * e1 + math.sin(ph) * e2)
        out[row, 0:3] = spec.position_m
        out[row, 3:6] = speed * d
        out[row, 6:10] = q
        out[row, 10:13] = omega
        scale[row] = spec.scale.ppf(u_scale)
    return out, scale
