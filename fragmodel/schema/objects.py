"""Canonical trees <-> the science objects (FlightConfig, EnsembleSpec, aerodynamic models).

The dataclasses' own checks stay as the last line of defence; a ValueError they raise is
re-raised as a :class:`SchemaError` naming the section.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

from fragmodel.schema.codec import SCHEMA_VERSION, decode_ensemble, decode_flight
from fragmodel.schema.errors import SchemaError
from fragmodel.schema.fields import ENSEMBLE_FIELDS, FLIGHT_SECTIONS, SECTION_NAMES
from fragmodel.schema.upgrade import upgrade

if TYPE_CHECKING:  # annotations only: the science packages import fragmodel.schema themselves
    from fragmodel.aero.analytic import ConstantDrag, NoAero
    from fragmodel.aero.table import CoefficientTable
    from fragmodel.ensemble.spec import EnsembleSpec
    from fragmodel.flight.config import (
        EnvironmentConfig,
        FlightConfig,
        IntegratorConfig,
        StopConditions,
    )
    from fragmodel.flight.state import InitialState
    from fragmodel.geometry import Fragment

_T = TypeVar("_T")

__all__ = [
    "flight_config",
    "flight_tree",
    "ensemble_spec",
    "ensemble_tree",
    "aero_tree",
    "aero_model",
    "stop_conditions",
    "environment_config",
    "integrator_config",
    "initial_state",
]


def _plain(v: object) -> Any:
    """``v`` as plain JSON values (str keys, lists, Python numbers); refuses NaN/inf."""
    import numpy as np

    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple | np.ndarray):
        return [_plain(x) for x in v]
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        f = float(v)
        if not math.isfinite(f):
            raise SchemaError("", f"cannot store the non-finite value {f} in an ensemble tree")
        return f
    return v


def _build(path: str, cls: Callable[..., _T], **kwargs: Any) -> _T:
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise SchemaError(path, str(exc)) from None


# ----------------------------------------------------------------------------- flight

def stop_conditions(stop: dict[str, Any]) -> StopConditions:
    """Canonical ``stop`` table -> :class:`fragmodel.flight.StopConditions`."""
    from fragmodel.flight import StopConditions

    return _build("stop", StopConditions, **stop)


def environment_config(env: dict[str, Any]) -> EnvironmentConfig:
    """Canonical ``environment`` table -> :class:`fragmodel.flight.EnvironmentConfig`."""
    from fragmodel.flight import EnvironmentConfig

    return _build("environment", EnvironmentConfig, **{**env, "wind_m_s": tuple(env["wind_m_s"])})


def integrator_config(integ: dict[str, Any]) -> IntegratorConfig:
    """Canonical ``integrator`` table -> :class:`fragmodel.flight.IntegratorConfig`."""
    from fragmodel.flight import IntegratorConfig, StepControl

    control = _build("integrator.control", StepControl, **integ["control"])
    return _build("integrator", IntegratorConfig, **{**integ, "control": control})


def initial_state(initial: dict[str, Any]) -> InitialState:
    """Canonical ``initial`` table -> :class:`fragmodel.flight.state.InitialState`."""
    from fragmodel.flight.state import InitialState

    return _build("initial", InitialState, position_m=initial["position_m"],
                  velocity_m_s=initial["velocity_m_s"], quaternion=initial["quaternion"],
                  omega_body_rad_s=initial["angular_velocity_body_rad_s"])


def _config(c: dict[str, Any]) -> FlightConfig:
    from fragmodel.flight import FlightConfig

    return _build("output", FlightConfig, stops=stop_conditions(c["stop"]),
                  environment=environment_config(c["environment"]),
                  integrator=integrator_config(c["integrator"]), rate_damping=c["aero"]["rate_damping"],
                  drift_stations_m=tuple(c["output"]["drift_stations_m"]),
                  history_every=c["output"]["history_every"])


_ENSEMBLE_ONLY = frozenset(f.name for f in ENSEMBLE_FIELDS) | {"initial"}


def flight_config(tree: dict[str, Any]) -> FlightConfig:
    """A flight tree (or an ensemble tree: its flight sections) -> :class:`FlightConfig`."""
    if isinstance(tree, dict) and _ENSEMBLE_ONLY & set(tree):
        tree = {k: tree[k] for k in FLIGHT_SECTIONS + ("aero",) if k in tree}
    return _config(decode_flight(tree))


def flight_tree(config: FlightConfig) -> dict[str, Any]:
    """:class:`FlightConfig` -> its canonical flight tree {stop, environment, integrator,
    output, aero: {rate_damping}}."""
    if not dataclasses.is_dataclass(config) or isinstance(config, type) or not hasattr(config, "stops"):
        raise SchemaError("", f"config must be a FlightConfig, got {type(config).__name__}", "flight")
    d = _plain(dataclasses.asdict(config))
    integ = d["integrator"]
    if integ.get("step", "fixed") != "fixed" or d.get("range_stations_m"):
        raise SchemaError("integrator.step", "a scaled RK4 step and range spheres (hazard studies) have "
                          "no place in the ensemble description yet", "flight")
    for key in ("step", "lengths_per_step", "rad_per_step"):
        integ.pop(key, None)  # the fixed step's defaults: not part of the stored tree
    return decode_flight({
        "stop": d["stops"], "environment": d["environment"], "integrator": d["integrator"],
        "output": {"drift_stations_m": d["drift_stations_m"], "history_every": d["history_every"]},
        "aero": {"rate_damping": d["rate_damping"]},
    })


# ----------------------------------------------------------------------------- aero

def aero_tree(aero: object) -> dict[str, Any]:
    """An aerodynamic model -> its ``aero`` table without ``rate_damping``: analytic models in
    full, a coefficient table by kind and identity fields."""
    from fragmodel.aero.table import CoefficientTable
    from fragmodel.flight import ConstantDrag, NoAero

    if isinstance(aero, CoefficientTable):
        return {"kind": "table", "method": aero.method, "mach": [float(m) for m in aero.mach],
                "step_alpha_deg": float(360.0 / aero.alpha_deg.size),
                "reference_area_m2": float(aero.reference_area_m2),
                "reference_length_m": float(aero.reference_length_m)}
    if isinstance(aero, ConstantDrag):
        return {"kind": "constant_drag", "cd": float(aero.cd),
                "reference_area_m2": float(aero.reference_area_m2)}
    if aero is None or isinstance(aero, NoAero):
        return {"kind": "none"}
    raise SchemaError("aero", f"unknown aerodynamic model {type(aero).__name__} (a table, ConstantDrag or "
                              "NoAero can be described)")


def aero_model(aero: dict[str, Any],
               table: CoefficientTable | None = None) -> CoefficientTable | ConstantDrag | NoAero:
    """A canonical ``aero`` table -> the model (``table`` is the CoefficientTable of kind table)."""
    from fragmodel.flight import ConstantDrag, NoAero

    kind = aero["kind"]
    if kind == "table":
        if table is None:
            raise SchemaError("aero", "this ensemble uses a coefficient table: pass the table object "
                                      "to from_dict")
        return table
    if kind == "constant_drag":
        return _build("aero", ConstantDrag, cd=aero["cd"], reference_area_m2=aero["reference_area_m2"])
    return NoAero()


# ----------------------------------------------------------------------------- ensemble

def ensemble_spec(tree: dict[str, Any], fragment: Fragment,
                  table: CoefficientTable | None = None) -> EnsembleSpec:
    """An ensemble tree (v1 or v2; decoded here) -> :class:`fragmodel.ensemble.EnsembleSpec`."""
    from fragmodel.ensemble.distributions import Distribution
    from fragmodel.ensemble.spec import EnsembleSpec

    t = decode_ensemble(upgrade(tree))
    config = _config(t)
    ini = t["initial"]
    spin = t["angular_speed_deg_s"]
    try:
        return EnsembleSpec(
            fragment=fragment, aero=aero_model(t["aero"], table), config=config, n=t["n"], seed=t["seed"],
            label=t["label"], position_m=ini["position_m"], velocity_m_s=ini["velocity_m_s"],
            attitude=t["attitude"], quaternion=ini["quaternion"],
            angular_speed_deg_s=None if spin is None else Distribution.from_dict(spin, "angular_speed_deg_s"),
            omega_body_rad_s=ini["angular_velocity_body_rad_s"], speed_sigma_m_s=t["speed_sigma_m_s"],
            direction_cone_deg=t["direction_cone_deg"], scale=Distribution.from_dict(t["scale"], "scale"))
    except SchemaError:
        raise
    except ValueError as exc:
        raise SchemaError("", str(exc)) from None


def ensemble_tree(spec: EnsembleSpec) -> dict[str, Any]:
    """:class:`EnsembleSpec` -> its canonical v2 tree."""
    flight = flight_tree(spec.config)
    tree = {
        "version": SCHEMA_VERSION, "n": spec.n, "seed": spec.seed, "label": spec.label,
        "attitude": spec.attitude,
        "angular_speed_deg_s": (None if spec.angular_speed_deg_s is None
                                else spec.angular_speed_deg_s.to_dict()),
        "speed_sigma_m_s": spec.speed_sigma_m_s, "direction_cone_deg": spec.direction_cone_deg,
        "scale": spec.scale.to_dict(),
        "initial": {"position_m": spec.position_m, "velocity_m_s": spec.velocity_m_s,
                    "quaternion": spec.quaternion, "angular_velocity_body_rad_s": spec.omega_body_rad_s},
        **{k: flight[k] for k in FLIGHT_SECTIONS},
        "aero": {**aero_tree(spec.aero), "rate_damping": flight["aero"]["rate_damping"]},
    }
    assert set(tree) == {f.name for f in ENSEMBLE_FIELDS} | set(SECTION_NAMES) | {"aero"}
    return decode_ensemble(_plain(tree))
