"""EnsembleSpec sampling: seed streams, batch independence, extension, distributions."""

import json

import numpy as np
import pytest

from fragmodel import frames
from fragmodel.ensemble import Distribution, EnsembleSpec, member_rng, sample_members
from fragmodel.flight import ConstantDrag, FlightConfig, NoAero, StopConditions


@pytest.fixture()
def spec(fragment, table, short_config):
    return EnsembleSpec(fragment, table, short_config, n=20, seed=2020,
                        angular_speed_deg_s={"kind": "loguniform", "low": 1e3, "high": 1e5},
                        speed_sigma_m_s=50.0, direction_cone_deg=3.0,
                        scale={"kind": "uniform", "low": 0.5, "high": 1.5})


def test_member_stream_is_the_spawn_key_stream():
    a = member_rng(7, 3).random(5)
    b = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(3,))).random(5)
    assert np.array_equal(a, b)


def test_members_do_not_depend_on_batch_order_or_n(spec):
    full, sfull = sample_members(spec, np.arange(20))
    some, ssome = sample_members(spec, [13, 2, 7])
    assert np.array_equal(some, full[[13, 2, 7]]) and np.array_equal(ssome, sfull[[13, 2, 7]])
    bigger = spec.with_(n=35)
    ext, sext = sample_members(bigger, np.arange(35))
    assert np.array_equal(ext[:20], full) and np.array_equal(sext[:20], sfull), \
        "extending N -> N+K keeps the first N members bit-identical"
    other_seed = spec.with_(seed=2021)
    assert not np.array_equal(sample_members(other_seed, [0])[0], full[:1])


def test_common_random_numbers_across_cases(spec):
    """Cases that differ only in the angular speed share orientations and spin axes."""
    a, _ = sample_members(spec, np.arange(10))
    b, _ = sample_members(spec.with_(angular_speed_deg_s=Distribution.fixed(1e4)), np.arange(10))
    assert np.array_equal(a[:, 6:10], b[:, 6:10])
    axes_a = a[:, 10:13] / np.linalg.norm(a[:, 10:13], axis=1, keepdims=True)
    axes_b = b[:, 10:13] / np.linalg.norm(b[:, 10:13], axis=1, keepdims=True)
    assert np.allclose(axes_a, axes_b, rtol=0, atol=1e-15)
    assert np.allclose(np.degrees(np.linalg.norm(b[:, 10:13], axis=1)), 1e4, rtol=1e-14)


def test_uniform_attitude_is_haar(fragment, table, short_config):
    s = EnsembleSpec(fragment, table, short_config, n=3000, seed=5)
    st, _ = sample_members(s, np.arange(3000))
    q = st[:, 6:10]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-14)
    c = frames.quat_to_matrix(q)
    # Haar measure: E[C_ij] = 0 and E[C_ij^2] = 1/3; per entry sd of the mean = sqrt(1/3/3000) = 0.0105
    assert np.all(np.abs(c.mean(axis=0)) < 5 * 0.0105), c.mean(axis=0)
    assert np.allclose((c ** 2).mean(axis=0), 1 / 3, atol=0.03)


def test_spreads_follow_their_definitions(fragment, table, short_config):
    n = 4000
    s = EnsembleSpec(fragment, table, short_config, n=n, seed=11, velocity_m_s=[2500.0, 0, 0],
                     speed_sigma_m_s=100.0, direction_cone_deg=10.0,
                     angular_speed_deg_s={"kind": "list", "values": [0.0, 1e3]},
                     scale={"kind": "lognormal", "median": 1.0, "sigma": 0.2})
    st, sc = sample_members(s, np.arange(n))
    v = st[:, 3:6]
    speed = np.linalg.norm(v, axis=1)
    assert abs(speed.mean() - 2500.0) < 5 * 100.0 / np.sqrt(n), "normal speed mean within 5 SE"
    assert abs(speed.std() - 100.0) < 5 * 100.0 / np.sqrt(2 * n), "normal speed sd within 5 SE"
    cos_t = v[:, 0] / speed
    h = np.radians(10.0)
    assert np.all(cos_t >= np.cos(h) - 1e-12), "every direction inside the cone"
    # uniform on the cap: cos(theta) uniform on [cos h, 1]
    assert abs(cos_t.mean() - (1 + np.cos(h)) / 2) < 5 * (1 - np.cos(h)) / np.sqrt(12 * n)
    w = np.degrees(np.linalg.norm(st[:, 10:13], axis=1))
    assert set(np.round(w, 9)) == {0.0, 1000.0}
    assert abs(np.mean(w > 0) - 0.5) < 5 * 0.5 / np.sqrt(n)
    assert abs(np.median(np.log(sc))) < 5 * 1.2533 * 0.2 / np.sqrt(n), "lognormal median 1"
    assert np.all(st[:, 0:3] == 0.0)


def test_fixed_attitude_and_fixed_omega(fragment, table, short_config):
    q = frames.quat_normalize([0.9, 0.1, -0.3, 0.2])
    s = EnsembleSpec(fragment, table, short_config, n=4, seed=1, attitude="fixed", quaternion=q,
                     omega_body_rad_s=[1.0, 2.0, 3.0])
    st, sc = sample_members(s, np.arange(4))
    assert np.allclose(st[:, 6:10], q, atol=1e-15)
    assert np.array_equal(st[:, 10:13], np.tile([1.0, 2.0, 3.0], (4, 1)))
    assert np.array_equal(sc, np.ones(4))


def test_to_dict_round_trip(spec, fragment, table):
    d = spec.to_dict()
    text = json.dumps(d, sort_keys=True, allow_nan=False)
    back = EnsembleSpec.from_dict(json.loads(text), fragment, table)
    assert back.to_dict() == d
    assert np.array_equal(sample_members(back, np.arange(5))[0], sample_members(spec, np.arange(5))[0])
    with pytest.raises(ValueError, match="pass the table"):
        EnsembleSpec.from_dict(d, fragment)
    analytic = spec.with_(aero=ConstantDrag(1.0, 1e-3))
    back2 = EnsembleSpec.from_dict(analytic.to_dict(), fragment)
    assert back2.aero == ConstantDrag(1.0, 1e-3)


@pytest.mark.parametrize("kw, msg", [
    ({"n": 0}, "positive integer"),
    ({"seed": -1}, "non-negative"),
    ({"attitude": "random"}, "attitude must be one of"),
    ({"angular_speed_deg_s": {"kind": "normal", "mean": 0, "sigma": 1}}, "magnitude"),
    ({"direction_cone_deg": 120.0}, r"\[0, 90\]"),
    ({"scale": 0.0}, "positive"),
    ({"velocity_m_s": [0.0, 0.0, 0.0]}, "non-zero"),
    ({"angular_speed_deg_s": {"kind": "uniform", "low": 2, "high": 1}}, "low must not exceed high"),
])
def test_bad_specs_are_refused(fragment, table, kw, msg):
    cfg = FlightConfig(stops=StopConditions(time_s=1.0))
    args = dict(fragment=fragment, aero=table, config=cfg, n=3, seed=0)
    args.update(kw)
    with pytest.raises(ValueError, match=msg):
        EnsembleSpec(**args)


def test_distribution_dicts():
    for d in ({"kind": "fixed", "value": 2.0}, {"kind": "uniform", "low": 1.0, "high": 3.0},
              {"kind": "lognormal", "median": 2.0, "sigma": 0.5}, {"kind": "list", "values": [1.0, 2.0]}):
        assert Distribution.from_dict(d).to_dict() == d
    assert Distribution.from_dict(3).ppf(0.3) == 3.0
    u = Distribution.from_dict({"kind": "uniform", "low": 1.0, "high": 3.0})
    assert u.ppf(0.25) == 1.5
    with pytest.raises(ValueError, match="unknown key"):
        Distribution.from_dict({"kind": "fixed", "value": 1, "extra": 2}, "x")


@pytest.mark.parametrize("path, value, field", [
    (("output", "history_every"), "x", "output.history_every"),
    (("output", "history_every"), 2.5, "output.history_every"),
    (("aero", "rate_damping"), "false", "aero.rate_damping"),
    (("output", "drift_stations_m"), "20", "output.drift_stations_m"),
    (("output", "drift_stations_m"), [30.0, 20.0], "output.drift_stations_m"),
    (("integrator", "dt_s"), "fast", "integrator.dt_s"),
    (("integrator", "method"), "euler", "integrator.method"),
    (("integrator", "bogus"), 1, "integrator.bogus: unknown key"),
    (("integrator", "control", "safety_factor"), 0.9, "integrator.control.safety_factor: unknown key; "
                                                      "did you mean"),
    (("environment", "wind_m_s"), [1.0], "environment.wind_m_s"),
    (("environment", "atmosphere"), "mars", "environment.atmosphere"),
    (("stop", "distance_m"), -1.0, "stop.distance_m"),
    (("stop", "speed_kmh"), 1.0, "stop.speed_kmh: unknown key"),
    (("stop",), [], "stop"),
    (("aero", "cd"), "high", "aero.cd"),
    (("initial", "velocity_m_s"), ["a", "b", "c"], "initial.velocity_m_s[0]"),
    (("speed_sigma_m_s",), "wide", "speed_sigma_m_s"),
    (("direction_cone_deg",), None, "direction_cone_deg"),
])
def test_from_dict_errors_name_the_field(fragment, path, value, field):
    """Every refused spec dict names the field (the catalogue shows the message to API users)."""
    cfg = FlightConfig(stops=StopConditions(time_s=1.0))
    d = EnsembleSpec(fragment, ConstantDrag(1.0, 1e-3), cfg, n=3, seed=0).to_dict()
    target = d
    for k in path[:-1]:
        target = target[k]
    target[path[-1]] = value
    with pytest.raises(ValueError) as exc:
        EnsembleSpec.from_dict(d, fragment)
    assert field in str(exc.value), f"error for {'.'.join(path)} = {value!r} must name it: {exc.value}"
    assert "invalid literal" not in str(exc.value)


def test_from_dict_accepts_whole_number_floats_and_round_trips(fragment):
    cfg = FlightConfig(stops=StopConditions(time_s=1.0), history_every=5, rate_damping=False)
    d = EnsembleSpec(fragment, NoAero(), cfg, n=3, seed=0).to_dict()
    d["output"]["history_every"] = 5.0  # JSON clients may send a float
    back = EnsembleSpec.from_dict(d, fragment)
    assert back.config.history_every == 5 and isinstance(back.config.history_every, int)
    assert back.config.rate_damping is False
