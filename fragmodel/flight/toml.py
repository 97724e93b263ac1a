"""The ``fragmodel fly`` configuration file (TOML) and its section parsers.

Sections: ``[fragment]``, ``[aero]``, ``[initial]``, ``[stop]``, ``[environment]``,
``[integrator]``, ``[output]``. Each section has a parser of its own (``parse_*_section``) that
the ensemble study format reuses; errors are ``ValueError`` naming the section and the key
(``[aero] cd: must be a non-negative number, got 'x'``), unknown keys are refused with a
did-you-mean. Units are in the key names.

Example::

    [fragment]
    example = true                  # or mesh = "f.stl", length_unit = "mm", density_kg_m3 = 7800
                                    # or mass_kg (mass_g) + inertia_kg_m2 (inertia_g_cm2) 3x3
    [aero]
    method = "newtonian"            # "newtonian" | "table" | "constant" | "none"
    mach = [3.0, 5.0, 7.5]
    step_deg = 5.0
    [initial]
    velocity_m_s = [2500.0, 0.0, 0.0]
    attitude = "identity"           # or quaternion = [w, x, y, z] or euler_deg = [yaw, pitch, roll]
    angular_velocity_body_rad_s = [0.0, 0.0, 0.0]   # or angular_velocity_body_deg_s
    [stop]
    horizontal_speed_m_s = 1000.0
    [environment]
    atmosphere = "constant"
    gravity = false
    [integrator]
    method = "rk4"
    dt_s = 1e-5
    [output]
    drift_stations_m = [20.0, 40.0, 60.0, 80.0, 100.0]
    history_every = 10
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fragmodel.aero.moments import MOMENT_CENTER_RTOL, moments_about_center_of_mass, table_for_fragment
from fragmodel.flight.api import (
    STATE_GROUPS,
    ConstantDrag,
    EnvironmentConfig,
    FlightConfig,
    IntegratorConfig,
    NoAero,
    StopConditions,
)
from fragmodel.flight.state import InitialState

__all__ = [
    "FLY_SECTIONS",
    "FlyConfig",
    "load_fly_config",
    "parse_fly_document",
    "parse_fragment_section",
    "parse_aero_section",
    "parse_aero_rate_damping",
    "parse_initial_section",
    "parse_stop_section",
    "parse_environment_section",
    "parse_integrator_section",
    "parse_output_section",
    "moments_about_center_of_mass",  # lives in fragmodel.aero.moments; kept importable from here
    "MOMENT_CENTER_RTOL",
]

FLY_SECTIONS = ("fragment", "aero", "initial", "stop", "environment", "integrator", "output")
AERO_METHODS = ("newtonian", "table", "constant", "none")

_FRAGMENT_KEYS = ("example", "mesh", "length_unit", "density_kg_m3", "name", "mass_kg", "mass_g",
                  "inertia_kg_m2", "inertia_g_cm2", "characteristic_length_m")
_AERO_KEYS = {
    "newtonian": ("method", "mach", "step_deg", "symmetry", "options", "rate_damping", "reference_area_m2",
                  "reference_length_m"),
    "table": ("method", "table", "rate_damping", "mach", "reference_area_m2", "reference_length_m"),
    "constant": ("method", "cd", "reference_area_m2"),
    "none": ("method",),
}
_INITIAL_KEYS = ("position_m", "velocity_m_s", "attitude", "quaternion", "euler_deg",
                 "angular_velocity_body_rad_s", "angular_velocity_body_deg_s")
_STOP_KEYS = ("horizontal_speed_m_s", "speed_m_s", "distance_m", "ground", "time_s")
_ENV_KEYS = ("atmosphere", "temperature_k", "pressure_pa", "gas_constant_j_kg_k", "gamma", "start_altitude_m",
             "gravity", "wind_m_s")
_INTEGRATOR_KEYS = ("method", "dt_s", "rtol", "atol", "dt_max_s", "dt_first_s", "max_steps")
_OUTPUT_KEYS = ("drift_stations_m", "drift_station_every_m", "drift_station_to_m", "history_every")


# ----------------------------------------------------------------------------- helpers

def _err(where: str, message: str) -> ValueError:
    return ValueError(f"{where}: {message}")


def _check_keys(section: dict, allowed, name: str) -> None:
    for key in section:
        if key not in allowed:
            close = difflib.get_close_matches(key, list(allowed), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else f"; expected some of {sorted(allowed)}"
            raise _err(f"[{name}] {key}", f"unknown key{hint}")


def _table(section, name: str, required: bool = False) -> dict:
    if section is None:
        if required:
            raise _err(f"[{name}]", "missing section")
        return {}
    if not isinstance(section, dict):
        raise _err(f"[{name}]", f"must be a table, got {type(section).__name__}")
    return section


def _number(section: dict, key: str, name: str, *, default=None, positive=False, nonneg=False,
            integer=False, required=False):
    if key not in section:
        if required:
            raise _err(f"[{name}] {key}", "missing")
        return default
    v = section[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _err(f"[{name}] {key}", f"must be a finite number, got {v!r}")
    if integer and (not float(v).is_integer()):
        raise _err(f"[{name}] {key}", f"must be a whole number, got {v!r}")
    if positive and not v > 0:
        raise _err(f"[{name}] {key}", f"must be positive, got {v!r}")
    if nonneg and v < 0:
        raise _err(f"[{name}] {key}", f"must be non-negative, got {v!r}")
    return int(v) if integer else float(v)


def _bool(section: dict, key: str, name: str, default: bool = False) -> bool:
    v = section.get(key, default)
    if not isinstance(v, bool):
        raise _err(f"[{name}] {key}", f"must be true or false, got {v!r}")
    return v


def _vector(section: dict, key: str, name: str, n: int, *, default=None, required=False) -> np.ndarray | None:
    if key not in section:
        if required:
            raise _err(f"[{name}] {key}", "missing")
        return None if default is None else np.asarray(default, dtype=float)
    v = section[key]
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise _err(f"[{name}] {key}", f"must be a list of {n} numbers, got {v!r}") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)) or any(isinstance(x, bool) for x in np.ravel(v)):
        raise _err(f"[{name}] {key}", f"must be a list of {n} finite numbers, got {v!r}")
    return a


def _matrix3(section: dict, key: str, name: str) -> np.ndarray:
    v = section[key]
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise _err(f"[{name}] {key}", f"must be a 3x3 list of numbers, got {v!r}") from None
    if a.shape != (3, 3) or not np.all(np.isfinite(a)):
        raise _err(f"[{name}] {key}", f"must be a 3x3 list of finite numbers, got shape {a.shape}")
    return a


def _wrap(where: str, fn, *args, **kwargs):
    """Call a constructor and prefix its ValueError with the section."""
    try:
        return fn(*args, **kwargs)
    except ValueError as exc:
        raise _err(where, str(exc)) from None


def _resolve(base_dir: Path | None, path: str, where: str) -> Path:
    if not isinstance(path, str) or not path:
        raise _err(where, f"must be a file path string, got {path!r}")
    p = Path(path).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    if not p.is_file():
        shown = path if str(p.resolve()) == path else f"{path} (looked for {p.resolve()})"
        what = "is a directory, not a file" if p.is_dir() else "file not found"
        raise FileNotFoundError(f"{where}: {what}: {shown}")
    return p


# ----------------------------------------------------------------------------- sections

def parse_fragment_section(section, base_dir: Path | None = None):
    """``[fragment]`` -> :class:`fragmodel.geometry.Fragment`.

    One of: ``example = true`` (the bundled example fragment); ``mesh`` with ``length_unit``
    ("m", "cm", "mm", "in") and ``density_kg_m3`` (paths relative to ``base_dir``); or the mass
    properties ``mass_kg`` / ``mass_g`` with ``inertia_kg_m2`` / ``inertia_g_cm2`` (3x3 tensor
    about the centre of mass in body axes, off-diagonals as tensor entries, eq. 3.12) and an
    optional ``characteristic_length_m``. Optional ``name``.
    """
    from fragmodel.geometry import Fragment, example_fragment

    name = "fragment"
    s = _table(section, name, required=True)
    _check_keys(s, _FRAGMENT_KEYS, name)
    label = s.get("name")
    if label is not None and not isinstance(label, str):
        raise _err("[fragment] name", f"must be a string, got {label!r}")
    modes = [k for k in ("example", "mesh") if k in s]
    if "mass_kg" in s or "mass_g" in s:
        modes.append("mass")
    if len(modes) != 1:
        raise _err("[fragment]", "give exactly one of: example = true, mesh = \"file\" (with length_unit "
                                 "and density_kg_m3), or mass_kg/mass_g with inertia_kg_m2/inertia_g_cm2"
                   + (f" (got {modes})" if modes else ""))
    mode = modes[0]
    if mode == "example":
        if s["example"] is not True:
            raise _err("[fragment] example", f"must be true, got {s['example']!r}")
        extra = set(s) - {"example", "name"}
        if extra:
            raise _err("[fragment]", f"example = true takes no other keys, got {sorted(extra)}")
        frag = example_fragment()
        return frag if label is None else _rename(frag, label)
    if mode == "mesh":
        for key in ("length_unit", "density_kg_m3"):
            if key not in s:
                raise _err(f"[fragment] {key}", "missing (needed with mesh)")
        extra = set(s) & {"mass_kg", "mass_g", "inertia_kg_m2", "inertia_g_cm2", "characteristic_length_m"}
        if extra:
            raise _err("[fragment]", f"mesh gives the mass properties; remove {sorted(extra)}")
        path = _resolve(base_dir, s["mesh"], "[fragment] mesh")
        unit = s["length_unit"]
        if not isinstance(unit, str):
            raise _err("[fragment] length_unit", f"must be a string such as \"mm\", got {unit!r}")
        density = _number(s, "density_kg_m3", name, positive=True)
        return _wrap("[fragment] mesh", Fragment.from_mesh_file, path, unit, density, name=label)
    # mass properties
    if "mass_kg" in s and "mass_g" in s:
        raise _err("[fragment]", "give mass_kg or mass_g, not both")
    mass = (_number(s, "mass_kg", name, positive=True) if "mass_kg" in s
            else 1e-3 * _number(s, "mass_g", name, positive=True))
    if ("inertia_kg_m2" in s) == ("inertia_g_cm2" in s):
        raise _err("[fragment]", "give exactly one of inertia_kg_m2 or inertia_g_cm2 (3x3, about the "
                                 "centre of mass, body axes)")
    inertia = (_matrix3(s, "inertia_kg_m2", name) if "inertia_kg_m2" in s
               else 1e-7 * _matrix3(s, "inertia_g_cm2", name))
    length = _number(s, "characteristic_length_m", name, positive=True)
    if "length_unit" in s or "density_kg_m3" in s:
        raise _err("[fragment]", "length_unit and density_kg_m3 go with mesh only")
    key = "inertia_kg_m2" if "inertia_kg_m2" in s else "inertia_g_cm2"
    return _wrap(f"[fragment] {key}", Fragment.from_mass_properties, mass, inertia,
                 characteristic_length_m=length, name=label or "fragment")


def _rename(fragment, name: str):
    import dataclasses

    return dataclasses.replace(fragment, name=name)


def parse_aero_rate_damping(section) -> bool:
    """``[aero] rate_damping`` (default false): use the table's rate derivatives."""
    s = _table(section, "aero")
    return _bool(s, "rate_damping", "aero")


def parse_aero_section(section, fragment=None, base_dir: Path | None = None, progress=None):
    """``[aero]`` -> an aerodynamic model (CoefficientTable, ConstantDrag or NoAero).

    ``method``:

    * ``"newtonian"``: build a table for ``fragment`` with the Newtonian surrogate, keys ``mach``
      (list, or a number), ``step_deg`` (default 5), ``symmetry`` ("auto"/"none"), ``options``
      (table of NewtonianOptions), ``rate_damping`` (also tabulate rate derivatives),
      ``reference_area_m2``/``reference_length_m`` (default the provider's).
    * ``"table"``: ``table = "path"`` to a saved table, relative to ``base_dir``: ``.npz`` from
      ``fragmodel aero build``, or ``.csv`` computed by another solver
      (:func:`fragmodel.aero.csvio.read_csv`; for a CSV only, ``mach`` for a file without a
      mach column and ``reference_area_m2`` / ``reference_length_m`` overriding the file's).
      Moments are transferred to the fragment's centre of mass when the table's
      ``moment_center_m`` differs from it (:func:`fragmodel.aero.moments.table_for_fragment`; a
      CSV without a moment-centre line means the mesh origin, with a warning when that is not
      the centre of mass).
    * ``"constant"``: ``cd`` and ``reference_area_m2`` (Appendix C drag, no side force, no moment).
    * ``"none"``: no aerodynamic loads.
    """
    name = "aero"
    s = _table(section, name, required=True)
    method = s.get("method")
    if method not in AERO_METHODS:
        close = difflib.get_close_matches(str(method), AERO_METHODS, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise _err("[aero] method", f"must be one of {list(AERO_METHODS)}, got {method!r}{hint}")
    _check_keys(s, _AERO_KEYS[method], name)
    if method == "none":
        return NoAero()
    if method == "constant":
        for key in ("cd", "reference_area_m2"):
            if key not in s:
                raise _err(f"[aero] {key}", "missing (method = \"constant\" needs cd and reference_area_m2)")
        return ConstantDrag(_number(s, "cd", name, nonneg=True), _number(s, "reference_area_m2", name,
                                                                          positive=True))
    if method == "table":
        from fragmodel.aero.table import CoefficientTable

        if "table" not in s:
            raise _err("[aero] table", "missing (path of a saved coefficient table)")
        path = _resolve(base_dir, s["table"], "[aero] table")
        csv_keys = {"mach": _number(s, "mach", name, positive=True),
                    "reference_area_m2": _number(s, "reference_area_m2", name, positive=True),
                    "reference_length_m": _number(s, "reference_length_m", name, positive=True)}
        if path.suffix.lower() == ".csv":
            table = _wrap(f"[aero] table {path}", CoefficientTable.from_csv, path,
                          **{k: v for k, v in csv_keys.items() if v is not None})
        else:
            given = sorted(k for k, v in csv_keys.items() if v is not None)
            if given:
                raise _err("[aero]", f"{given} apply to a .csv table only; a .npz table carries its own")
            table = _wrap(f"[aero] table {path}", CoefficientTable.load, path)
        if _bool(s, "rate_damping", name) and table.damping is None:
            raise _err("[aero] rate_damping", f"the table {path} has no damping derivatives")
        if fragment is not None:
            table = table_for_fragment(table, fragment)
        return table
    # newtonian
    from fragmodel.aero.build import build_table

    if fragment is None:
        raise _err("[aero] method", "newtonian needs a [fragment] with a mesh")
    if getattr(fragment, "mesh", None) is None:
        raise _err("[aero] method", "newtonian needs a fragment mesh ([fragment] mesh = ... or example = "
                                    "true); mass properties alone have no shape")
    if "mach" not in s:
        raise _err("[aero] mach", "missing (list of Mach numbers of the table)")
    mach_raw = s["mach"]
    mach = [mach_raw] if isinstance(mach_raw, (int, float)) and not isinstance(mach_raw, bool) else mach_raw
    if not isinstance(mach, list) or not mach or not all(
            isinstance(m, (int, float)) and not isinstance(m, bool) and m > 0 for m in mach):
        raise _err("[aero] mach", f"must be a list of positive numbers, got {mach_raw!r}")
    step = _number(s, "step_deg", name, default=5.0, positive=True)
    symmetry = s.get("symmetry", "auto")
    options = dict(_table(s.get("options"), "aero.options"))
    if _bool(s, "rate_damping", name):
        options["rate_damping"] = True
    return _wrap("[aero]", build_table, fragment, [float(m) for m in mach], step, method="newtonian",
                 symmetry=symmetry, options=options or None,
                 reference_area_m2=_number(s, "reference_area_m2", name, positive=True),
                 reference_length_m=_number(s, "reference_length_m", name, positive=True), progress=progress)


def parse_initial_section(section) -> InitialState:
    """``[initial]`` -> :class:`InitialState`.

    ``velocity_m_s`` (required, inertial), ``position_m`` (default origin), one of ``attitude =
    "identity"``, ``quaternion = [w, x, y, z]`` (body -> inertial) or ``euler_deg = [yaw, pitch,
    roll]`` (report eq. 2.1, degrees), and ``angular_velocity_body_rad_s`` or
    ``angular_velocity_body_deg_s`` (body axes, default zero).
    """
    from fragmodel.frames import matrix_to_quat, rotation_matrix_ypr

    name = "initial"
    s = _table(section, name, required=True)
    _check_keys(s, _INITIAL_KEYS, name)
    velocity = _vector(s, "velocity_m_s", name, 3, required=True)
    position = _vector(s, "position_m", name, 3, default=(0.0, 0.0, 0.0))
    given = [k for k in ("attitude", "quaternion", "euler_deg") if k in s]
    if len(given) > 1:
        raise _err("[initial]", f"give one of attitude, quaternion, euler_deg (got {given})")
    q = np.array([1.0, 0.0, 0.0, 0.0])
    if "attitude" in s and s["attitude"] != "identity":
        raise _err("[initial] attitude", f"must be \"identity\" (or use quaternion / euler_deg), got "
                                         f"{s['attitude']!r}")
    if "quaternion" in s:
        q = _vector(s, "quaternion", name, 4)
        if np.linalg.norm(q) == 0:
            raise _err("[initial] quaternion", "must be non-zero")
    if "euler_deg" in s:
        yaw, pitch, roll = np.deg2rad(_vector(s, "euler_deg", name, 3))
        q = matrix_to_quat(rotation_matrix_ypr(yaw, pitch, roll).T)
    if "angular_velocity_body_rad_s" in s and "angular_velocity_body_deg_s" in s:
        raise _err("[initial]", "give angular_velocity_body_rad_s or angular_velocity_body_deg_s, not both")
    omega = _vector(s, "angular_velocity_body_rad_s", name, 3, default=(0.0, 0.0, 0.0))
    if "angular_velocity_body_deg_s" in s:
        omega = np.deg2rad(_vector(s, "angular_velocity_body_deg_s", name, 3))
    return _wrap("[initial]", InitialState, position, velocity, q, omega)


def parse_stop_section(section) -> StopConditions:
    """``[stop]`` -> :class:`StopConditions` (``horizontal_speed_m_s``, ``speed_m_s``,
    ``distance_m``, ``ground``, ``time_s``; any combination, at least one)."""
    name = "stop"
    s = _table(section, name, required=True)
    _check_keys(s, _STOP_KEYS, name)
    kw = {k: _number(s, k, name, positive=True) for k in ("horizontal_speed_m_s", "speed_m_s", "distance_m",
                                                          "time_s")}
    kw["ground"] = _bool(s, "ground", name)
    return _wrap("[stop]", StopConditions, **kw)


def parse_environment_section(section) -> EnvironmentConfig:
    """``[environment]`` -> :class:`EnvironmentConfig` (``atmosphere`` "constant"/"standard",
    ``temperature_k``, ``pressure_pa``, ``gas_constant_j_kg_k``, ``gamma``, ``start_altitude_m``,
    ``gravity``, ``wind_m_s``)."""
    name = "environment"
    s = _table(section, name)
    _check_keys(s, _ENV_KEYS, name)
    d = EnvironmentConfig()
    atmosphere = s.get("atmosphere", d.atmosphere)
    if atmosphere not in ("constant", "standard"):
        raise _err("[environment] atmosphere", f"must be \"constant\" or \"standard\", got {atmosphere!r}")
    if atmosphere == "standard":
        fixed = sorted({"temperature_k", "pressure_pa", "gas_constant_j_kg_k"} & set(s))
        if fixed:
            raise _err("[environment]", f"{fixed} apply to atmosphere = \"constant\" only")
    return _wrap("[environment]", EnvironmentConfig,
                 atmosphere=atmosphere,
                 temperature_k=_number(s, "temperature_k", name, default=d.temperature_k, positive=True),
                 pressure_pa=_number(s, "pressure_pa", name, default=d.pressure_pa, positive=True),
                 gas_constant_j_kg_k=_number(s, "gas_constant_j_kg_k", name, default=d.gas_constant_j_kg_k,
                                             positive=True),
                 gamma=_number(s, "gamma", name, default=d.gamma, positive=True),
                 start_altitude_m=_number(s, "start_altitude_m", name, default=0.0),
                 gravity=_bool(s, "gravity", name, d.gravity),
                 wind_m_s=tuple(_vector(s, "wind_m_s", name, 3, default=(0.0, 0.0, 0.0))))


def parse_integrator_section(section) -> IntegratorConfig:
    """``[integrator]`` -> :class:`IntegratorConfig` (``method`` "rk4"/"adaptive", ``dt_s``,
    ``rtol``, ``atol`` (a number or a table with keys position_m, velocity_m_s, quaternion,
    omega_rad_s), ``dt_max_s``, ``dt_first_s``, ``max_steps``)."""
    name = "integrator"
    s = _table(section, name)
    _check_keys(s, _INTEGRATOR_KEYS, name)
    d = IntegratorConfig()
    method = s.get("method", d.method)
    if method not in ("rk4", "adaptive"):
        raise _err("[integrator] method", f"must be \"rk4\" or \"adaptive\", got {method!r}")
    tol = {}
    for key in ("rtol", "atol"):
        if key not in s:
            continue
        v = s[key]
        if isinstance(v, dict):
            _check_keys(v, tuple(STATE_GROUPS), f"integrator.{key}")
            tol[key] = {g: _number(v, g, f"integrator.{key}", positive=True, required=True)
                        for g in STATE_GROUPS}
        else:
            tol[key] = _number(s, key, name, positive=True)
    return _wrap("[integrator]", IntegratorConfig, method=method,
                 dt_s=_number(s, "dt_s", name, default=d.dt_s, positive=True),
                 dt_max_s=_number(s, "dt_max_s", name, default=d.dt_max_s, positive=True),
                 dt_first_s=_number(s, "dt_first_s", name, positive=True),
                 max_steps=_number(s, "max_steps", name, default=d.max_steps, positive=True, integer=True),
                 **tol)


def parse_output_section(section) -> dict:
    """``[output]`` -> ``{"drift_stations_m": tuple, "history_every": int}``.

    ``drift_stations_m`` (list, m) or ``drift_station_every_m`` with ``drift_station_to_m``
    (stations every so many metres up to a distance, as the report's every 20 m); ``history_every``
    (record every k-th step; 0 = none).
    """
    name = "output"
    s = _table(section, name)
    _check_keys(s, _OUTPUT_KEYS, name)
    stations: tuple = ()
    if "drift_stations_m" in s:
        if "drift_station_every_m" in s:
            raise _err("[output]", "give drift_stations_m or drift_station_every_m, not both")
        v = s["drift_stations_m"]
        if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                              for x in v):
            raise _err("[output] drift_stations_m", f"must be a list of numbers (m), got {v!r}")
        stations = tuple(float(x) for x in v)
    elif "drift_station_every_m" in s:
        every = _number(s, "drift_station_every_m", name, positive=True)
        to = _number(s, "drift_station_to_m", name, positive=True, required=True)
        stations = tuple(float(x) for x in every * np.arange(1, int(math.floor(to / every + 1e-9)) + 1))
    elif "drift_station_to_m" in s:
        raise _err("[output] drift_station_to_m", "needs drift_station_every_m")
    history = _number(s, "history_every", name, default=0, nonneg=True, integer=True)
    return {"drift_stations_m": stations, "history_every": history}


# ----------------------------------------------------------------------------- the whole file

@dataclass
class FlyConfig:
    """A parsed ``fragmodel fly`` file: the fragment, its aerodynamics, the initial state and the
    flight configuration."""

    fragment: object
    aero: object
    initial: InitialState
    flight: FlightConfig
    source: str = "<config>"


def parse_fly_document(doc: dict, base_dir: Path | None = None, source: str = "<config>",
                       progress=None) -> FlyConfig:
    """Parse the dict of a fly TOML document; errors are prefixed with ``source``."""
    try:
        if not isinstance(doc, dict):
            raise ValueError("the configuration must be a TOML table")
        _check_keys(doc, FLY_SECTIONS, "top level")
        fragment = parse_fragment_section(doc.get("fragment"), base_dir=base_dir)
        initial = parse_initial_section(doc.get("initial"))
        stops = parse_stop_section(doc.get("stop"))
        environment = parse_environment_section(doc.get("environment"))
        integrator = parse_integrator_section(doc.get("integrator"))
        output = parse_output_section(doc.get("output"))
        rate_damping = parse_aero_rate_damping(doc.get("aero"))
        aero = parse_aero_section(doc.get("aero"), fragment, base_dir=base_dir, progress=progress)
        flight = _wrap("[output]", FlightConfig, stops=stops, environment=environment, integrator=integrator,
                       rate_damping=rate_damping, **output)
    except (ValueError, FileNotFoundError) as exc:
        raise type(exc)(f"{source}: {exc}") from None
    return FlyConfig(fragment=fragment, aero=aero, initial=initial, flight=flight, source=source)


def load_fly_config(path, progress=None) -> FlyConfig:
    """Read and parse a fly TOML file (relative paths inside resolve against its folder)."""
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"configuration file not found: {p}")
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{p}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{p}: not a UTF-8 text file") from None
    return parse_fly_document(doc, base_dir=p.parent, source=str(p), progress=progress)
