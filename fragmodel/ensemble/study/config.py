"""Parsing of a study file (:func:`load_study`, :func:`parse_study` -> :class:`StudyConfig`).

Study file = the ``fly`` TOML format (sections ``[fragment]``, ``[aero]``, ``[initial]``,
``[stop]``, ``[environment]``, ``[integrator]``, parsed by :mod:`fragmodel.flight.toml`) plus
two tables of its own, parsed here:

``[ensemble]``
    The ensemble tree of :mod:`fragmodel.schema` (decoded by its codec, as the API body and the
    stored spec are): ``n`` (members per case), ``seed`` (root seed), ``attitude = "uniform" |
    "fixed"`` (fixed uses the ``[initial]`` attitude), ``angular_speed_deg_s`` (a number or a
    distribution table, see :mod:`fragmodel.ensemble.distributions`; random axis; omitted = the
    ``[initial]`` angular velocity), ``speed_sigma_m_s``, ``direction_cone_deg``, ``scale`` (size
    factor). The fly sections may also be spelled inside it (``[ensemble.stop]`` is ``[stop]``;
    giving both is an error). ``label`` is not taken: the study names its cases.
``[analyses]``
    ``orientation`` (bool), ``tumbling`` (bool), ``drift_stations_m`` (list, m),
    ``bootstrap`` (resamples, or ``false``; or a table ``{resamples, confidence, seed}``),
    ``history_points`` (points kept per plotted trajectory), ``trajectories_plotted``;
    ``[analyses.spin]`` ``speeds_deg_s = [...]`` (optional ``n``);
    ``[analyses.size]`` ``lengths_m = [...]``, ``stop_distance_m`` (optional ``n``).

A study without ``[analyses]`` runs the orientation ensemble only; a study with only
``orientation = true`` runs just that ensemble.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fragmodel import schema
from fragmodel.ensemble.distributions import Distribution
from fragmodel.flight.toml import FLY_SECTIONS  # the fly format's sections, reused

if TYPE_CHECKING:
    from fragmodel.geometry import Fragment

__all__ = ["StudyConfig", "load_study", "parse_study", "FLY_SECTIONS"]

_ANALYSES_KEYS = (
    "orientation",
    "tumbling",
    "drift_stations_m",
    "bootstrap",
    "history_points",
    "trajectories_plotted",
    "spin",
    "size",
)


@dataclass
class StudyConfig:
    """A parsed study file.

    Attributes
    ----------
    source : str, the file (for messages)
    fragment : fragmodel.geometry.Fragment
    aero_builder : callable() -> aerodynamic model (the table is built inside the run, so its
        time counts in the runtime)
    aero_description : dict, the [aero] section as given
    base : EnsembleSpec template (aero set when run), config without drift stations / history
    orientation, tumbling : bool
    drift_stations_m : tuple of float, m
    spin_speeds_deg_s : list of float or None; spin_n : int
    size_lengths_m : list of float or None; size_stop_distance_m : float; size_n : int
    bootstrap : dict or None (resamples, confidence, seed)
    history_points : int; trajectories_plotted : int
    history_every : int, [output] history_every (0 = chosen from history_points)
    raw : dict, the whole TOML document (recorded in the outputs)
    """

    source: str
    fragment: Fragment
    aero_builder: Callable[..., Any]
    aero_description: dict
    base: dict
    orientation: bool = True
    tumbling: bool = False
    drift_stations_m: tuple = (20.0, 40.0, 60.0, 80.0, 100.0)
    spin_speeds_deg_s: list | None = None
    spin_n: int = 0
    size_lengths_m: list | None = None
    size_stop_distance_m: float = 25.0
    size_n: int = 0
    bootstrap: dict | None = field(default_factory=lambda: {"resamples": 1000, "confidence": 0.95, "seed": 0})
    history_points: int = 400
    history_every: int = 0
    trajectories_plotted: int = 100
    raw: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- parsing
# Values are checked by the schema codec (fragmodel.schema): [ensemble] is decoded as the
# ensemble tree, [analyses] with the codec's number/key checkers.


def _err(source: str, where: str, msg: str) -> ValueError:
    return ValueError(f"{source}: {where}: {msg}")


def _checked(source: str, where: str, fn, *args, **kwargs):
    """A codec checker; its SchemaError becomes ``source: where: problem``."""
    try:
        return fn(*args, **kwargs)
    except schema.SchemaError as exc:
        raise _err(source, f"{where}{exc.path}" if exc.path else where, exc.problem) from None


def _number(v, source, where, positive=False, nonneg=False, integer=False):
    check = schema.integer if integer else schema.number
    return _checked(source, where, check, v, "", gt=0 if positive else None, ge=0 if nonneg else None)


def _number_list(v, source, where, positive=False, nonneg=False, increasing=False) -> list:
    return _checked(source, where, schema.numbers, v, "", gt=0 if positive else None,
                    ge=0 if nonneg else None, increasing=increasing, nonempty=True)


def _unknown(section: dict, allowed, source: str, where: str) -> None:
    try:
        schema.check_keys(section, allowed, "")
    except schema.SchemaError as exc:
        raise _err(source, f"{where} {exc.path}", exc.problem) from None


def _bool(v, source, where) -> bool:
    return _checked(source, where, schema.boolean, v, "")


def _parse_flight_sections(doc: dict, base_dir: Path, source: str) -> dict:
    """``[fragment]`` and ``[aero]`` through :mod:`fragmodel.flight.toml`'s parsers."""
    from fragmodel.flight import toml as fc

    try:
        fragment = fc.parse_fragment_section(doc.get("fragment"), base_dir=base_dir)
        rate_damping = fc.parse_aero_rate_damping(doc.get("aero"))
        aero_section = doc.get("aero")
        if not isinstance(aero_section, dict):
            raise ValueError('[aero]: missing (the aerodynamic model: method = "newtonian", "table", ...)')

        def aero_builder(progress=None):
            try:
                return fc.parse_aero_section(aero_section, fragment, base_dir=base_dir, progress=progress)
            except (ValueError, FileNotFoundError) as exc:
                raise type(exc)(f"{source}: {exc}") from None
    except (ValueError, FileNotFoundError) as exc:
        raise type(exc)(f"{source}: {exc}") from None
    return {
        "fragment": fragment,
        "aero_builder": aero_builder,
        "aero_section": aero_section or {},
        "rate_damping": rate_damping,
    }


#: [ensemble] keys (the tree's top level, without version and label) and its sub-tables.
_ENSEMBLE_KEYS = tuple(f.name for f in schema.ENSEMBLE_FIELDS if f.name not in ("version", "label"))


def _decode_ensemble(doc: dict, ens: dict, rate_damping: bool, source: str) -> dict:
    """The [ensemble] table with the fly sections (top level or inside it) -> the canonical
    ensemble tree (the codec's errors name the file, the table and the key)."""
    from fragmodel.flight import toml as fc

    if "label" in ens:
        raise _err(source, "[ensemble] label", "a study names its cases itself (orientation, spin ... "
                                               "deg/s, size ... m); remove it")
    _unknown(ens, _ENSEMBLE_KEYS + schema.SECTION_NAMES, source, "[ensemble]")
    for k in ("n", "seed"):
        if k not in ens:
            raise _err(source, f"[ensemble] {k}", "missing")
    tree = {k: ens[k] for k in _ENSEMBLE_KEYS if k in ens}
    inside = set()
    for name in schema.SECTION_NAMES:
        if name in ens and name in doc:
            raise _err(source, f"[{name}] and [ensemble.{name}]", "the same table given twice: keep one")
        if name in ens:
            inside.add(name)
            tree[name] = ens[name]
        elif name in doc:
            tree[name] = doc[name]
    for name, required in (("initial", ("velocity_m_s",)), ("stop", ())):
        if name not in tree:  # the fly format needs them (the tree would take defaults)
            raise _err(source, f"[{name}]", "missing section")
        if required and isinstance(tree[name], dict) and required[0] not in tree[name]:
            where = f"[ensemble.{name}]" if name in inside else f"[{name}]"
            raise _err(source, f"{where} {required[0]}", "missing")
    tree["aero"] = {"kind": "none", "rate_damping": rate_damping}  # the model is built in the run
    try:
        return schema.decode_ensemble(tree, where="[ensemble]")
    except schema.SchemaError as exc:
        first = exc.path.split(".", 1)[0].split("[", 1)[0]
        prefix = "ensemble." if first in inside else ""
        raise ValueError(f"{source}: {fc.toml_error(exc, 'ensemble', prefix)}") from None


def parse_study(doc: dict, source: str = "<study>", base_dir: Path | None = None) -> StudyConfig:
    """Parse a study document (the TOML file's dict).

    Raises
    ------
    ValueError naming the file, the table and the key of the first problem.
    """
    base_dir = Path(base_dir or ".")
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: a study file must be a TOML table")
    _unknown(doc, FLY_SECTIONS + ("ensemble", "analyses"), source, "[top level]")
    fl = _parse_flight_sections(doc, base_dir, source)

    ens = doc.get("ensemble")
    if not isinstance(ens, dict):
        raise _err(
            source, "[ensemble]", "missing: a study needs an [ensemble] table with at least n and seed"
        )
    t = _decode_ensemble(doc, ens, fl["rate_damping"], source)
    n, seed = t["n"], t["seed"]
    ini = schema.initial_state(t["initial"])
    spin = t["angular_speed_deg_s"]
    base = dict(
        fragment=fl["fragment"],
        n=n,
        seed=seed,
        position_m=ini.position_m,
        velocity_m_s=ini.velocity_m_s,
        attitude=t["attitude"],
        quaternion=ini.quaternion,
        angular_speed_deg_s=None if spin is None else Distribution.from_dict(spin, "angular_speed_deg_s"),
        omega_body_rad_s=ini.omega_body_rad_s,
        speed_sigma_m_s=t["speed_sigma_m_s"],
        direction_cone_deg=t["direction_cone_deg"],
        scale=Distribution.from_dict(t["scale"], "scale"),
        stops=schema.stop_conditions(t["stop"]),
        environment=schema.environment_config(t["environment"]),
        integrator=schema.integrator_config(t["integrator"]),
        rate_damping=t["aero"]["rate_damping"],
    )
    fl["output"] = t["output"]

    an = doc.get("analyses", {"orientation": True})
    if not isinstance(an, dict):
        raise _err(source, "[analyses]", "must be a table")
    _unknown(an, _ANALYSES_KEYS, source, "[analyses]")
    cfg = StudyConfig(
        source=source,
        fragment=fl["fragment"],
        aero_builder=fl["aero_builder"],
        aero_description=fl["aero_section"],
        base=base,
        raw=doc,
    )
    # [output] of the fly format: its stations are the default of [analyses] drift_stations_m and
    # its history_every (if > 0) overrides the automatic history decimation
    if fl["output"]["drift_stations_m"]:
        cfg.drift_stations_m = tuple(fl["output"]["drift_stations_m"])
    cfg.history_every = int(fl["output"]["history_every"])
    cfg.orientation = _bool(an.get("orientation", False), source, "[analyses] orientation")
    cfg.tumbling = _bool(an.get("tumbling", False), source, "[analyses] tumbling")
    if cfg.tumbling and not cfg.orientation:
        raise _err(
            source, "[analyses] tumbling", "classifies the orientation ensemble: set orientation = true"
        )
    if "drift_stations_m" in an:
        cfg.drift_stations_m = tuple(
            _number_list(
                an["drift_stations_m"], source, "[analyses] drift_stations_m", positive=True, increasing=True
            )
        )
    bs = an.get("bootstrap", 1000)
    if bs is False or bs == 0:
        cfg.bootstrap = None
    elif isinstance(bs, dict):
        _unknown(bs, ("resamples", "confidence", "seed"), source, "[analyses.bootstrap]")
        cfg.bootstrap = {
            "resamples": int(
                _number(
                    bs.get("resamples", 1000),
                    source,
                    "[analyses.bootstrap] resamples",
                    positive=True,
                    integer=True,
                )
            ),
            "confidence": float(
                _number(bs.get("confidence", 0.95), source, "[analyses.bootstrap] confidence", positive=True)
            ),
            "seed": int(
                _number(bs.get("seed", seed), source, "[analyses.bootstrap] seed", nonneg=True, integer=True)
            ),
        }
        if not cfg.bootstrap["confidence"] < 1:
            raise _err(source, "[analyses.bootstrap] confidence", "must be below 1")
    else:
        cfg.bootstrap = {
            "resamples": int(_number(bs, source, "[analyses] bootstrap", positive=True, integer=True)),
            "confidence": 0.95,
            "seed": seed,
        }
    if cfg.bootstrap is not None and cfg.bootstrap["resamples"] < 10:
        raise _err(source, "[analyses] bootstrap", "needs at least 10 resamples")
    cfg.history_points = int(
        _number(
            an.get("history_points", 400), source, "[analyses] history_points", positive=True, integer=True
        )
    )
    cfg.trajectories_plotted = int(
        _number(
            an.get("trajectories_plotted", 100),
            source,
            "[analyses] trajectories_plotted",
            nonneg=True,
            integer=True,
        )
    )
    if "spin" in an:
        sp = an["spin"]
        if not isinstance(sp, dict):
            raise _err(source, "[analyses.spin]", "must be a table with speeds_deg_s")
        _unknown(sp, ("speeds_deg_s", "n"), source, "[analyses.spin]")
        if "speeds_deg_s" not in sp:
            raise _err(source, "[analyses.spin] speeds_deg_s", "missing")
        cfg.spin_speeds_deg_s = _number_list(
            sp["speeds_deg_s"], source, "[analyses.spin] speeds_deg_s", nonneg=True, increasing=True
        )
        cfg.spin_n = int(_number(sp.get("n", n), source, "[analyses.spin] n", positive=True, integer=True))
    if "size" in an:
        sz = an["size"]
        if not isinstance(sz, dict):
            raise _err(source, "[analyses.size]", "must be a table with lengths_m")
        _unknown(sz, ("lengths_m", "stop_distance_m", "n"), source, "[analyses.size]")
        if "lengths_m" not in sz:
            raise _err(source, "[analyses.size] lengths_m", "missing")
        cfg.size_lengths_m = _number_list(
            sz["lengths_m"], source, "[analyses.size] lengths_m", positive=True, increasing=True
        )
        cfg.size_stop_distance_m = float(
            _number(sz.get("stop_distance_m", 25.0), source, "[analyses.size] stop_distance_m", positive=True)
        )
        cfg.size_n = int(_number(sz.get("n", n), source, "[analyses.size] n", positive=True, integer=True))
        if fl["fragment"].mass.characteristic_length_m is None:
            raise _err(
                source,
                "[analyses.size]",
                "needs the fragment's characteristic length (give it in [fragment] or use a mesh)",
            )
    if not (cfg.orientation or cfg.spin_speeds_deg_s or cfg.size_lengths_m):
        raise _err(
            source,
            "[analyses]",
            "no analysis switched on (orientation = true, [analyses.spin] or [analyses.size])",
        )
    return cfg


def load_study(path) -> StudyConfig:
    """Read and parse a study TOML file."""
    from fragmodel.tomlfile import read_toml_file

    path = Path(path)
    return parse_study(read_toml_file(path, "study"), str(path), path.parent)
