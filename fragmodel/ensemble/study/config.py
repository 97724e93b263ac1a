"""Parsing of a study file (:func:`load_study`, :func:`parse_study` -> :class:`StudyConfig`).

Study file = the ``fly`` TOML format (sections ``[fragment]``, ``[aero]``, ``[initial]``,
``[stop]``, ``[environment]``, ``[integrator]``, parsed by :mod:`fragmodel.flight.toml`) plus
two tables of its own, parsed here:

``[ensemble]``
    ``n`` (members per case), ``seed`` (root seed), ``attitude = "uniform" | "fixed"`` (fixed
    uses the ``[initial]`` attitude), ``angular_speed_deg_s`` (a number or a distribution table,
    see :mod:`fragmodel.ensemble.distributions`; random axis; omitted = the ``[initial]``
    angular velocity), ``speed_sigma_m_s``, ``direction_cone_deg``, ``scale`` (size factor).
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

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from fragmodel.ensemble.distributions import Distribution
from fragmodel.ensemble.spec import ATTITUDES, EnsembleSpec
from fragmodel.flight.toml import FLY_SECTIONS  # the fly format's sections, reused

__all__ = ["StudyConfig", "load_study", "parse_study", "FLY_SECTIONS"]

_ENSEMBLE_KEYS = (
    "n",
    "seed",
    "attitude",
    "angular_speed_deg_s",
    "speed_sigma_m_s",
    "direction_cone_deg",
    "scale",
)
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
    fragment: object
    aero_builder: object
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


def _err(source: str, where: str, msg: str) -> ValueError:
    return ValueError(f"{source}: {where}: {msg}")


def _number(v, source, where, positive=False, nonneg=False, integer=False):
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _err(source, where, f"must be a finite number, got {v!r}")
    if integer and (not isinstance(v, int)):
        raise _err(source, where, f"must be an integer, got {v!r}")
    if positive and not v > 0:
        raise _err(source, where, f"must be positive, got {v!r}")
    if nonneg and v < 0:
        raise _err(source, where, f"must be >= 0, got {v!r}")
    return v


def _number_list(v, source, where, positive=False, nonneg=False, increasing=False) -> list:
    if not isinstance(v, list) or not v:
        raise _err(source, where, f"must be a non-empty list of numbers, got {v!r}")
    out = [
        float(_number(x, source, f"{where}[{k}]", positive=positive, nonneg=nonneg)) for k, x in enumerate(v)
    ]
    if increasing and any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise _err(source, where, f"must be strictly increasing, got {out}")
    return out


def _unknown(section: dict, allowed, source: str, where: str) -> None:
    extra = sorted(set(section) - set(allowed))
    if extra:
        raise _err(source, where, f"unknown key(s) {extra}; expected some of {sorted(allowed)}")


def _bool(v, source, where) -> bool:
    if not isinstance(v, bool):
        raise _err(source, where, f"must be true or false, got {v!r}")
    return v


def _parse_flight_sections(doc: dict, base_dir: Path, source: str) -> dict:
    """The fly-format sections, through :mod:`fragmodel.flight.toml`'s own parsers."""
    from fragmodel.flight import toml as fc

    try:
        fragment = fc.parse_fragment_section(doc.get("fragment"), base_dir=base_dir)
        initial = fc.parse_initial_section(doc.get("initial"))
        stops = fc.parse_stop_section(doc.get("stop"))
        environment = fc.parse_environment_section(doc.get("environment"))
        integrator = fc.parse_integrator_section(doc.get("integrator"))
        output = fc.parse_output_section(doc.get("output"))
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
        "initial": initial,
        "stops": stops,
        "environment": environment,
        "integrator": integrator,
        "aero_builder": aero_builder,
        "aero_section": aero_section or {},
        "output": output,
        "rate_damping": rate_damping,
    }


def _check_spec(base: dict, source: str) -> None:
    """Validate the ensemble inputs now, so a bad value is reported against the file."""
    from fragmodel.flight import FlightConfig, NoAero

    kw = {k: v for k, v in base.items() if k not in ("stops", "environment", "integrator", "rate_damping")}
    try:
        EnsembleSpec(aero=NoAero(), config=FlightConfig(stops=base["stops"]), **kw)
    except ValueError as exc:
        raise _err(source, "[ensemble]", str(exc)) from None


def parse_study(doc: dict, source: str = "<study>", base_dir: Path | None = None) -> StudyConfig:
    """Parse a study document (the TOML file's dict).

    Raises
    ------
    ValueError naming the file, the table and the key of the first problem.
    """
    base_dir = Path(base_dir or ".")
    if not isinstance(doc, dict):
        raise ValueError(f"{source}: a study file must be a TOML table")
    _unknown(doc, FLY_SECTIONS + ("ensemble", "analyses"), source, "top level")
    fl = _parse_flight_sections(doc, base_dir, source)

    ens = doc.get("ensemble")
    if not isinstance(ens, dict):
        raise _err(
            source, "[ensemble]", "missing: a study needs an [ensemble] table with at least n and seed"
        )
    _unknown(ens, _ENSEMBLE_KEYS, source, "[ensemble]")
    for k in ("n", "seed"):
        if k not in ens:
            raise _err(source, f"[ensemble] {k}", "missing")
    n = int(_number(ens["n"], source, "[ensemble] n", positive=True, integer=True))
    seed = int(_number(ens["seed"], source, "[ensemble] seed", nonneg=True, integer=True))
    attitude = ens.get("attitude", "uniform")
    if attitude not in ATTITUDES:
        raise _err(source, "[ensemble] attitude", f"must be one of {list(ATTITUDES)}, got {attitude!r}")
    spin = None
    if "angular_speed_deg_s" in ens:
        try:
            spin = Distribution.from_dict(ens["angular_speed_deg_s"], "angular_speed_deg_s")
        except ValueError as exc:
            raise _err(source, "[ensemble]", str(exc)) from None
    try:
        scale = Distribution.from_dict(ens.get("scale", 1.0), "scale")
    except ValueError as exc:
        raise _err(source, "[ensemble]", str(exc)) from None
    sigma = float(_number(ens.get("speed_sigma_m_s", 0.0), source, "[ensemble] speed_sigma_m_s", nonneg=True))
    cone = float(
        _number(ens.get("direction_cone_deg", 0.0), source, "[ensemble] direction_cone_deg", nonneg=True)
    )
    if cone > 90:
        raise _err(source, "[ensemble] direction_cone_deg", f"must be at most 90, got {cone}")
    ini = fl["initial"]
    base = dict(
        fragment=fl["fragment"],
        n=n,
        seed=seed,
        position_m=ini.position_m,
        velocity_m_s=ini.velocity_m_s,
        attitude=attitude,
        quaternion=ini.quaternion,
        angular_speed_deg_s=spin,
        omega_body_rad_s=ini.omega_body_rad_s,
        speed_sigma_m_s=sigma,
        direction_cone_deg=cone,
        scale=scale,
        stops=fl["stops"],
        environment=fl["environment"],
        integrator=fl["integrator"],
        rate_damping=fl["rate_damping"],
    )

    _check_spec(base, source)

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
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such study file")
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory, expected a study TOML file")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text (UTF-8) file") from None
    return parse_study(doc, str(path), path.parent)
