"""Older shapes of the ensemble tree -> version 2.

* a version-1 stored spec (``EnsembleSpec.to_dict()`` before issue 11): ``initial.omega_body_rad_s``,
  ``config`` {stops, environment, integrator, rate_damping, drift_stations_m, history_every};
* a version-1 API body of ``POST /ensembles``: ``stop``, ``sampling`` {initial, attitude,
  angular_speed_deg_s, speed_sigma_m_s, direction_cone_deg, scale}, ``options`` {environment,
  integrator, rate_damping, drift_stations_m, history_every}; ``fragment_id`` and
  ``aero_database_id`` are passed through.

The result is not validated: :func:`fragmodel.schema.decode_ensemble` does that (and names the
v2 path of a refused value).
"""

from __future__ import annotations

import copy
from typing import Any

from fragmodel.schema.codec import SCHEMA_VERSION, check_keys
from fragmodel.schema.errors import SchemaError
from fragmodel.schema.fields import SECTIONS

__all__ = ["upgrade", "is_v1", "V1_SAMPLING_KEYS", "V1_OPTION_KEYS", "V1_INITIAL_KEYS"]

V1_SAMPLING_KEYS = ("initial", "attitude", "angular_speed_deg_s", "speed_sigma_m_s", "direction_cone_deg",
                    "scale")
V1_OPTION_KEYS = ("environment", "integrator", "rate_damping", "drift_stations_m", "history_every")
V1_INITIAL_KEYS = ("position_m", "velocity_m_s", "quaternion", "omega_body_rad_s")


def is_v1(d: object) -> bool:
    """Whether ``d`` is a version-1 stored spec or a version-1 API body."""
    if not isinstance(d, dict):
        return False
    version = d.get("version")
    if version is None:
        return "config" in d or "sampling" in d or "options" in d
    return version == 1 and not isinstance(version, bool)


def _initial(ini: object) -> object:
    if not isinstance(ini, dict):
        return ini
    out = {k: v for k, v in ini.items() if k != "omega_body_rad_s"}
    if "omega_body_rad_s" in ini:
        out["angular_velocity_body_rad_s"] = ini["omega_body_rad_s"]
    return out


def _flight(out: dict[str, Any], cfg: dict[str, Any], stop_key: str) -> None:
    """Move the v1 FlightConfig keys of ``cfg`` into the v2 sections of ``out``."""
    rest = dict(cfg)
    if stop_key in rest:
        out["stop"] = rest.pop(stop_key)
    for name in ("environment", "integrator"):
        if name in rest:
            out[name] = rest.pop(name)
    output = {k: rest.pop(k) for k in ("drift_stations_m", "history_every") if k in rest}
    if output:
        out["output"] = output
    if "rate_damping" in rest:
        aero = out.get("aero")
        if isinstance(aero, dict):
            out["aero"] = {**aero, "rate_damping": rest.pop("rate_damping")}
        else:
            out["aero"] = {"kind": "table" if out.get("aero_database_id") is not None else "none",
                           "rate_damping": rest.pop("rate_damping")}
    if rest:
        out["config"] = rest  # refused by decode_ensemble, naming the key


def _v1_spec(d: dict[str, Any]) -> dict[str, Any]:
    out = {k: copy.deepcopy(v) for k, v in d.items() if k not in ("config", "initial")}
    out["version"] = SCHEMA_VERSION
    if "initial" in d:
        out["initial"] = _initial(copy.deepcopy(d["initial"]))
    cfg = d.get("config", {})
    if not isinstance(cfg, dict):
        raise SchemaError("config", f"must be a table, got {type(cfg).__name__}")
    _flight(out, copy.deepcopy(cfg), "stops")
    return out


def _v1_body(d: dict[str, Any]) -> dict[str, Any]:
    out = {k: copy.deepcopy(v) for k, v in d.items() if k not in ("sampling", "options")}
    if out.get("aero", 0) is None:
        del out["aero"]
    sampling = d.get("sampling") or {}
    if not isinstance(sampling, dict):
        raise SchemaError("sampling", f"must be an object, got {type(sampling).__name__}")
    check_keys(sampling, V1_SAMPLING_KEYS, "sampling")
    if isinstance(sampling.get("initial"), dict):
        check_keys(sampling["initial"], V1_INITIAL_KEYS, "sampling.initial")
    for k, v in sampling.items():
        out[k] = _initial(copy.deepcopy(v)) if k == "initial" else copy.deepcopy(v)
    options = d.get("options") or {}
    if not isinstance(options, dict):
        raise SchemaError("options", f"must be an object, got {type(options).__name__}")
    check_keys(options, V1_OPTION_KEYS, "options")
    options = copy.deepcopy(options)
    integ = options.get("integrator")
    if isinstance(integ, dict) and isinstance(integ.get("atol"), dict):
        # v1 merged a partial atol table over the default one
        integ["atol"] = {**SECTIONS["integrator"].field("atol").default, **integ["atol"]}
    if "aero" not in out and out.get("aero_database_id") is not None:
        out["aero"] = {"kind": "table"}
    _flight(out, options, "stop")
    return out


def upgrade(stored: dict[str, Any]) -> dict[str, Any]:
    """A version-1 stored spec or version-1 API body -> the version-2 tree; a v2 tree (or a
    v2 body) is returned as a copy. Not validated (decode the result)."""
    if not isinstance(stored, dict):
        raise SchemaError("", f"must be a table (object), got {type(stored).__name__}")
    version = stored.get("version")
    if version is not None and not is_v1(stored) and (isinstance(version, bool) or version != SCHEMA_VERSION):
        raise SchemaError("version", f"unknown ensemble schema version {version!r} (this code reads 1 and "
                                     f"{SCHEMA_VERSION})")
    if not is_v1(stored):
        return copy.deepcopy(stored)
    if version is not None or "config" in stored:
        return _v1_spec(stored)
    return _v1_body(stored)
