"""A hazard study file: TOML -> :class:`HazardConfig` (:func:`load_hazard`, :func:`parse_hazard`).

Every refusal is a ``ValueError`` of one line that names the key path, dotted from the top of
the file (``source.wall_thickness_m: must be positive (m), got -0.01``; the array of shape tables
is indexed from 0: ``shapes[1].kind: ...``), or the row of the zones CSV
(``source.csv: zones.csv row 3: ...``). Unknown keys are refused with a did-you-mean
(:func:`fragmodel.schema.check_keys`). :func:`load_hazard` puts the file name in front.

Sections, their keys (units in the names; SI) and defaults
----------------------------------------------------------
``[source]`` (required), ``kind`` = ``"cylinder"`` | ``"zones"`` | ``"isotropic"``; the other
keys are the fields of :class:`fragmodel.hazard.source.CylinderSource`, ``ZoneSource`` or
``IsotropicSource`` by name:

* cylinder: ``inner_diameter_m``, ``wall_thickness_m``, ``length_m``, ``casing_density_kg_m3``,
  ``charge_density_kg_m3`` (required); ``explosive`` (a name of the explosives table,
  :data:`fragmodel.hazard.source.EXPLOSIVES`) and / or ``gurney_m_s`` (m/s) and ``mott_b``
  (Mott's B, lb^(1/2) in^(-7/6), Mott's units) overriding its constants;
  ``mott_beta`` = 0.5, ``axis`` = [0, 0, 1], ``height_m`` = 1.0 (of the item's centre above the
  ground), ``belt_half_width_deg`` = 15, ``taylor_deflection`` = true, ``detonation_speed_m_s``,
  ``tnt_equivalence`` (default: the explosive's);
* zones: ``csv`` (path, relative to the TOML file's directory; read and checked here, by
  :func:`fragmodel.hazard.source.read_zones_csv`), ``axis`` = [0, 0, 1], ``height_m`` = 1.0,
  ``net_explosive_weight_kg`` (optional: the policy distance needs it);
* isotropic (the validation source): ``n_fragments``, ``mass_kg``, ``speed_m_s`` (required),
  ``height_m`` = 0.0.

The source object is built while parsing (:meth:`HazardConfig.source_object`), so its physics
checks (a wall thicker than the radius, an unknown explosive, a missing Gurney constant) refuse
the file before anything runs.

``[[shapes]]`` (default: one ``example`` shape), each: ``kind`` = ``"example"`` (the bundled
fragment) | ``"chunky"`` | ``"plate"`` | ``"rod"`` (synthetic, with ``seed`` = 0) | ``"mesh"``
(``mesh`` = path relative to the TOML, ``length_unit`` = "m" | "cm" | "mm" | "in") |
``"catalogue"`` (``fragment_id`` and optionally ``aero_database_id``: a fragment and table stored in
the catalogue; only the catalogue flies it, ``fragcat hazard submit``);
``fraction`` = 1 (share of the members; the shares are normalised to sum to 1);
``density_kg_m3`` = 7800; ``table`` = "T.npz" (optional coefficient table; else built, see
[aero]); ``name`` (optional, unique; default from kind and seed or the mesh file).

``[aero]``: ``kind`` = ``"table"`` (default) | ``"none"`` | ``"constant_drag"``. table:
``mach`` = [0.01, 0.5, 0.8, 1.2, 2.0, 3.0, 4.5, 6.5, 9.0] (the values below 1.2 are extrapolated by
the table builder and flagged), ``step_deg`` = 15 (deg, the orientation grid),
``rate_damping`` = true. constant_drag: ``cd`` (on the presented area S/4, required).

``[flight]``: ``gravity`` = true, ``atmosphere`` = ``"standard"`` | ``"constant"``, ``ground`` =
true, ``time_s`` = 120 (safety stop, s), ``step`` = ``"scaled"`` | ``"fixed"``;
``lengths_per_step`` = 8.0, ``rad_per_step`` = 0.8, ``dt_max_s`` = 0.01 (scaled step);
``dt_s`` = 1e-5 (fixed step); ``angular_speed_deg_s`` = 0 (deg/s: a number, or [lo, hi] drawn
uniformly, about a random axis).

``[ensemble]``: ``n`` = 10000 members, ``seed`` = 1.

``[grid]``: ``r_min_m`` = 5, ``r_max_m`` = 5000, ``growth`` = 0.10 (ring edges
r_min (1 + growth)^k), ``sectors`` = 12 (azimuth sectors), ``inflight_band_deg`` = [-10, 10]
(elevation band of each range sphere counted in flight, deg).

``[criteria]``: ``set`` = ``"hazardous"`` | ``"injury"`` | ``"custom"`` (custom needs
``energy_j``); ``energy_j`` (J) and ``density_m2`` (per m^2) override the set's;
``presented_area_m2`` = 0.58; ``p_hit`` = 0.01 (the probability whose range is reported).

``[output]``: ``bootstrap`` = 200 (resamples of the members for the 95 % intervals; 0 = none).

For the isotropic validation source, ``aero.kind = "none"``, ``flight.gravity = false`` and
``flight.ground = false`` are the expected settings; with a cylinder or zones source they are
allowed but recorded in :attr:`HazardConfig.warnings` (they are not a hazard estimate).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fragmodel.schema import SchemaError, boolean, check_keys, integer, number, numbers

__all__ = [
    "HazardConfig",
    "SourceConfig",
    "ShapeConfig",
    "AeroConfig",
    "FlightConfig",
    "EnsembleConfig",
    "GridConfig",
    "CriteriaConfig",
    "OutputConfig",
    "parse_hazard",
    "load_hazard",
    "SECTIONS",
    "DEFAULT_MACH",
    "MAX_RINGS",
]

_WHERE = "hazard"
#: The file's top-level sections (``shapes`` is an array of tables).
SECTIONS = ("source", "shapes", "aero", "flight", "ensemble", "grid", "criteria", "output")
SOURCE_KINDS = ("cylinder", "zones", "isotropic")
SHAPE_KINDS = ("example", "chunky", "plate", "rod", "mesh", "catalogue")
AERO_KINDS = ("table", "none", "constant_drag")
#: Mach numbers of a built table; below 1.2 the table builder extrapolates (and says so).
DEFAULT_MACH = (0.01, 0.5, 0.8, 1.2, 2.0, 3.0, 4.5, 6.5, 9.0)
#: A grid with more rings than this is refused (the crossings are n x rings per quantity).
MAX_RINGS = 1000


def _fail(path: str, problem: str) -> SchemaError:
    return SchemaError(path, problem, _WHERE)


def _table(v: Any, path: str) -> dict:
    if not isinstance(v, dict):
        raise _fail(path, f"must be a table, got {v!r}")
    return v


def _given(s: dict, key: str) -> bool:
    """A key counts as given when present and not None (TOML has no null; a ``to_dict`` tree
    has None for unset optional values, so it parses back to the same configuration)."""
    return s.get(key) is not None


def _num(s: dict, key: str, path: str, default: Any = None, *, unit: str = "", gt=None, ge=None, lt=None,
         le=None, required: bool = False) -> Any:
    p = f"{path}.{key}"
    if not _given(s, key):
        if required:
            raise _fail(p, f"missing{f' ({unit})' if unit else ''}")
        return default
    return number(s[key], p, unit=unit, gt=gt, ge=ge, lt=lt, le=le, where=_WHERE)


def _int(s: dict, key: str, path: str, default: int, *, ge=None) -> int:
    if not _given(s, key):
        return default
    return integer(s[key], f"{path}.{key}", ge=ge, where=_WHERE)


def _bool(s: dict, key: str, path: str, default: bool) -> bool:
    if not _given(s, key):
        return default
    return boolean(s[key], f"{path}.{key}", where=_WHERE)


def _choice(s: dict, key: str, path: str, default: str, choices) -> str:
    from fragmodel.schema import did_you_mean

    p = f"{path}.{key}"
    v = s.get(key, default)
    if v is None:
        v = default
    if not isinstance(v, str) or v not in choices:
        hint = did_you_mean(v, choices) if isinstance(v, str) else ""
        hint = hint if hint.startswith("; did") else ""
        raise _fail(p, f"must be one of {list(choices)}, got {v!r}{hint}")
    return v


def _str(s: dict, key: str, path: str, default: str | None = None) -> str | None:
    if not _given(s, key):
        return default
    v = s[key]
    if not isinstance(v, str) or not v.strip():
        raise _fail(f"{path}.{key}", f"must be a non-empty string, got {v!r}")
    return v


def _file(s: dict, key: str, path: str, base_dir: Path | None, what: str) -> Path:
    """A path relative to the TOML file's directory, which must be an existing file."""
    raw = _str(s, key, path)
    assert raw is not None
    p = Path(raw).expanduser()
    if not p.is_absolute():
        p = (base_dir or Path(".")) / p
    p = p.resolve()
    if not p.exists():
        raise _fail(f"{path}.{key}", f"no such {what} file: {p}")
    if p.is_dir():
        raise _fail(f"{path}.{key}", f"is a directory, expected a {what} file: {p}")
    return p


def _vector3(s: dict, key: str, path: str, default: tuple) -> tuple[float, float, float]:
    if not _given(s, key):
        return default
    p = f"{path}.{key}"
    v = s[key]
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise _fail(p, f"must be a list of 3 numbers (a direction), got {v!r}")
    out = tuple(number(x, f"{p}[{i}]", where=_WHERE) for i, x in enumerate(v))
    if math.hypot(*out) == 0.0:
        raise _fail(p, "must not be the zero vector (a direction)")
    return (out[0], out[1], out[2])


# ----------------------------------------------------------------------------- sections

_CYLINDER_KEYS = ("kind", "inner_diameter_m", "wall_thickness_m", "length_m", "casing_density_kg_m3",
                  "charge_density_kg_m3", "explosive", "gurney_m_s", "mott_b", "mott_beta", "axis",
                  "height_m", "belt_half_width_deg", "taylor_deflection", "detonation_speed_m_s",
                  "tnt_equivalence")
_ZONES_KEYS = ("kind", "csv", "axis", "height_m", "net_explosive_weight_kg")
_ISOTROPIC_KEYS = ("kind", "n_fragments", "mass_kg", "speed_m_s", "height_m")
_SOURCE_KEYS = {"cylinder": _CYLINDER_KEYS, "zones": _ZONES_KEYS, "isotropic": _ISOTROPIC_KEYS}


@dataclass(frozen=True)
class SourceConfig:
    """``[source]``: the kind and the keyword arguments of its source class (defaults filled).

    Attributes
    ----------
    kind : "cylinder" | "zones" | "isotropic"
    params : dict, the constructor's keyword arguments by name (SI; ``axis`` a 3-tuple); for
        zones ``csv`` (resolved :class:`~pathlib.Path`), ``axis``, ``height_m``,
        ``net_explosive_weight_kg``
    zones : the zones read from the CSV at parse time (zones only; ``None`` otherwise)
    """

    kind: str
    params: dict
    zones: tuple | None = field(default=None, compare=False, repr=False)

    @property
    def height_m(self) -> float:
        """Height of the item's centre above the ground, m."""
        return float(self.params["height_m"])

    def build(self):
        """The source object (:mod:`fragmodel.hazard.source`); its ``ValueError`` names the key."""
        from fragmodel.hazard import source as S

        try:
            if self.kind == "cylinder":
                return S.CylinderSource(**self.params)
            if self.kind == "isotropic":
                return S.IsotropicSource(**self.params)
            zones = self.zones if self.zones is not None else _read_zones(self.params["csv"])
            kw = {k: v for k, v in self.params.items() if k != "csv"}
            return S.ZoneSource(list(zones), **kw)
        except ValueError as exc:
            raise ValueError(_source_message(str(exc), _SOURCE_KEYS[self.kind])) from None

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"kind": self.kind}
        for k, v in self.params.items():
            d[k] = str(v) if isinstance(v, Path) else (list(v) if isinstance(v, tuple) else v)
        return d


def _source_message(msg: str, keys) -> str:
    """A source class's message with the key path in front (unless it already names it)."""
    if msg.startswith("source.") or msg.startswith("source:") or msg.startswith("source "):
        return msg
    first = msg.split(":", 1)[0].split(" ", 1)[0]
    if first in keys:
        return f"source.{msg}"
    return f"source: {msg}"


def _read_zones(path: Path) -> tuple:
    from fragmodel.hazard.source import read_zones_csv

    try:
        zones = read_zones_csv(path)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"source.csv: {exc}") from None
    except OSError as exc:
        raise ValueError(f"source.csv: cannot read {path}: {exc}") from None
    return tuple(zones)


def _parse_source(s: Any, base_dir: Path | None) -> SourceConfig:
    if s is None:
        raise _fail("source", 'missing: a hazard study needs a [source] table (kind = "cylinder", '
                              '"zones" or "isotropic")')
    s = _table(s, "source")
    if "kind" not in s:
        raise _fail("source.kind", f"missing (one of {list(SOURCE_KINDS)})")
    kind = _choice(s, "kind", "source", "", SOURCE_KINDS)
    check_keys(s, _SOURCE_KEYS[kind], "source", _WHERE)
    P = "source"
    p: dict[str, Any] = {}
    zones = None
    if kind == "cylinder":
        for key, unit in (("inner_diameter_m", "m"), ("wall_thickness_m", "m"), ("length_m", "m"),
                          ("casing_density_kg_m3", "kg/m^3"), ("charge_density_kg_m3", "kg/m^3")):
            p[key] = _num(s, key, P, unit=unit, gt=0, required=True)
        p["explosive"] = _str(s, "explosive", P)
        p["gurney_m_s"] = _num(s, "gurney_m_s", P, unit="m/s", gt=0)
        p["mott_b"] = _num(s, "mott_b", P, gt=0)
        p["mott_beta"] = _num(s, "mott_beta", P, 0.5, gt=0)
        p["axis"] = _vector3(s, "axis", P, (0.0, 0.0, 1.0))
        p["height_m"] = _num(s, "height_m", P, 1.0, unit="m", ge=0)
        p["belt_half_width_deg"] = _num(s, "belt_half_width_deg", P, 15.0, unit="deg", gt=0, le=90)
        p["taylor_deflection"] = _bool(s, "taylor_deflection", P, True)
        p["detonation_speed_m_s"] = _num(s, "detonation_speed_m_s", P, unit="m/s", gt=0)
        p["tnt_equivalence"] = _num(s, "tnt_equivalence", P, gt=0)
    elif kind == "zones":
        if not _given(s, "csv"):
            raise _fail("source.csv", "missing (the zones CSV, relative to the TOML file)")
        p["csv"] = _file(s, "csv", P, base_dir, "zones CSV")
        p["axis"] = _vector3(s, "axis", P, (0.0, 0.0, 1.0))
        p["height_m"] = _num(s, "height_m", P, 1.0, unit="m", ge=0)
        p["net_explosive_weight_kg"] = _num(s, "net_explosive_weight_kg", P, unit="kg", gt=0)
        zones = _read_zones(p["csv"])
    else:
        p["n_fragments"] = _num(s, "n_fragments", P, unit="fragments", gt=0, required=True)
        p["mass_kg"] = _num(s, "mass_kg", P, unit="kg", gt=0, required=True)
        p["speed_m_s"] = _num(s, "speed_m_s", P, unit="m/s", gt=0, required=True)
        p["height_m"] = _num(s, "height_m", P, 0.0, unit="m", ge=0)
    return SourceConfig(kind, p, zones)


_SHAPE_KEYS = ("kind", "fraction", "seed", "mesh", "length_unit", "density_kg_m3", "table", "name",
               "fragment_id", "aero_database_id", "allow_implausible")


@dataclass(frozen=True)
class ShapeConfig:
    """One ``[[shapes]]`` table.

    Attributes
    ----------
    kind : "example" | "chunky" | "plate" | "rod" | "mesh" | "catalogue"
    name : str, unique among the shapes (the ``shape`` column of members.parquet)
    fraction : float, share of the members (the shapes' fractions sum to 1)
    seed : int or None, the synthetic shape's seed (chunky, plate, rod)
    mesh : Path or None (mesh); length_unit : str or None (mesh)
    density_kg_m3 : float, kg/m^3
    table : Path or None, a coefficient table file (else the table is built from [aero])
    fragment_id, aero_database_id : int or None, a catalogue fragment and (optionally) one of
        its coefficient tables (catalogue; flown by the catalogue's workers, which resolve them;
        without a table id the table is built from [aero] as for a mesh); its density is the
        stored fragment's
    allow_implausible : bool, accept a density (and a mesh's size and mass) outside the plausible
        ranges of :mod:`fragmodel.geometry.plausibility` (else refused as a likely unit slip)
    """

    kind: str
    name: str
    fraction: float
    seed: int | None = None
    mesh: Path | None = None
    length_unit: str | None = None
    density_kg_m3: float = 7800.0
    table: Path | None = None
    fragment_id: int | None = None
    aero_database_id: int | None = None
    allow_implausible: bool = False

    def to_dict(self) -> dict:
        d: dict[str, Any] = {"kind": self.kind, "name": self.name, "fraction": self.fraction}
        if self.allow_implausible:  # only when set: the studies stored before it keep their hash
            d["allow_implausible"] = True
        if self.kind == "catalogue":
            d["fragment_id"] = self.fragment_id
            d["aero_database_id"] = self.aero_database_id
            return d
        d["density_kg_m3"] = self.density_kg_m3
        if self.seed is not None:
            d["seed"] = self.seed
        if self.mesh is not None:
            d["mesh"] = str(self.mesh)
            d["length_unit"] = self.length_unit
        d["table"] = None if self.table is None else str(self.table)
        return d


def _parse_shapes(v: Any, base_dir: Path | None, aero_kind: str) -> tuple[ShapeConfig, ...]:
    from fragmodel.geometry.plausibility import MATERIALS, check_fragment
    from fragmodel.geometry.units import LENGTH_UNITS

    if v is None:
        return (ShapeConfig("example", "example", 1.0),)
    if isinstance(v, dict):
        raise _fail("shapes", "must be an array of tables ([[shapes]] in TOML), got a single table")
    if not isinstance(v, list) or not v:
        raise _fail("shapes", f"must be a non-empty array of tables ([[shapes]]), got {v!r}")
    raw = []
    for i, s in enumerate(v):
        P = f"shapes[{i}]"
        s = _table(s, P)
        check_keys(s, _SHAPE_KEYS, P, _WHERE)
        if "kind" not in s:
            raise _fail(f"{P}.kind", f"missing (one of {list(SHAPE_KINDS)})")
        kind = _choice(s, "kind", P, "", SHAPE_KINDS)
        fraction = _num(s, "fraction", P, 1.0, gt=0)
        seed = None
        if kind in ("chunky", "plate", "rod"):
            seed = _int(s, "seed", P, 0, ge=0)
        elif _given(s, "seed"):
            raise _fail(f"{P}.seed", f"applies to the synthetic kinds chunky, plate, rod (kind is {kind!r})")
        mesh = unit = None
        frag_id = table_id = None
        if kind == "catalogue":
            if not _given(s, "fragment_id"):
                raise _fail(f"{P}.fragment_id", "missing (the catalogue fragment's id)")
            frag_id = _int(s, "fragment_id", P, 0, ge=1)
            if _given(s, "aero_database_id"):
                if aero_kind != "table":
                    raise _fail(f"{P}.aero_database_id",
                                f"applies to aero.kind = 'table' only (it is {aero_kind!r})")
                table_id = _int(s, "aero_database_id", P, 0, ge=1)
            for key in ("density_kg_m3", "table"):
                if _given(s, key):
                    raise _fail(f"{P}.{key}", "does not apply to a catalogue fragment (its density is "
                                "stored with it; its table is aero_database_id)")
        else:
            for key in ("fragment_id", "aero_database_id"):
                if _given(s, key):
                    raise _fail(f"{P}.{key}", f"applies to kind 'catalogue' only (kind is {kind!r})")
        if kind == "mesh":
            if not _given(s, "mesh"):
                raise _fail(f"{P}.mesh", "missing (the mesh file, relative to the TOML file)")
            mesh = _file(s, "mesh", P, base_dir, "mesh")
            if not _given(s, "length_unit"):
                raise _fail(f"{P}.length_unit",
                            f"missing (the mesh file's unit, one of {list(LENGTH_UNITS)})")
            unit = _choice(s, "length_unit", P, "", tuple(LENGTH_UNITS))
        else:
            for key in ("mesh", "length_unit"):
                if _given(s, key):
                    raise _fail(f"{P}.{key}", f"applies to kind 'mesh' only (kind is {kind!r})")
        density = _num(s, "density_kg_m3", P, MATERIALS["steel"], unit="kg/m^3", gt=0)
        allow = _bool(s, "allow_implausible", P, False)
        try:
            check_fragment(density_kg_m3=density, allow_implausible=allow)
        except ValueError as exc:
            raise _fail(f"{P}.density_kg_m3", str(exc)) from None
        table = None
        if _given(s, "table"):
            if aero_kind != "table":
                raise _fail(f"{P}.table", f"applies to aero.kind = 'table' only (it is {aero_kind!r})")
            table = _file(s, "table", P, base_dir, "coefficient table")
        name = _str(s, "name", P)
        raw.append((kind, name, fraction, seed, mesh, unit, density, table, frag_id, table_id, allow))
    total = sum(r[2] for r in raw)
    names: list[str] = []
    for i, r in enumerate(raw):
        if r[1] is not None and r[1] in [x[1] for x in raw[:i]]:
            raise _fail(f"shapes[{i}].name", f"{r[1]!r} is already the name of another shape")
    explicit = {r[1] for r in raw if r[1] is not None}
    out = []
    for kind, name, fraction, seed, mesh, unit, density, table, frag_id, table_id, allow in raw:
        if name is None:
            base = (kind if kind == "example" else mesh.stem if mesh is not None
                    else f"fragment-{frag_id}" if kind == "catalogue" else f"{kind}-{seed}")
            name = base
            k = 2
            while name in explicit or name in names:
                name = f"{base}-{k}"
                k += 1
        names.append(name)
        out.append(ShapeConfig(kind, name, fraction / total, seed, mesh, unit, density, table, frag_id,
                               table_id, allow))
    return tuple(out)


@dataclass(frozen=True)
class AeroConfig:
    """``[aero]``: how the shapes' aerodynamic loads are modelled.

    Attributes
    ----------
    kind : "table" (coefficient tables, built for each shape unless it gives ``table``) |
        "none" (vacuum) | "constant_drag"
    mach : tuple of float, the Mach numbers of a built table (table)
    step_deg : float, deg, orientation grid step of a built table (table)
    rate_damping : bool (table)
    cd : float or None, drag coefficient on the presented area S/4 (constant_drag)
    """

    kind: str = "table"
    mach: tuple[float, ...] = DEFAULT_MACH
    step_deg: float = 15.0
    rate_damping: bool = True
    cd: float | None = None

    def to_dict(self) -> dict:
        if self.kind == "table":
            return {"kind": "table", "mach": list(self.mach), "step_deg": self.step_deg,
                    "rate_damping": self.rate_damping}
        if self.kind == "constant_drag":
            return {"kind": "constant_drag", "cd": self.cd}
        return {"kind": "none"}


_AERO_KEYS = {"table": ("kind", "mach", "step_deg", "rate_damping"),
              "constant_drag": ("kind", "cd"), "none": ("kind",)}


def _parse_aero(v: Any) -> AeroConfig:
    s = _table({} if v is None else v, "aero")
    kind = _choice(s, "kind", "aero", "table", AERO_KINDS)
    for key in s:
        if key not in _AERO_KEYS[kind] and any(key in keys for keys in _AERO_KEYS.values()):
            raise _fail(f"aero.{key}", f"does not apply to kind {kind!r} (its keys: "
                                       f"{', '.join(_AERO_KEYS[kind])})")
    check_keys(s, _AERO_KEYS[kind], "aero", _WHERE)
    if kind == "table":
        mach: tuple[float, ...] = DEFAULT_MACH
        if _given(s, "mach"):
            mach = tuple(numbers(s["mach"], "aero.mach", gt=0, increasing=True, nonempty=True, where=_WHERE))
        return AeroConfig("table", mach, _num(s, "step_deg", "aero", 15.0, unit="deg", gt=0, le=90),
                          _bool(s, "rate_damping", "aero", True))
    if kind == "constant_drag":
        return AeroConfig("constant_drag", cd=_num(s, "cd", "aero", gt=0, required=True))
    return AeroConfig("none")


_FLIGHT_KEYS = ("gravity", "atmosphere", "ground", "time_s", "step", "lengths_per_step", "rad_per_step",
                "dt_max_s", "dt_s", "angular_speed_deg_s")


@dataclass(frozen=True)
class FlightConfig:
    """``[flight]``: the environment, the stop and the integration step of every flight.

    Attributes
    ----------
    gravity : bool; atmosphere : "standard" | "constant"; ground : bool (stop on the ground)
    time_s : float, s, safety stop
    step : "scaled" (dt from the fragment's length, turn and ``dt_max_s``) | "fixed" (``dt_s``)
    lengths_per_step : float, characteristic lengths flown per step (scaled)
    rad_per_step : float, rad turned per step (scaled)
    dt_max_s : float, s, largest step (scaled)
    dt_s : float, s, the step (fixed)
    angular_speed_deg_s : (lo, hi) deg/s, initial angular speed drawn uniformly in [lo, hi]
        about a random axis (lo == hi: that speed)
    """

    gravity: bool = True
    atmosphere: str = "standard"
    ground: bool = True
    time_s: float = 120.0
    step: str = "scaled"
    lengths_per_step: float = 8.0
    rad_per_step: float = 0.8
    dt_max_s: float = 0.01
    dt_s: float = 1e-5
    angular_speed_deg_s: tuple[float, float] = (0.0, 0.0)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        lo, hi = self.angular_speed_deg_s
        d["angular_speed_deg_s"] = lo if lo == hi else [lo, hi]
        return d


def _parse_flight(v: Any) -> FlightConfig:
    s = _table({} if v is None else v, "flight")
    check_keys(s, _FLIGHT_KEYS, "flight", _WHERE)
    P = "flight"
    w = s.get("angular_speed_deg_s", 0.0)
    if isinstance(w, list | tuple):
        if len(w) != 2:
            raise _fail(f"{P}.angular_speed_deg_s", f"must be a number or [lo, hi] (deg/s), got {w!r}")
        lo = number(w[0], f"{P}.angular_speed_deg_s[0]", unit="deg/s", ge=0, where=_WHERE)
        hi = number(w[1], f"{P}.angular_speed_deg_s[1]", unit="deg/s", ge=0, where=_WHERE)
        if hi < lo:
            raise _fail(f"{P}.angular_speed_deg_s", f"[lo, hi] needs lo <= hi, got {list(w)!r}")
        spin = (lo, hi)
    else:
        x = number(w, f"{P}.angular_speed_deg_s", unit="deg/s", ge=0, where=_WHERE)
        spin = (x, x)
    return FlightConfig(
        gravity=_bool(s, "gravity", P, True),
        atmosphere=_choice(s, "atmosphere", P, "standard", ("standard", "constant")),
        ground=_bool(s, "ground", P, True),
        time_s=_num(s, "time_s", P, 120.0, unit="s", gt=0),
        step=_choice(s, "step", P, "scaled", ("scaled", "fixed")),
        lengths_per_step=_num(s, "lengths_per_step", P, 8.0, gt=0),
        rad_per_step=_num(s, "rad_per_step", P, 0.8, unit="rad", gt=0),
        dt_max_s=_num(s, "dt_max_s", P, 0.01, unit="s", gt=0),
        dt_s=_num(s, "dt_s", P, 1e-5, unit="s", gt=0),
        angular_speed_deg_s=spin,
    )


@dataclass(frozen=True)
class EnsembleConfig:
    """``[ensemble]``: ``n`` members (>= 1), root ``seed`` (>= 0; member i draws from
    ``SeedSequence(seed, spawn_key=(i,))``)."""

    n: int = 10000
    seed: int = 1

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _parse_ensemble(v: Any) -> EnsembleConfig:
    s = _table({} if v is None else v, "ensemble")
    check_keys(s, ("n", "seed"), "ensemble", _WHERE)
    return EnsembleConfig(_int(s, "n", "ensemble", 10000, ge=1), _int(s, "seed", "ensemble", 1, ge=0))


@dataclass(frozen=True)
class GridConfig:
    """``[grid]``: the polar grid of rings (log-spaced, edges ``r_min_m (1 + growth)^k`` up to the
    first >= ``r_max_m``) and ``sectors`` azimuth sectors; ``inflight_band_deg`` is the elevation
    band (deg) of each range sphere whose crossings count in flight."""

    r_min_m: float = 5.0
    r_max_m: float = 5000.0
    growth: float = 0.10
    sectors: int = 12
    inflight_band_deg: tuple[float, float] = (-10.0, 10.0)

    @property
    def n_rings(self) -> int:
        """Rings of the grid (edges up to the first >= r_max_m)."""
        return max(1, math.ceil(math.log(self.r_max_m / self.r_min_m) / math.log1p(self.growth) - 1e-9))

    def polar_grid(self):
        """The :class:`fragmodel.hazard.grid.PolarGrid`."""
        from fragmodel.hazard.grid import PolarGrid

        return PolarGrid(r_min_m=self.r_min_m, r_max_m=self.r_max_m, growth=self.growth,
                         n_sectors=self.sectors, inflight_band_deg=tuple(self.inflight_band_deg))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["inflight_band_deg"] = list(self.inflight_band_deg)
        return d


def _parse_grid(v: Any) -> GridConfig:
    s = _table({} if v is None else v, "grid")
    check_keys(s, ("r_min_m", "r_max_m", "growth", "sectors", "inflight_band_deg"), "grid", _WHERE)
    P = "grid"
    r_min = _num(s, "r_min_m", P, 5.0, unit="m", gt=0)
    r_max = _num(s, "r_max_m", P, 5000.0, unit="m", gt=0)
    if r_max <= r_min:
        raise _fail(f"{P}.r_max_m", f"must be above r_min_m ({r_min:g} m), got {r_max!r}")
    growth = _num(s, "growth", P, 0.10, gt=0)
    sectors = _int(s, "sectors", P, 12, ge=1)
    band = (-10.0, 10.0)
    if _given(s, "inflight_band_deg"):
        b = s["inflight_band_deg"]
        bp = f"{P}.inflight_band_deg"
        if not isinstance(b, list | tuple) or len(b) != 2:
            raise _fail(bp, f"must be [lo, hi] (deg of elevation), got {b!r}")
        lo = number(b[0], f"{bp}[0]", unit="deg", ge=-90, le=90, where=_WHERE)
        hi = number(b[1], f"{bp}[1]", unit="deg", ge=-90, le=90, where=_WHERE)
        if hi <= lo:
            raise _fail(bp, f"[lo, hi] needs lo < hi, got {list(b)!r}")
        band = (lo, hi)
    g = GridConfig(r_min, r_max, growth, sectors, band)
    if g.n_rings > MAX_RINGS:
        raise _fail(f"{P}.growth", f"{growth!r} gives {g.n_rings} rings from {r_min:g} m to {r_max:g} m; "
                                   f"at most {MAX_RINGS} (raise growth or narrow the range)")
    return g


@dataclass(frozen=True)
class CriteriaConfig:
    """``[criteria]``: ``set`` ("hazardous": 58 ft lbf = 78.64 J and 1 per 600 ft^2 = 1/55.74 m^2;
    "injury": 11 ft lbf = 14.91 J; "custom": ``energy_j`` required); ``energy_j`` (J) and
    ``density_m2`` (m^-2) override the set's (None: the set's); ``presented_area_m2`` (m^2, of a
    person); ``p_hit``, the probability of being hit whose range is reported."""

    set: str = "hazardous"
    energy_j: float | None = None
    density_m2: float | None = None
    presented_area_m2: float = 0.58
    p_hit: float = 0.01

    def criteria_object(self):
        """The :class:`fragmodel.hazard.criteria.Criteria`."""
        from fragmodel.hazard.criteria import criteria

        try:
            return criteria(self.set, energy_j=self.energy_j, density_m2=self.density_m2,
                            presented_area_m2=self.presented_area_m2)
        except (ValueError, TypeError) as exc:
            msg = str(exc)
            raise ValueError(msg if msg.startswith("criteria") else f"criteria: {msg}") from None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _parse_criteria(v: Any) -> CriteriaConfig:
    s = _table({} if v is None else v, "criteria")
    check_keys(s, ("set", "energy_j", "density_m2", "presented_area_m2", "p_hit"), "criteria", _WHERE)
    P = "criteria"
    name = _choice(s, "set", P, "hazardous", ("hazardous", "injury", "custom"))
    energy = _num(s, "energy_j", P, unit="J", gt=0)
    if name == "custom" and energy is None:
        raise _fail(f"{P}.energy_j", 'missing: set = "custom" needs the energy threshold (J)')
    return CriteriaConfig(
        set=name,
        energy_j=energy,
        density_m2=_num(s, "density_m2", P, unit="m^-2", gt=0),
        presented_area_m2=_num(s, "presented_area_m2", P, 0.58, unit="m^2", gt=0),
        p_hit=_num(s, "p_hit", P, 0.01, gt=0, lt=1),
    )


@dataclass(frozen=True)
class OutputConfig:
    """``[output]``: ``bootstrap`` resamples of the members for the 95 % intervals (0: none;
    otherwise at least 10)."""

    bootstrap: int = 200

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _parse_output(v: Any) -> OutputConfig:
    s = _table({} if v is None else v, "output")
    check_keys(s, ("bootstrap",), "output", _WHERE)
    b = s.get("bootstrap", 200)
    if b is False:
        b = 0
    n = integer(b, "output.bootstrap", ge=0, where=_WHERE)
    if 0 < n < 10:
        raise _fail("output.bootstrap", f"needs at least 10 resamples (or 0 for none), got {n}")
    return OutputConfig(n)


# ----------------------------------------------------------------------------- the file


@dataclass(frozen=True)
class HazardConfig:
    """A parsed hazard study file (see the module docstring for the keys, units and defaults).

    Attributes
    ----------
    source : SourceConfig
    shapes : tuple of ShapeConfig (fractions normalised to sum to 1)
    aero : AeroConfig; flight : FlightConfig; ensemble : EnsembleConfig; grid : GridConfig;
    criteria : CriteriaConfig; output : OutputConfig
    path : str or None, the TOML file (for messages and the report)
    base_dir : Path or None, the TOML file's directory (the paths above are already resolved
        against it; kept for the run)
    warnings : tuple of str, settings that make the study something other than a hazard
        estimate (vacuum or no ground with a real source); the run adds them to its warnings
    """

    source: SourceConfig
    shapes: tuple[ShapeConfig, ...] = (ShapeConfig("example", "example", 1.0),)
    aero: AeroConfig = AeroConfig()
    flight: FlightConfig = FlightConfig()
    ensemble: EnsembleConfig = EnsembleConfig()
    grid: GridConfig = GridConfig()
    criteria: CriteriaConfig = CriteriaConfig()
    output: OutputConfig = OutputConfig()
    path: str | None = field(default=None, compare=False)
    base_dir: Path | None = field(default=None, compare=False)
    warnings: tuple[str, ...] = field(default=(), compare=False)

    def source_object(self):
        """The :mod:`fragmodel.hazard.source` object of ``[source]`` (built anew on each call)."""
        return self.source.build()

    def grid_object(self):
        """The :class:`fragmodel.hazard.grid.PolarGrid` of ``[grid]``."""
        return self.grid.polar_grid()

    def criteria_object(self):
        """The :class:`fragmodel.hazard.criteria.Criteria` of ``[criteria]``."""
        return self.criteria.criteria_object()

    def with_overrides(self, *, n: int | None = None, seed: int | None = None) -> HazardConfig:
        """This configuration with ``ensemble.n`` and / or ``ensemble.seed`` replaced (the
        command line's ``--n`` and ``--seed``), checked like the file's values."""
        ens = self.ensemble
        if n is not None:
            ens = dataclasses.replace(ens, n=integer(n, "--n", ge=1, where=_WHERE))
        if seed is not None:
            ens = dataclasses.replace(ens, seed=integer(seed, "--seed", ge=0, where=_WHERE))
        return dataclasses.replace(self, ensemble=ens)

    def to_dict(self) -> dict:
        """The canonical tree: every section with its defaults filled (paths absolute; unset
        optional values None). ``parse_hazard(cfg.to_dict(), None)`` gives ``cfg`` again."""
        return {
            "source": self.source.to_dict(),
            "shapes": [s.to_dict() for s in self.shapes],
            "aero": self.aero.to_dict(),
            "flight": self.flight.to_dict(),
            "ensemble": self.ensemble.to_dict(),
            "grid": self.grid.to_dict(),
            "criteria": self.criteria.to_dict(),
            "output": self.output.to_dict(),
        }


def _config_warnings(src: SourceConfig, aero: AeroConfig, flight: FlightConfig) -> tuple[str, ...]:
    if src.kind == "isotropic":
        return ()
    out = []
    if aero.kind == "none":
        out.append(f"aero.kind = 'none' with a {src.kind} source: the fragments fly in vacuum, so the "
                   "distances are upper bounds, not a hazard estimate")
    if not flight.gravity:
        out.append(f"flight.gravity = false with a {src.kind} source: a validation setting, not a hazard "
                   "estimate")
    if not flight.ground:
        out.append(f"flight.ground = false with a {src.kind} source: no fragment lands, so there are no "
                   "ground densities")
    return tuple(out)


def parse_hazard(tree: dict, base_dir: Path | None = None, *, path: str | None = None) -> HazardConfig:
    """Parse a hazard study document (the TOML file's dict, or a :meth:`HazardConfig.to_dict`
    tree) into a :class:`HazardConfig`.

    Parameters
    ----------
    tree : dict
    base_dir : directory that relative paths (zones CSV, meshes, tables) are taken from
        (default: the working directory)
    path : the file's name, recorded in :attr:`HazardConfig.path` (no effect on parsing)

    Raises
    ------
    ValueError (a :class:`fragmodel.schema.SchemaError` for the file's own checks) of one line
    naming the key path; the source's physics checks (:meth:`HazardConfig.source_object`), the
    zones CSV's rows, the criteria and the grid are checked here too.
    """
    base_dir = None if base_dir is None else Path(base_dir)
    if not isinstance(tree, dict):
        raise _fail("", "a hazard study file must be a TOML table")
    check_keys(tree, SECTIONS, "", _WHERE)
    source = _parse_source(tree.get("source"), base_dir)
    aero = _parse_aero(tree.get("aero"))
    shapes = _parse_shapes(tree.get("shapes"), base_dir, aero.kind)
    flight = _parse_flight(tree.get("flight"))
    cfg = HazardConfig(
        source=source,
        shapes=shapes,
        aero=aero,
        flight=flight,
        ensemble=_parse_ensemble(tree.get("ensemble")),
        grid=_parse_grid(tree.get("grid")),
        criteria=_parse_criteria(tree.get("criteria")),
        output=_parse_output(tree.get("output")),
        path=path,
        base_dir=base_dir,
        warnings=_config_warnings(source, aero, flight),
    )
    # the physics checks of the science objects, before anything runs
    cfg.source_object()
    cfg.criteria_object()
    try:
        cfg.grid_object()
    except (ValueError, TypeError) as exc:
        msg = str(exc)
        raise ValueError(msg if msg.startswith("grid") else f"grid: {msg}") from None
    return cfg


def load_hazard(path) -> HazardConfig:
    """Read and parse a hazard study TOML file; errors are ``"<file>: <key path>: <problem>"``."""
    from fragmodel.tomlfile import read_toml_file

    path = Path(path)
    doc = read_toml_file(path, "hazard study")
    try:
        return parse_hazard(doc, path.parent, path=str(path))
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
