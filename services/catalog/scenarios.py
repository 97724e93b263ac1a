"""Scenarios: what an ensemble's flights have in common, so that rankings compare like with like.

Two ensembles of different fragments belong to the same **scenario** when everything that
decides their flights, other than the fragment itself and its coefficient table, is the same:

* the launch: ``initial`` (position, velocity: speed and direction, attitude, body rates),
  ``attitude``, ``angular_speed_deg_s``, ``speed_sigma_m_s``, ``direction_cone_deg``, ``scale``;
* the stop conditions: ``stop`` (every key, nulls included);
* the environment: ``environment`` (atmosphere model and its constants, gravity, wind,
  start altitude);
* the kind of aerodynamic model and whether rate damping is on (``aero.kind``,
  ``aero.rate_damping``), not the table's identity nor a constant-drag model's ``cd`` and area
  (those describe the fragment);
* any other field of the tree a later schema adds (unknown fields count: a new physics option
  must split scenarios, not hide in one).

Left out, because they do not change what a converged flight is: ``n`` and ``seed`` (the sample;
``n`` is shown beside every ranked number instead), ``label``, ``version``, ``output`` (drift
stations, history decimation) and ``integrator`` (method and tolerances: a numerical choice; the
integrators agree to their tolerances, docs/validation.md). The model version is left out as
well, so a key stays stable across releases.

The key is ``"sc-"`` and the first 12 hex digits of the SHA-256 of the canonical JSON
(:func:`services.catalog.hashing.canonical_json`: sorted keys, floats to 12 significant digits)
of those fields: short, stable, the same from the stored spec (server) and from
``EnsemblePublic.spec`` (client, page). :func:`describe` gives the human summary shown beside
ranked numbers. This module is the one place for both; the API's ``GET /catalogue/summary?
scenario=KEY``, ``fragcat query``, ``fragcat fetch`` and the web page all call it.
"""

from __future__ import annotations

import hashlib
import math
from typing import Any

from services.catalog.hashing import canonical_json

__all__ = ["EXCLUDED_FIELDS", "scenario_fields", "scenario_key", "describe", "launch_speed_m_s"]

#: top-level fields of the v2 ensemble tree that do not enter the scenario
EXCLUDED_FIELDS = ("n", "seed", "label", "version", "output", "integrator", "fragment_id", "aero_database_id")


def _tree(spec: dict) -> dict:
    """The v2 tree of a stored spec (a v1 body is upgraded by the library's codec)."""
    if spec.get("version") == 2 or "initial" in spec:
        return spec
    from fragmodel import schema

    return schema.upgrade(dict(spec))


def scenario_fields(spec: dict) -> dict[str, Any]:
    """The fields of ``spec`` (a v2 ensemble tree, e.g. ``EnsemblePublic.spec``) that make the
    scenario (see the module docstring)."""
    tree = _tree(spec)
    out = {k: v for k, v in tree.items() if k not in EXCLUDED_FIELDS}
    aero = tree.get("aero") or {}
    out["aero"] = {"kind": aero.get("kind"), "rate_damping": bool(aero.get("rate_damping", False))}
    return out


def scenario_key(spec: dict) -> str:
    """The scenario key of an ensemble's spec: ``"sc-"`` + 12 hex digits (stable, see above)."""
    digest = hashlib.sha256(canonical_json(scenario_fields(spec)).encode()).hexdigest()
    return "sc-" + digest[:12]


def launch_speed_m_s(spec: dict) -> float | None:
    """The launch speed, m/s: the norm of ``initial.velocity_m_s`` (None when absent)."""
    v = (_tree(spec).get("initial") or {}).get("velocity_m_s")
    if not v:
        return None
    return math.sqrt(sum(float(x) ** 2 for x in v))


def _g(x: Any) -> str:
    return f"{float(x):g}" if isinstance(x, int | float) and not isinstance(x, bool) else str(x)


def describe(spec: dict) -> dict[str, Any]:
    """The scenario in words and numbers, to show beside a ranked value.

    Returns ``{"key", "launch_speed_m_s", "stop", "environment", "aero", "text"}``: ``stop`` like
    ``"horizontal_speed_m_s=1000, time_s=2"`` (the stop conditions that are set), ``environment``
    like ``"constant atmosphere 298 K 101325 Pa, no gravity"``, ``text`` all of it on one line.
    """
    tree = _tree(spec)
    stop = tree.get("stop") or {}
    stops = ", ".join(
        f"{k}={_g(v)}" if not isinstance(v, bool) else k
        for k, v in sorted(stop.items())
        if v is not None and v is not False
    )
    env = tree.get("environment") or {}
    atmosphere = str(env.get("atmosphere", "constant"))
    if atmosphere == "constant":
        t, pa = _g(env.get("temperature_k", 298.0)), _g(env.get("pressure_pa", 101325.0))
        atmosphere += f" atmosphere {t} K {pa} Pa"
    else:
        atmosphere += f" atmosphere from {_g(env.get('start_altitude_m', 0.0))} m"
    wind = env.get("wind_m_s") or [0.0, 0.0, 0.0]
    environment = atmosphere + (", gravity" if env.get("gravity") else ", no gravity")
    if any(float(w) for w in wind):
        environment += ", wind " + " ".join(_g(w) for w in wind) + " m/s"
    aero = tree.get("aero") or {}
    aero_text = str(aero.get("kind")) + (" + rate damping" if aero.get("rate_damping") else "")
    speed = launch_speed_m_s(tree)
    spin = tree.get("angular_speed_deg_s")
    launch = f"{speed:g} m/s" if speed is not None else "?"
    if isinstance(spin, dict) and spin.get("kind") == "fixed":
        launch += f", spin {_g(spin.get('value'))} deg/s"
    elif isinstance(spin, dict):
        launch += f", spin {spin.get('kind')}"
    launch += f", {tree.get('attitude', 'uniform')} attitude"
    key = scenario_key(tree)
    return {
        "key": key,
        "launch_speed_m_s": speed,
        "stop": stops,
        "environment": environment,
        "aero": aero_text,
        "text": f"{key}: {launch}; stop {stops or 'none'}; {environment}; aero {aero_text}",
    }
