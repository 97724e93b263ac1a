"""``upgrade`` then ``decode_ensemble`` on arbitrary version-1 shapes (stored specs and API
bodies, valid or not) either gives a canonical tree or raises SchemaError naming a path: never
another exception (which the API would answer with a 500)."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from fragmodel import schema
from tests.schema.strategies import _JUNK, section

_v1_initial = st.fixed_dictionaries({}, optional={
    "position_m": st.one_of(st.just([0.0, 0.0, 0.0]), _JUNK),
    "velocity_m_s": st.one_of(st.just([2000, 0, 0]), _JUNK),
    "quaternion": st.one_of(st.just([1, 0, 0, 0]), _JUNK),
    "omega_body_rad_s": st.one_of(st.just([0, 1, 0]), _JUNK),
    "bogus": _JUNK})
_options = st.fixed_dictionaries({}, optional={
    "environment": section("environment"), "integrator": section("integrator"),
    "rate_damping": st.one_of(st.booleans(), _JUNK),
    "drift_stations_m": st.one_of(st.just([10.0, 20.0]), _JUNK),
    "history_every": st.one_of(st.integers(0, 5), _JUNK), "extra": _JUNK})
_sampling = st.fixed_dictionaries({}, optional={
    "initial": st.one_of(_v1_initial, _JUNK), "attitude": st.sampled_from(["uniform", "fixed", "x"]),
    "angular_speed_deg_s": st.one_of(st.floats(0, 100), _JUNK), "scale": st.one_of(st.floats(0.5, 2), _JUNK),
    "speed_sigma_m_s": _JUNK, "direction_cone_deg": _JUNK, "nope": _JUNK})
_aero = st.one_of(st.none(), st.just({"kind": "none"}), st.just({"kind": "constant_drag", "cd": 1.0,
                                                                 "reference_area_m2": 1e-3}), _JUNK)
bodies = st.fixed_dictionaries({"n": st.one_of(st.integers(1, 5), _JUNK), "stop": section("stop")}, optional={
    "seed": _JUNK, "sampling": st.one_of(_sampling, _JUNK), "options": st.one_of(_options, _JUNK),
    "aero": _aero, "aero_database_id": st.one_of(st.none(), st.integers(1, 3)), "label": st.text(max_size=3)})
specs = st.fixed_dictionaries({"version": st.just(1), "n": st.integers(1, 5)}, optional={
    "seed": st.integers(0, 5), "initial": st.one_of(_v1_initial, _JUNK), "aero": _aero,
    "config": st.one_of(st.fixed_dictionaries({}, optional={"stops": section("stop"),
                                                            "environment": section("environment"),
                                                            "rate_damping": _JUNK, "history_every": _JUNK,
                                                            "zzz": _JUNK}), _JUNK),
    "scale": _JUNK, "attitude": _JUNK})


def _decode(d):
    try:
        up = schema.upgrade(d)
        up.pop("fragment_id", None)
        up.pop("aero_database_id", None)
        return schema.decode_ensemble(up)
    except schema.SchemaError as exc:
        assert str(exc).split(":", 1)[0], "the error names a path"
        return None


@settings(max_examples=400, deadline=None)
@given(body=st.one_of(bodies, specs))
def test_upgrade_and_decode_raise_only_schema_errors(body):
    t = _decode(body)
    if t is not None:
        assert schema.decode_ensemble(t) == t
