"""The ensemble tree's codec: canonical round trip, defaults equal to the dataclasses',
did-you-mean messages, error paths, the v1 -> v2 upgrade on real v1 dicts, the input spellings."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from fragmodel import schema
from fragmodel.ensemble.distributions import Distribution
from fragmodel.ensemble.spec import EnsembleSpec, sample_members
from fragmodel.flight import (
    ConstantDrag,
    EnvironmentConfig,
    FlightConfig,
    IntegratorConfig,
    NoAero,
    StepControl,
    StopConditions,
)
from fragmodel.flight.state import STATE_GROUPS
from fragmodel.geometry import example_fragment

DATA = Path(__file__).parent / "data"
V1_SPECS = sorted(DATA.glob("spec_v1_*.json"))
V1_BODIES = json.loads((DATA / "api_v1_bodies.json").read_text())
MIN = {"n": 3, "stop": {"time_s": 1.0}}


@pytest.fixture(scope="module")
def fragment():
    return example_fragment()


@pytest.fixture(scope="module")
def table(fragment):
    from fragmodel.aero.build import build_table

    return build_table(fragment, [2.5, 7.5], 15.0)  # the table of the v1 fixtures


def _defaults(section: str) -> dict:
    return {f.name: f.default for f in schema.SECTIONS[section].fields}


# ----------------------------------------------------------------------------- defaults

def test_every_default_equals_the_dataclass_default():
    def fields(cls):
        return {f.name: (f.default if f.default is not dataclasses.MISSING else f.default_factory())
                for f in dataclasses.fields(cls)}

    assert _defaults("stop") == fields(StopConditions)
    env = fields(EnvironmentConfig)
    assert _defaults("environment") == {**env, "wind_m_s": list(env["wind_m_s"])}
    integ = fields(IntegratorConfig)
    # the scaled RK4 step (hazard studies) is not part of the ensemble description: flight_tree
    # refuses a config that uses it and drops its fixed-step defaults
    hazard_only = {"control", "step", "lengths_per_step", "rad_per_step"}
    assert _defaults("integrator") == {k: v for k, v in integ.items() if k not in hazard_only}
    assert _defaults("integrator.control") == fields(StepControl)
    flight = fields(FlightConfig)
    out = _defaults("output")
    assert out == {"drift_stations_m": list(flight["drift_stations_m"]),
                   "history_every": flight["history_every"]}
    assert schema.AERO_KINDS["none"].field("rate_damping").default == flight["rate_damping"]
    assert schema.TOLERANCE_GROUPS == tuple(STATE_GROUPS)


def test_ensemble_defaults_equal_the_spec_defaults(fragment):
    spec = EnsembleSpec(fragment, NoAero(), FlightConfig(stops=StopConditions(time_s=1.0)), n=3, seed=0)
    assert schema.decode_ensemble(MIN) == spec.to_dict()
    top = {f.name: f for f in schema.ENSEMBLE_FIELDS}
    for name in ("attitude", "speed_sigma_m_s", "direction_cone_deg", "label"):
        assert top[name].default == getattr(spec, name), name
    assert top["scale"].default == spec.scale.to_dict() and top["angular_speed_deg_s"].default is None
    ini = _defaults("initial")
    assert ini["position_m"] == spec.position_m.tolist() and ini["velocity_m_s"] == spec.velocity_m_s.tolist()
    assert ini["quaternion"] == spec.quaternion.tolist()
    assert ini["angular_velocity_body_rad_s"] == spec.omega_body_rad_s.tolist()


# ----------------------------------------------------------------------------- round trip

def test_canonical_tree_is_filled_and_a_fixed_point():
    t = schema.decode_ensemble(MIN)
    assert t["version"] == schema.SCHEMA_VERSION == 2
    assert set(t) == {f.name for f in schema.ENSEMBLE_FIELDS} | set(schema.SECTION_NAMES) | {"aero"}
    for name in schema.SECTION_NAMES:
        assert set(t[name]) == set(schema.SECTIONS[name].keys()), name
    assert t["aero"] == {"kind": "none", "rate_damping": False}
    assert t["scale"] == {"kind": "fixed", "value": 1.0}
    assert schema.decode_ensemble(t) == t
    assert schema.decode_ensemble(json.loads(schema.canonical_json(t))) == t


def test_canonical_values_are_plain_floats_and_ints():
    t = schema.decode_ensemble({"n": 4, "seed": 2, "stop": {"time_s": 1}, "speed_sigma_m_s": 3,
                                "initial": {"velocity_m_s": [2000, 0, 0]}, "angular_speed_deg_s": 100,
                                "output": {"drift_stations_m": [10, 20], "history_every": 5.0}})
    assert t["n"] == 4 and type(t["n"]) is int and type(t["output"]["history_every"]) is int
    assert t["initial"]["velocity_m_s"] == [2000.0, 0.0, 0.0]
    assert all(type(x) is float for x in t["initial"]["velocity_m_s"] + t["output"]["drift_stations_m"])
    assert type(t["speed_sigma_m_s"]) is float and type(t["stop"]["time_s"]) is float
    assert t["angular_speed_deg_s"] == {"kind": "fixed", "value": 100.0}


def test_canonical_json_is_sorted_compact_and_exact():
    t = schema.decode_ensemble({**MIN, "speed_sigma_m_s": 0.1 + 0.2})
    text = schema.canonical_json(t)
    assert b" " not in text.replace(b'"ensemble"', b"") and text.startswith(b'{"aero":')
    assert json.loads(text) == t and b"0.30000000000000004" in text
    with pytest.raises(ValueError):
        schema.canonical_json({"x": float("nan")})


@pytest.mark.parametrize("path", V1_SPECS, ids=lambda p: p.stem)
def test_spec_round_trip(path, fragment, table):
    """decode(encode(x)) == x, through the spec object: to_dict of the spec from_dict made is the
    canonical tree, and the members are bit-identical to the v1 spec's."""
    v1 = json.loads(path.read_text())
    aero = table if v1["aero"]["kind"] == "table" else None
    spec = EnsembleSpec.from_dict(v1, fragment, aero)
    tree = spec.to_dict()
    assert schema.decode_ensemble(tree) == tree
    back = EnsembleSpec.from_dict(json.loads(schema.canonical_json(tree)), fragment, aero)
    assert back.to_dict() == tree
    s1, c1 = sample_members(spec, np.arange(7))
    s2, c2 = sample_members(back, np.arange(7))
    assert np.array_equal(s1, s2) and np.array_equal(c1, c2)


def test_flight_tree_round_trip():
    cfg = FlightConfig(stops=StopConditions(speed_m_s=100.0, ground=True),
                       environment=EnvironmentConfig(atmosphere="standard", gravity=True, wind_m_s=(1, 2, 3)),
                       integrator=IntegratorConfig(method="adaptive", rtol={g: 1e-8 for g in STATE_GROUPS},
                                                   control=StepControl(pi_beta=0.0)),
                       rate_damping=True, drift_stations_m=(5.0, 7.5), history_every=3)
    tree = schema.flight_tree(cfg)
    assert set(tree) == {"stop", "environment", "integrator", "output", "aero"}
    assert schema.flight_config(tree) == cfg
    assert schema.flight_tree(schema.flight_config(tree)) == tree
    assert schema.decode_flight(tree) == tree


# ----------------------------------------------------------------------------- v1

@pytest.mark.parametrize("path", V1_SPECS, ids=lambda p: p.stem)
def test_v1_specs_upgrade_to_the_same_spec(path, fragment, table):
    """A v1 spec written by the pre-codec to_dict gives the same EnsembleSpec content: every v1
    field lands on its v2 name with the same value."""
    v1 = json.loads(path.read_text())
    t = schema.decode_ensemble(schema.upgrade(v1))
    c = v1["config"]
    for k in ("n", "seed", "label", "attitude", "angular_speed_deg_s", "speed_sigma_m_s",
              "direction_cone_deg", "scale"):
        assert t[k] == v1[k], k
    assert t["initial"] == {**{k: v for k, v in v1["initial"].items() if k != "omega_body_rad_s"},
                            "angular_velocity_body_rad_s": v1["initial"]["omega_body_rad_s"]}
    assert t["stop"] == c["stops"] and t["environment"] == c["environment"]
    assert t["integrator"] == c["integrator"]
    assert t["output"] == {"drift_stations_m": c["drift_stations_m"], "history_every": c["history_every"]}
    assert t["aero"] == {**v1["aero"], "rate_damping": c["rate_damping"]}
    assert schema.is_v1(v1) and not schema.is_v1(t)
    assert schema.upgrade(t) == t


@pytest.mark.parametrize("name", sorted(V1_BODIES))
def test_v1_api_bodies_upgrade_to_what_build_spec_made(name):
    """A v1 POST /ensembles body (stop/sampling/options) gives the tree of the spec the pre-codec
    service built from it (tests/schema/data/api_v1_bodies.json)."""
    case = V1_BODIES[name]
    body = {**case["body"], "fragment_id": 1}
    if case["table"]:
        body["aero_database_id"] = 2
    up = schema.upgrade(body)
    assert up.pop("fragment_id") == 1 and up.pop("aero_database_id", None) == (2 if case["table"] else None)
    got = schema.decode_ensemble(up)
    want = schema.decode_ensemble(schema.upgrade(case["spec"]))
    if case["table"]:  # the service fills the identity of its table
        assert got["aero"] == {**dict.fromkeys(schema.AERO_KINDS["table"].keys()), "kind": "table",
                               "rate_damping": want["aero"]["rate_damping"]}
        got["aero"] = want["aero"]
    assert got == want


def test_v1_body_keys_are_checked():
    with pytest.raises(schema.SchemaError) as exc:
        schema.upgrade({"n": 3, "stop": {"time_s": 1}, "sampling": {"atitude": "fixed"}})
    assert exc.value.path == "sampling.atitude" and "did you mean 'attitude'?" in str(exc.value)
    with pytest.raises(schema.SchemaError) as exc:
        schema.upgrade({"n": 3, "stop": {"time_s": 1}, "options": {"history": 2}})
    assert exc.value.path == "options.history" and "did you mean 'history_every'?" in str(exc.value)
    with pytest.raises(schema.SchemaError, match="unknown ensemble schema version 7"):
        schema.upgrade({"version": 7})
    with pytest.raises(schema.SchemaError, match="upgrade"):
        schema.decode_ensemble({"version": 1, **MIN})


def test_v1_partial_atol_merges_over_the_default_table():
    up = schema.upgrade({**MIN, "options": {"integrator": {"atol": {"position_m": 1e-3}}}})
    assert schema.decode_ensemble(up)["integrator"]["atol"] == {
        **schema.SECTIONS["integrator"].field("atol").default, "position_m": 1e-3}


# ----------------------------------------------------------------------------- errors

@pytest.mark.parametrize("change, path, words", [
    ({"n": 0}, "n", "must be positive"),
    ({"n": True}, "n", "whole number"),
    ({"n": "10"}, "n", "whole number"),
    ({"n": 2.0}, "n", "must be an integer, got 2.0"),
    ({"seed": 1.0}, "seed", "must be an integer"),
    ({"integrator": {"max_steps": 2.5}}, "integrator.max_steps", "whole number"),
    ({"seed": -1}, "seed", "must be in [0, 9223372036854775807], got -1"),
    ({"nn": 3}, "nn", "unknown key; did you mean 'n'?"),
    ({"sed": 3}, "sed", "did you mean 'seed'?"),
    ({"stop": {"tme_s": 1}}, "stop.tme_s", "unknown key; did you mean 'time_s'?"),
    ({"stop": {"speed_m_s": -1}}, "stop.speed_m_s", "must be positive (m/s), got -1"),
    ({"stop": {"time_s": "1"}}, "stop.time_s", "must be a finite number (s) or null"),
    ({"stop": {"ground": 1}}, "stop.ground", "true or false"),
    ({"stop": {}}, "stop", "no stop condition"),
    ({"initial": {"velocity_m_s": [1, 2, "a"]}}, "initial.velocity_m_s[2]", "finite number (m/s)"),
    ({"initial": {"velocity_m_s": [1, 2]}}, "initial.velocity_m_s", "list of 3 finite numbers (m/s)"),
    ({"initial": {"velocity_m_s": [0, 0, 0]}}, "initial.velocity_m_s", "non-zero"),
    ({"initial": {"omega_body_rad_s": [0, 0, 0]}}, "initial.omega_body_rad_s",
     "renamed in version 2 of the ensemble tree: use angular_velocity_body_rad_s"),
    ({"config": {}}, "config", "renamed in version 2"),
    ({"direction_cone_deg": 91}, "direction_cone_deg", "must be in [0, 90] (deg)"),
    ({"attitude": "unifrom"}, "attitude", "did you mean 'uniform'?"),
    ({"scale": {"kind": "unifrm", "low": 1, "high": 2}}, "scale.kind", "did you mean 'uniform'?"),
    ({"scale": {"kind": "uniform", "low": 2, "high": 1}}, "scale", "low must not exceed high"),
    ({"scale": {"kind": "uniform", "lo": 1, "high": 2}}, "scale.lo", "did you mean 'low'?"),
    ({"scale": 0}, "scale", "must be positive"),
    ({"angular_speed_deg_s": {"kind": "normal", "mean": 0, "sigma": 1}}, "angular_speed_deg_s", "magnitude"),
    ({"integrator": {"method": "euler"}}, "integrator.method", "one of ['rk4', 'adaptive']"),
    ({"integrator": {"atol": {"position_m": 1e-6}}}, "integrator.atol.velocity_m_s", "missing"),
    ({"integrator": {"atol": {**dict.fromkeys(STATE_GROUPS, 1e-6), "omega": 1}}}, "integrator.atol.omega",
     "did you mean 'omega_rad_s'?"),
    ({"integrator": {"control": {"safty": 0.8}}}, "integrator.control.safty", "did you mean 'safety'?"),
    ({"environment": {"atmosphere": "standard", "temperature_k": 250}}, "environment", "constant"),
    ({"environment": {"atmosphere": "standard", "start_altitude_m": 1e5}}, "environment.start_altitude_m",
     "-5000, 86000"),
    ({"output": {"drift_stations_m": [20, 10]}}, "output.drift_stations_m", "strictly increasing"),
    ({"output": {"drift_station_every_m": 20}}, "output.drift_station_to_m", "missing"),
    ({"output": {"drift_station_every_m": 1e-300, "drift_station_to_m": 1e300}}, "output.drift_station_to_m",
     "at most 10000"),
    ({"aero": {"kind": "constant_drag", "cd": 1}}, "aero.reference_area_m2", "missing"),
    ({"aero": {"kind": "tabel"}}, "aero.kind", "did you mean 'table'?"),
    ({"aero": {"kind": "none", "cd": 1}}, "aero.cd", "unknown key"),
    ({"label": "x" * 101}, "label", "at most 100 characters"),
])
def test_errors_name_the_path_and_what_was_expected(change, path, words):
    with pytest.raises(schema.SchemaError) as exc:
        schema.decode_ensemble({**MIN, **change})
    assert exc.value.path == path, str(exc.value)
    assert words in str(exc.value) and str(exc.value).startswith(f"{path}: "), str(exc.value)
    assert isinstance(exc.value, ValueError)


def test_a_tree_that_is_not_a_table():
    with pytest.raises(schema.SchemaError, match="must be a table"):
        schema.decode_ensemble([1, 2])
    with pytest.raises(schema.SchemaError, match="stop: must be a table"):
        schema.decode_ensemble({"n": 1, "stop": [1]})


# ----------------------------------------------------------------------------- spellings

def test_fly_spellings_decode_to_canonical_names():
    from fragmodel.frames import matrix_to_quat, rotation_matrix_ypr

    t = schema.decode_ensemble({**MIN, "initial": {"euler_deg": [30.0, -20.0, 75.0],
                                                   "angular_velocity_body_deg_s": [180.0, 0.0, 0.0]},
                                "output": {"drift_station_every_m": 20.0, "drift_station_to_m": 100.0}})
    q = matrix_to_quat(rotation_matrix_ypr(*np.deg2rad([30.0, -20.0, 75.0])).T)
    assert t["initial"]["quaternion"] == [float(x) for x in q]
    assert t["initial"]["angular_velocity_body_rad_s"] == [float(np.pi), 0.0, 0.0]
    assert t["output"]["drift_stations_m"] == [20.0, 40.0, 60.0, 80.0, 100.0]
    assert "euler_deg" not in t["initial"] and "drift_station_every_m" not in t["output"]
    ident = schema.decode_ensemble({**MIN, "initial": {"attitude": "identity"}})
    assert ident["initial"]["quaternion"] == [1.0, 0.0, 0.0, 0.0]
    with pytest.raises(schema.SchemaError, match="give one of attitude, quaternion, euler_deg"):
        schema.decode_ensemble({**MIN, "initial": {"quaternion": [1, 0, 0, 0], "euler_deg": [0, 0, 0]}})


def test_ensemble_spec_from_a_tree(fragment):
    spec = schema.ensemble_spec({"n": 5, "seed": 3, "stop": {"time_s": 1.0}, "attitude": "fixed",
                                 "angular_speed_deg_s": {"kind": "uniform", "low": 0, "high": 10},
                                 "aero": {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 1e-3}},
                                fragment)
    assert spec.aero == ConstantDrag(1.2, 1e-3) and spec.n == 5 and spec.seed == 3
    assert spec.angular_speed_deg_s == Distribution.from_dict({"kind": "uniform", "low": 0.0, "high": 10.0})
    with pytest.raises(schema.SchemaError, match="pass the table"):
        schema.ensemble_spec({**MIN, "aero": {"kind": "table"}}, fragment)
