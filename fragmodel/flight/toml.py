"""The ``fragmodel fly`` configuration file (TOML) and its section parsers.

Sections: ``[fragment]``, ``[aero]``, ``[initial]``, ``[stop]``, ``[environment]``,
``[integrator]``, ``[output]``. Each section has a parser of its own (``parse_*_section``) that
the ensemble study format reuses; errors are ``ValueError`` naming the section and the key
(``[aero] cd: must be non-negative, got -1``), unknown keys are refused with a did-you-mean.
Units are in the key names. ``[initial]``, ``[stop]``, ``[environment]``, ``[integrator]`` (with
``[integrator.control]``) and ``[output]`` are sections of the ensemble tree and are decoded by
its codec (:mod:`fragmodel.schema`), as the API body and the stored spec are; ``[fragment]`` and
``[aero]`` describe objects the tree only refers to and keep their parsers here, on the codec's
value checks.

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

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fragmodel import schema
from fragmodel.aero.moments import MOMENT_CENTER_RTOL, moments_about_center_of_mass, table_for_fragment
from fragmodel.flight import (
    ConstantDrag,
    EnvironmentConfig,
    FlightConfig,
    IntegratorConfig,
    NoAero,
    StopConditions,
)
from fragmodel.flight.state import InitialState

if TYPE_CHECKING:  # fragmodel.geometry is imported where a [fragment] is parsed (trimesh is slow to load)
    from fragmodel.aero.analytic import ConstantDrag, NoAero
    from fragmodel.aero.table import CoefficientTable
    from fragmodel.geometry import Fragment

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
                  "inertia_kg_m2", "inertia_g_cm2", "characteristic_length_m", "material",
                  "allow_implausible")
_AERO_KEYS = {
    "newtonian": ("method", "mach", "step_deg", "symmetry", "options", "rate_damping", "reference_area_m2",
                  "reference_length_m"),
    "table": ("method", "table", "rate_damping", "mach", "reference_area_m2", "reference_length_m"),
    "constant": ("method", "cd", "reference_area_m2"),
    "none": ("method",),
}


# ----------------------------------------------------------------------------- helpers
# Values are checked by the schema codec (fragmodel.schema): one number check, one key check with
# a did-you-mean, for the TOML tables, the API body and the stored spec alike. These wrappers
# only turn the codec's tree path into the file's table and key ("[stop] speed_m_s").

def _err(where: str, message: str) -> ValueError:
    return ValueError(f"{where}: {message}")


def _in_table(name: str, fn, *args, **kwargs):
    """Call a codec checker with ``path`` = the key; a SchemaError becomes ``[name] key: ...``."""
    try:
        return fn(*args, **kwargs)
    except schema.SchemaError as exc:
        raise _err(f"[{name}] {exc.path}" if exc.path else f"[{name}]", exc.problem) from None


def _check_keys(section: dict, allowed, name: str) -> None:
    _in_table(name, schema.check_keys, section, allowed, "")


def _table(section, name: str, required: bool = False) -> dict:
    if section is None:
        if required:
            raise _err(f"[{name}]", "missing section")
        return {}
    if not isinstance(section, dict):
        raise _err(f"[{name}]", f"must be a table, got {type(section).__name__}")
    return section


def _number(section: dict, key: str, name: str, *, default=None, positive=False, nonneg=False,
            required=False):
    if key not in section:
        if required:
            raise _err(f"[{name}] {key}", "missing")
        return default
    return _in_table(name, schema.number, section[key], key, gt=0 if positive else None,
                     ge=0 if nonneg else None)


def _bool(section: dict, key: str, name: str, default: bool = False) -> bool:
    return _in_table(name, schema.boolean, section.get(key, default), key)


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


def toml_error(exc: schema.SchemaError, top: str = "top level", prefix: str = "") -> ValueError:
    """A codec error as the TOML file names it: ``[stop] speed_m_s: must be positive (m/s), got -1``;
    a top-level key of the tree is in table ``[top]``; ``prefix`` ("ensemble.") for a section
    spelled inside ``[ensemble]``."""
    loc = schema.toml_location(exc.path, top)
    if prefix and not loc.startswith(f"[{top}]"):
        loc = f"[{prefix}{loc[1:]}"
    return _err(loc, exc.problem)


def decode_fly_section(name: str, section, require=()) -> dict:
    """A fly section (``initial``, ``stop``, ``environment``, ``integrator``, ``output``) through
    the codec -> its canonical table; errors name the table and the key."""
    if name in ("initial", "stop"):
        _table(section, name, required=True)
    try:
        return schema.decode_section(name, schema.MISSING if section is None else section, name,
                                     where=f"[{name}]", require=require)
    except schema.SchemaError as exc:
        raise toml_error(exc) from None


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

    A mesh or mass-property fragment outside the plausible ranges of
    :mod:`fragmodel.geometry.plausibility` (a unit slip, usually) is refused unless
    ``allow_implausible = true``; ``material`` (a name of its table) checks ``density_kg_m3``.
    """
    from fragmodel.geometry import Fragment, example_fragment
    from fragmodel.geometry.plausibility import check_fragment

    name = "fragment"
    s = dict(_table(section, name, required=True))  # a copy: the two checks' keys are popped below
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
    allow = s.pop("allow_implausible", False)
    if not isinstance(allow, bool):
        raise _err("[fragment] allow_implausible", f"must be true or false, got {allow!r}")
    material = s.pop("material", None)
    if material is not None and (mode != "mesh" or not isinstance(material, str)):
        raise _err("[fragment] material", "a material name (string) goes with mesh and density_kg_m3 only")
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
        frag = _wrap("[fragment] mesh", Fragment.from_mesh_file, path, unit, density, name=label)
        _wrap("[fragment] mesh", check_fragment, mass_kg=frag.mass.mass_kg,
              characteristic_length_m=frag.mass.characteristic_length_m, density_kg_m3=density,
              material=material, length_unit=unit, allow_implausible=allow)
        return frag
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
    _wrap("[fragment]", check_fragment, mass_kg=mass, characteristic_length_m=length, allow_implausible=allow)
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
    method = _in_table(name, schema.decode_value, schema.Field("method", "choice", choices=AERO_METHODS),
                       s.get("method"), "method")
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
    ``angular_velocity_body_deg_s`` (body axes, default zero). Decoded by the schema codec
    (``initial`` of the ensemble tree).
    """
    c = decode_fly_section("initial", section, require=("velocity_m_s",))
    return _wrap("[initial]", schema.initial_state, c)


def parse_stop_section(section) -> StopConditions:
    """``[stop]`` -> :class:`StopConditions` (``horizontal_speed_m_s``, ``speed_m_s``,
    ``distance_m``, ``ground``, ``time_s``; any combination, at least one)."""
    return _wrap("[stop]", schema.stop_conditions, decode_fly_section("stop", section))


def parse_environment_section(section) -> EnvironmentConfig:
    """``[environment]`` -> :class:`EnvironmentConfig` (``atmosphere`` "constant"/"standard",
    ``temperature_k``, ``pressure_pa``, ``gas_constant_j_kg_k``, ``gamma``, ``start_altitude_m``,
    ``gravity``, ``wind_m_s``)."""
    return _wrap("[environment]", schema.environment_config, decode_fly_section("environment", section))


def parse_integrator_section(section) -> IntegratorConfig:
    """``[integrator]`` -> :class:`IntegratorConfig` (``method`` "rk4"/"adaptive", ``dt_s``,
    ``rtol``, ``atol`` (a number or a table with keys position_m, velocity_m_s, quaternion,
    omega_rad_s), ``dt_max_s``, ``dt_first_s``, ``max_steps``, and the table ``[integrator.control]``
    of :class:`StepControl`)."""
    return _wrap("[integrator]", schema.integrator_config, decode_fly_section("integrator", section))


def parse_output_section(section) -> dict:
    """``[output]`` -> ``{"drift_stations_m": tuple, "history_every": int}``.

    ``drift_stations_m`` (list, m) or ``drift_station_every_m`` with ``drift_station_to_m``
    (stations every so many metres up to a distance, as the report's every 20 m); ``history_every``
    (record every k-th step; 0 = none).
    """
    c = decode_fly_section("output", section)
    return {"drift_stations_m": tuple(c["drift_stations_m"]), "history_every": c["history_every"]}


# ----------------------------------------------------------------------------- the whole file

@dataclass
class FlyConfig:
    """A parsed ``fragmodel fly`` file: the fragment, its aerodynamics, the initial state and the
    flight configuration."""

    fragment: Fragment
    aero: CoefficientTable | ConstantDrag | NoAero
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
