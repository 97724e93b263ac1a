"""The declarative description of the ensemble tree (version 2): every field once.

A :class:`Field` holds the name, type, unit, default, bounds, choices, vector length and
description of one value; a :class:`Section` a named table of fields. :data:`ENSEMBLE_FIELDS`
(the top level) and :data:`SECTIONS` (``initial``, ``stop``, ``environment``, ``integrator``,
``integrator.control``, ``output``) describe the tree; :data:`AERO_KINDS` and
:data:`DISTRIBUTION_KINDS` the tagged tables (``kind`` = ...). The codec
(:mod:`fragmodel.schema.codec`) decodes with these tables, and the service's Pydantic models
are generated from them, so a default, a bound or a unit is written here only.

Cross-field rules (at least one stop condition, a non-zero velocity, ...) are the
:class:`Rule` objects of :data:`RULES`: a rule looks at one decoded table (plain values, the set
of keys given) and returns ``(key, problem)`` or None. The codec and the Pydantic models call the
same rule functions.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, cast

__all__ = [
    "REQUIRED",
    "Field",
    "Section",
    "Rule",
    "ENSEMBLE_FIELDS",
    "SECTIONS",
    "SECTION_NAMES",
    "FLIGHT_SECTIONS",
    "AERO_KINDS",
    "AERO_COMMON",
    "DISTRIBUTION_KINDS",
    "TOLERANCE_GROUPS",
    "RULES",
    "INPUT_SPELLINGS",
    "support_min",
]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: Default of a field that must be given.
REQUIRED: Any = _Required()

#: The integrator's state groups (keys of ``fragmodel.flight.state.STATE_GROUPS``), in order.
TOLERANCE_GROUPS = ("position_m", "velocity_m_s", "quaternion", "omega_rad_s")


def _fmt(x: float) -> str:
    """A bound for messages: 0.2, 1e-13, 9223372036854775807 (whole numbers in full)."""
    if float(x).is_integer() and abs(x) < 2 ** 64:
        return str(int(x))
    return f"{x:g}"


@dataclass(frozen=True)
class Field:
    """One value of the tree.

    Attributes
    ----------
    name : str, the key (unit-suffixed)
    type : str, one of
        ``number`` (finite real), ``integer`` (whole number: an int or a float with no fraction),
        ``bool``, ``string``, ``choice`` (one of ``choices``), ``vector`` (``length`` finite
        numbers), ``numbers`` (a list of finite numbers of any length, each within the bounds),
        ``distribution`` (a number = fixed, or a table with ``kind``, see
        :data:`DISTRIBUTION_KINDS`), ``tolerance`` (a number or a table with one number per
        state group, :data:`TOLERANCE_GROUPS`)
    unit : str, SI unit ("m/s", "s", "deg", ""); shown in messages and in the API's schema
    default : the canonical default (:data:`REQUIRED` if it must be given)
    gt, ge, lt, le : bounds of a number/integer (of each element of a vector/numbers list; of
        every number of a tolerance table)
    choices : tuple of allowed values of a ``choice``
    length : int, length of a ``vector``
    nullable : bool, None (JSON null) is allowed (and means "off" / "automatic")
    increasing : bool, a ``numbers`` list must be strictly increasing
    max_length : int, longest ``string``
    description : str
    whole_floats : bool, an ``integer`` takes a float without fraction (``5.0``); False: only an
        int (``n`` and ``seed``: a count and a seed are never floats)
    """

    name: str
    type: str
    unit: str = ""
    default: Any = REQUIRED
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple = ()
    length: int | None = None
    nullable: bool = False
    increasing: bool = False
    max_length: int | None = None
    description: str = ""
    whole_floats: bool = True

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def expected(self) -> str:
        """What the field takes, for messages: ``a number > 0 (m/s)``."""
        unit = f" ({self.unit})" if self.unit else ""
        t = self.type
        if t == "bool":
            return "true or false"
        if t == "string":
            return "a string" + (f" of at most {self.max_length} characters" if self.max_length else "")
        if t == "choice":
            return f"one of {list(self.choices)}"
        rng = self.range_text()
        if t in ("number", "integer"):
            base = "a finite number" if t == "number" else "a whole number"
            out = f"{base}{(' ' + rng) if rng else ''}{unit}"
        elif t == "vector":
            out = f"a list of {self.length} finite numbers{unit}"
        elif t == "numbers":
            out = (f"a list of numbers{(' ' + rng) if rng else ''}{unit}"
                   + (", strictly increasing" if self.increasing else ""))
        elif t == "distribution":
            out = f"a number{unit} or a distribution table with kind (one of {list(DISTRIBUTION_KINDS)})"
        elif t == "tolerance":
            out = f"a number {rng} or a table with {list(TOLERANCE_GROUPS)}"
        else:  # pragma: no cover - the table is fixed
            raise AssertionError(t)
        return out + (" or null" if self.nullable else "")

    def range_text(self) -> str:
        g = _fmt
        lo = f"> {g(self.gt)}" if self.gt is not None else (f">= {g(self.ge)}" if self.ge is not None else "")
        hi = f"< {g(self.lt)}" if self.lt is not None else (f"<= {g(self.le)}" if self.le is not None else "")
        if self.ge is not None and self.le is not None:
            return f"in [{g(self.ge)}, {g(self.le)}]"
        return " and ".join(x for x in (lo, hi) if x)

    def bound_problem(self, v: float) -> str | None:
        """The problem of a number outside the bounds ("must be positive (s)"), or None."""
        unit = f" ({self.unit})" if self.unit else ""
        _g = _fmt
        if self.gt is not None and not v > self.gt:
            what = "positive" if self.gt == 0 else f"> {_g(self.gt)}"
        elif self.ge is not None and not v >= self.ge:
            what = "non-negative" if self.ge == 0 else f"at least {_g(self.ge)}"
            if self.le is not None:
                what = f"in [{_g(self.ge)}, {_g(self.le)}]"
        elif self.lt is not None and not v < self.lt:
            what = f"< {_g(self.lt)}"
        elif self.le is not None and not v <= self.le:
            what = f"at most {_g(self.le)}" if self.ge is None else f"in [{_g(self.ge)}, {_g(self.le)}]"
        else:
            return None
        return f"must be {what}{unit}"


@dataclass(frozen=True)
class Section:
    """A table of the tree (``stop``, ``integrator.control``, one kind of ``aero``...)."""

    name: str
    fields: tuple[Field, ...]
    description: str = ""
    subsections: tuple[str, ...] = ()  # names (dotted, in SECTIONS) of nested tables
    required: bool = False

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise KeyError(name)

    def keys(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields) + tuple(s.rsplit(".", 1)[-1] for s in self.subsections)


#: What a rule returns: ``(key, problem)`` (``key`` None for the table itself), or None when it holds.
RuleResult = tuple[str | None, str] | None
#: A rule's check: ``(decoded values of the table, keys the input gave) -> RuleResult``.
RuleCheck = Callable[[dict[str, Any], frozenset[str]], RuleResult]


@dataclass(frozen=True)
class Rule:
    """A cross-field rule of one table.

    ``check(values, given)`` gets the table's decoded values (plain numbers, lists, dicts; a
    distribution as given or decoded) and the set of keys the input gave; it returns
    ``(key, problem)`` (``key`` None for the table itself) or None when the rule holds.
    """

    section: str  # "" = the top level, else a name of SECTIONS / "aero.<kind>" / "distribution.<kind>"
    name: str
    check: RuleCheck = field(compare=False)


# ----------------------------------------------------------------------------- distributions

def _d(name: str, **kw: Any) -> Field:
    return Field(name, "number", **kw)


#: The kinds of a scalar distribution (``fragmodel.ensemble.distributions``), each a table.
DISTRIBUTION_KINDS: dict[str, Section] = {
    "fixed": Section("fixed", (_d("value", description="the value"),), "always the same value"),
    "uniform": Section("uniform", (_d("low", description="smallest value"),
                                   _d("high", description="largest value")),
                       "uniform between low and high (low <= high)"),
    "loguniform": Section("loguniform", (_d("low", gt=0, description="smallest value (> 0)"),
                                         _d("high", gt=0, description="largest value")),
                          "log-uniform between low and high (0 < low <= high)"),
    "lognormal": Section("lognormal", (_d("median", gt=0, description="median (> 0)"),
                                       _d("sigma", ge=0, description="standard deviation of ln x (>= 0)")),
                         "ln x normal with mean ln(median) and standard deviation sigma"),
    "normal": Section("normal", (_d("mean", description="mean"),
                                 _d("sigma", ge=0, description="standard deviation (>= 0)")),
                      "normal with mean and standard deviation sigma"),
    "list": Section("list", (Field("values", "numbers", description="the values, each equally likely "
                                                                    "(non-empty)"),),
                    "one of the values, each equally likely"),
}


def support_min(d: float | dict[str, Any]) -> float:
    """Smallest value a distribution (a number or a kind table, decoded or not) can give."""
    if isinstance(d, int | float) and not isinstance(d, bool):
        return float(d)
    # not a number, so a kind table (mypy cannot narrow "float minus bool"; a bool fails at .get as before)
    table = cast("dict[str, Any]", d)
    kind = table.get("kind")
    if kind == "fixed":
        return float(table["value"])
    if kind in ("uniform", "loguniform"):
        return float(table["low"])
    if kind == "lognormal":
        return 0.0
    if kind == "normal":
        return -math.inf
    return float(min(table["values"]))


# ----------------------------------------------------------------------------- the tree

ENSEMBLE_FIELDS: tuple[Field, ...] = (
    Field("version", "integer", default=2, ge=2, le=2,
          description="schema version of the tree (2); optional on input, absent = current"),
    Field("n", "integer", gt=0, whole_floats=False, description="number of members (indices 0..n-1)"),
    Field("seed", "integer", default=0, ge=0, le=2 ** 63 - 1, whole_floats=False,
          description="root seed: member i draws from SeedSequence(seed, spawn_key=(i,))"),
    Field("label", "string", default="ensemble", max_length=100,
          description="case name (not part of the physics)"),
    Field("attitude", "choice", default="uniform", choices=("uniform", "fixed"),
          description="initial attitude: uniform on SO(3), or fixed = initial.quaternion"),
    Field("angular_speed_deg_s", "distribution", unit="deg/s", default=None, nullable=True,
          description="magnitude of the initial angular velocity about a uniformly random body axis "
                      "(a number or a distribution; null: initial.angular_velocity_body_rad_s)"),
    Field("speed_sigma_m_s", "number", unit="m/s", default=0.0, ge=0,
          description="standard deviation of a normal spread of the initial speed"),
    Field("direction_cone_deg", "number", unit="deg", default=0.0, ge=0, le=90,
          description="half-angle of a uniform spread of the velocity direction about the nominal one"),
    Field("scale", "distribution", default={"kind": "fixed", "value": 1.0},
          description="size scale factor s (mass s^3, inertia s^5, area s^2, length s); positive"),
)

_STOP = lambda name, unit, text: Field(name, "number", unit=unit, default=None, gt=0, nullable=True,  # noqa: E731
                                       description=text)

SECTIONS: dict[str, Section] = {
    "initial": Section("initial", (
        Field("position_m", "vector", unit="m", default=[0.0, 0.0, 0.0], length=3,
              description="nominal initial position, inertial axes"),
        Field("velocity_m_s", "vector", unit="m/s", default=[2500.0, 0.0, 0.0], length=3,
              description="nominal initial velocity, inertial axes (non-zero; its direction is the "
                          "axis of the direction cone)"),
        Field("quaternion", "vector", default=[1.0, 0.0, 0.0, 0.0], length=4,
              description="[w, x, y, z] body -> inertial, used when attitude = fixed (non-zero; "
                          "normalised)"),
        Field("angular_velocity_body_rad_s", "vector", unit="rad/s", default=[0.0, 0.0, 0.0], length=3,
              description="initial angular velocity in body axes, used when angular_speed_deg_s is null"),
    ), "nominal initial state"),
    "stop": Section("stop", (
        _STOP("horizontal_speed_m_s", "m/s", "stop when the velocity along x falls to this value"),
        _STOP("speed_m_s", "m/s", "stop when the speed falls to this value"),
        _STOP("distance_m", "m", "stop when x reaches this value"),
        Field("ground", "bool", default=False, description="stop when the altitude reaches 0"),
        _STOP("time_s", "s", "stop at this time"),
    ), "stop conditions, the first reached wins (at least one)", required=True),
    "environment": Section("environment", (
        Field("atmosphere", "choice", default="constant", choices=("constant", "standard"),
              description="constant (the values below) or the U.S. Standard Atmosphere 1976"),
        Field("temperature_k", "number", unit="K", default=298.0, gt=0,
              description="temperature of the constant atmosphere"),
        Field("pressure_pa", "number", unit="Pa", default=101325.0, gt=0,
              description="pressure of the constant atmosphere"),
        Field("gas_constant_j_kg_k", "number", unit="J/(kg K)", default=287.097, gt=0,
              description="specific gas constant of the constant atmosphere"),
        Field("gamma", "number", default=1.4, gt=0, description="ratio of specific heats"),
        Field("start_altitude_m", "number", unit="m", default=0.0,
              description="altitude of the inertial origin (standard atmosphere: in [-5000, 86000])"),
        Field("gravity", "bool", default=False, description="9.80665 m/s^2 along -z"),
        Field("wind_m_s", "vector", unit="m/s", default=[0.0, 0.0, 0.0], length=3,
              description="constant wind, inertial axes"),
    ), "atmosphere, gravity and wind"),
    "integrator": Section("integrator", (
        Field("method", "choice", default="rk4", choices=("rk4", "adaptive"),
              description="rk4 (fixed step) or adaptive (Dormand-Prince 5(4))"),
        Field("dt_s", "number", unit="s", default=1e-5, gt=0, description="RK4 step"),
        Field("rtol", "tolerance", default=1e-9, gt=0,
              description="relative tolerance of the adaptive method (or one per state group)"),
        Field("atol", "tolerance", default={"position_m": 1e-7, "velocity_m_s": 1e-7, "quaternion": 1e-10,
                                            "omega_rad_s": 1e-7}, gt=0,
              description="absolute tolerance in each group's unit (m, m/s, 1, rad/s)"),
        Field("dt_max_s", "number", unit="s", default=1e-2, gt=0, description="largest adaptive step"),
        Field("dt_first_s", "number", unit="s", default=None, gt=0, nullable=True,
              description="first adaptive step (null: automatic)"),
        Field("max_steps", "integer", default=20_000_000, gt=0,
              description="safety limit on the number of steps (stop reason max_steps)"),
    ), "time integration", subsections=("integrator.control",)),
    "integrator.control": Section("control", (
        Field("safety", "number", default=0.9, gt=0, le=1, description="step-size safety factor"),
        Field("min_factor", "number", default=0.2, gt=0, le=1, description="smallest step-size change"),
        Field("max_factor", "number", default=10.0, ge=1, description="largest step-size change"),
        Field("min_step_s", "number", unit="s", default=1e-13, gt=0,
              description="an adaptive step below this fails the member"),
        Field("event_theta_tol", "number", default=1e-12, gt=0, lt=1,
              description="events are located to this fraction of a step"),
        Field("event_max_iterations", "integer", default=100, gt=0,
              description="root-finding iterations per located event"),
        Field("pi_beta", "number", default=0.04, ge=0, lt=1,
              description="weight of the previous error in the PI step-size controller"),
    ), "numerical constants of the integrators and the event locator"),
    "output": Section("output", (
        Field("drift_stations_m", "numbers", unit="m", default=[], gt=0, increasing=True,
              description="downrange stations x where drift, speed and time are recorded"),
        Field("history_every", "integer", default=0, ge=0,
              description="record every k-th step (0: no history)"),
    ), "recorded outputs"),
}

SECTION_NAMES = ("initial", "stop", "environment", "integrator", "output")
#: The sections of a flight configuration (FlightConfig), plus aero.rate_damping.
FLIGHT_SECTIONS = ("stop", "environment", "integrator", "output")

AERO_COMMON = (Field("rate_damping", "bool", default=False,
                     description="add the table's rate derivatives (C += D omega L / U)"),)

AERO_KINDS: dict[str, Section] = {
    "table": Section("table", (
        Field("method", "string", default=None, nullable=True,
              description="provider of the coefficient table (identity, filled from the table)"),
        Field("mach", "numbers", default=None, gt=0, increasing=True, nullable=True,
              description="Mach numbers of the table (identity)"),
        Field("step_alpha_deg", "number", unit="deg", default=None, gt=0, nullable=True,
              description="angular step of the table (identity)"),
        Field("reference_area_m2", "number", unit="m^2", default=None, gt=0, nullable=True,
              description="reference area of the table (identity)"),
        Field("reference_length_m", "number", unit="m", default=None, gt=0, nullable=True,
              description="reference length of the table (identity)"),
    ) + AERO_COMMON, "a coefficient table (the object is passed in; these fields identify it)"),
    "constant_drag": Section("constant_drag", (
        Field("cd", "number", ge=0, description="drag coefficient"),
        Field("reference_area_m2", "number", unit="m^2", gt=0, description="reference area"),
    ) + AERO_COMMON, "orientation-independent drag (Appendix C): no side force, no moment"),
    "none": Section("none", AERO_COMMON, "no aerodynamic loads"),
}
AERO_DEFAULT: dict[str, Any] = {"kind": "none", "rate_damping": False}

#: The fly format's extra input spellings, decoded to the canonical names:
#: section -> {spelling: (field of the same type, what it replaces)}
INPUT_SPELLINGS: dict[str, tuple[Field, ...]] = {
    "initial": (
        Field("attitude", "choice", default=None, choices=("identity",), nullable=True,
              description="fly format: identity attitude (= quaternion [1, 0, 0, 0])"),
        Field("euler_deg", "vector", unit="deg", default=None, length=3, nullable=True,
              description="fly format: [yaw, pitch, roll] (report eq. 2.1) instead of quaternion"),
        Field("angular_velocity_body_deg_s", "vector", unit="deg/s", default=None, length=3,
              nullable=True, description="angular_velocity_body_rad_s in deg/s"),
    ),
    "output": (
        Field("drift_station_every_m", "number", unit="m", default=None, gt=0, nullable=True,
              description="stations every so many metres (with drift_station_to_m)"),
        Field("drift_station_to_m", "number", unit="m", default=None, gt=0, nullable=True,
              description="last station (with drift_station_every_m)"),
    ),
}


#: Keys renamed in version 2 (a v1 name given to the v2 tree gets this hint).
RENAMED = {
    "initial.omega_body_rad_s": "angular_velocity_body_rad_s",
    "config": "stop, environment, integrator, output and aero.rate_damping",
    "stops": "stop",
    "sampling": "the top level (attitude, angular_speed_deg_s, ...) and initial",
    "options": "environment, integrator, output and aero.rate_damping",
    "rate_damping": "aero.rate_damping",
    "drift_stations_m": "output.drift_stations_m",
    "history_every": "output.history_every",
}


# ----------------------------------------------------------------------------- rules

def _one_of(keys: tuple[str, ...], label: str | None = None) -> RuleCheck:
    def check(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
        got = [k for k in keys if k in given and values.get(k) is not None]
        if len(got) > 1:
            return None, f"give one of {', '.join(keys)} (got {got})"
        return None
    return check


def _rule_stop(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    speeds = ("horizontal_speed_m_s", "speed_m_s", "distance_m", "time_s")
    if not (values.get("ground") is True or any(values.get(k) is not None for k in speeds)):
        return None, ("no stop condition: give at least one of horizontal_speed_m_s, speed_m_s, "
                      "distance_m, ground, time_s")
    return None


def _norm(v: Iterable[float]) -> float:
    return math.sqrt(sum(float(x) * float(x) for x in v))


def _rule_velocity(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    v = values.get("velocity_m_s")
    if v is not None and _norm(v) <= 0:
        return "velocity_m_s", "the nominal initial velocity must be non-zero"
    return None


def _rule_quaternion(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    q = values.get("quaternion")
    if q is not None and _norm(q) == 0:
        return "quaternion", "must be non-zero"
    return None


#: Most drift stations drift_station_every_m / drift_station_to_m may give (the report uses 5).
MAX_STATIONS = 10_000


def _rule_stations_to(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    every, to = values.get("drift_station_every_m"), values.get("drift_station_to_m")
    if every is not None and to is None:
        return "drift_station_to_m", "missing (needed with drift_station_every_m)"
    if to is not None and every is None:
        return "drift_station_to_m", "needs drift_station_every_m"
    if every is not None and to / every > MAX_STATIONS:
        return "drift_station_to_m", (f"gives {to / every:.3g} stations of {every:g} m; at most "
                                      f"{MAX_STATIONS} (raise drift_station_every_m)")
    return None


_CONSTANT_ONLY = ("temperature_k", "pressure_pa", "gas_constant_j_kg_k")


def _rule_standard_atmosphere(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    if values.get("atmosphere") != "standard":
        return None
    sec = SECTIONS["environment"]
    fixed = sorted(k for k in _CONSTANT_ONLY
                   if values.get(k) is not None and values[k] != sec.field(k).default)
    if fixed:
        return None, f"{fixed} apply to atmosphere = \"constant\" only"
    alt = values.get("start_altitude_m")
    if alt is not None and not (-5000.0 <= alt <= 86000.0):
        return "start_altitude_m", (f"must be in [-5000, 86000] m with the standard atmosphere, got {alt!r}")
    return None


def _rule_low_high(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    lo, hi = values.get("low"), values.get("high")
    if lo is not None and hi is not None and lo > hi:
        return None, f"low must not exceed high ({lo} > {hi})"
    return None


def _rule_values_nonempty(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    if not values.get("values"):
        return "values", "must be a non-empty list of numbers"
    return None


def _rule_spin_magnitude(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    d = values.get("angular_speed_deg_s")
    if d is not None and support_min(d) < 0:
        return "angular_speed_deg_s", ("is a magnitude: its distribution must not give negative values "
                                       f"(smallest value {support_min(d)})")
    return None


def _rule_scale_positive(values: dict[str, Any], given: frozenset[str]) -> RuleResult:
    d = values.get("scale")
    if d is None:
        return None
    if isinstance(d, dict) and d.get("kind") == "lognormal":
        return None
    if not support_min(d) > 0:
        return "scale", f"the size scale factor must be positive (its smallest value is {support_min(d)})"
    return None


RULES: tuple[Rule, ...] = (
    Rule("", "angular speed is a magnitude", _rule_spin_magnitude),
    Rule("", "positive scale", _rule_scale_positive),
    Rule("initial", "non-zero velocity", _rule_velocity),
    Rule("initial", "non-zero quaternion", _rule_quaternion),
    Rule("initial", "one attitude spelling", _one_of(("attitude", "quaternion", "euler_deg"))),
    Rule("initial", "one angular velocity spelling",
         _one_of(("angular_velocity_body_rad_s", "angular_velocity_body_deg_s"))),
    Rule("stop", "at least one stop condition", _rule_stop),
    Rule("environment", "standard atmosphere", _rule_standard_atmosphere),
    Rule("output", "one station spelling", _one_of(("drift_stations_m", "drift_station_every_m"))),
    Rule("output", "stations every .. to ..", _rule_stations_to),
    Rule("distribution.uniform", "low <= high", _rule_low_high),
    Rule("distribution.loguniform", "low <= high", _rule_low_high),
    Rule("distribution.list", "non-empty", _rule_values_nonempty),
)


def rules_of(section: str) -> tuple[Rule, ...]:
    return tuple(r for r in RULES if r.section == section)
