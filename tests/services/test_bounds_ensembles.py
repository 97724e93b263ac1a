"""Bounds on one ensemble request (issue 25, item 10): step size, step limit, estimated cost,
drift stations, history samples, and inputs the API accepted that then failed in the worker.

Each refusal is a 422 whose ``field`` is the key path and whose message names the limit's
setting; nothing is stored (no ensemble row, no job).
"""

from __future__ import annotations

import contextlib
import glob
import tomllib

import pytest
from sqlalchemy import func, select

from tests.services.conftest import REPO, wait_for
from tests.services.meshes import box_stl

DRAG = {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 2.5e-4}


@pytest.fixture(scope="module")
def fragment(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("bounds-box.stl", box_stl((0.021, 0.014, 0.011)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "bounds-box"},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


def _body(fragment, **over):
    body = {"fragment_id": fragment["id"], "aero": DRAG, "n": 8, "seed": 3,
            "stop": {"horizontal_speed_m_s": 1000.0, "time_s": 0.2}}
    body.update(over)
    return body


def _counts(settings):
    from services.catalog.db import session_scope
    from services.catalog.ensembles.models import Ensemble
    from services.catalog.jobs.models import Job

    with session_scope(settings.database_url_value) as s:
        return (s.scalar(select(func.count()).select_from(Ensemble)),
                s.scalar(select(func.count()).select_from(Job)))


def _refused(client, settings, body, field, *needles, url="/ensembles"):
    before = _counts(settings)
    r = client.post(url, json=body)
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err.get("field") == field, err
    for needle in needles:
        assert needle in err["message"], (needle, err["message"])
    assert _counts(settings) == before, "a refused request stored something"
    return err["message"]


@contextlib.contextmanager
def tighter(app, settings, **limits):
    """The app's settings with some limits changed, for the duration of the block."""
    from services.api.deps import get_settings_dep

    changed = settings.model_copy(update=limits)
    app.dependency_overrides[get_settings_dep] = lambda: changed
    try:
        yield changed
    finally:
        app.dependency_overrides.pop(get_settings_dep, None)


# ---------------------------------------------------------------------------- item 1: compute


def test_a_step_below_the_minimum_is_refused(client, settings, fragment):
    msg = _refused(client, settings, _body(fragment, integrator={"dt_s": 1e-300}),
                   "integrator.dt_s", "FRAGCAT_MIN_DT_S", "1e-07")
    assert "1e-300" in msg


def test_a_step_limit_above_the_maximum_is_refused(client, settings, fragment):
    _refused(client, settings, _body(fragment, integrator={"max_steps": 10**12}),
             "integrator.max_steps", "FRAGCAT_MAX_MEMBER_STEPS", "100000000")


def test_the_estimated_cost_is_bounded_and_the_message_says_what_to_change(app, client, settings, fragment):
    # without stop.time_s a member may take integrator.max_steps (20,000,000) steps
    body = _body(fragment, n=100, stop={"horizontal_speed_m_s": 1000.0})
    with tighter(app, settings, max_ensemble_steps=10**9):
        msg = _refused(client, settings, body, "n", "FRAGCAT_MAX_ENSEMBLE_STEPS", "2e+09 member-steps",
                       "100 members x 20000000 steps", "1e+09", "at most 50 members",
                       "integrator.max_steps", "stop.time_s")
        assert "estimated cost" in msg
        # the same request bounded by stop.time_s (0.2 s / 1e-5 s = 20,000 steps a member) passes
        r = client.post("/ensembles", json=_body(fragment, n=100))
        assert r.status_code == 202, r.text
    assert wait_for(client, r.json()["url"])["status"] == "done"


def test_the_issues_request_is_refused_at_the_default_limits():
    """n = 100,000 members of a flight bounded only by max_steps (20,000,000): 2e12 member-steps."""
    from fragmodel import schema
    from services.catalog.ensembles.limits import EnsembleLimits, check_cost
    from services.catalog.errors import Invalid

    tree = schema.decode_ensemble({"n": 100_000, "stop": {"horizontal_speed_m_s": 1000.0}}, where="")
    with pytest.raises(Invalid, match="FRAGCAT_MAX_ENSEMBLE_STEPS") as exc:
        check_cost(tree, 100_000, EnsembleLimits())
    assert "2e+12" in exc.value.message and "at most 25000 members" in exc.value.message


def test_extend_is_bounded_by_the_same_estimate(app, client, settings, fragment):
    r = client.post("/ensembles", json=_body(fragment, n=20, seed=5))
    assert r.status_code == 202, r.text
    e = wait_for(client, r.json()["url"])
    assert e["status"] == "done", e
    with tighter(app, settings, max_ensemble_steps=2_000_000):  # 100 members of 20,000 steps
        msg = _refused(client, settings, {"additional": 200}, "additional", "FRAGCAT_MAX_ENSEMBLE_STEPS",
                       "220 members x 20000 steps", "at most 100 members", url=e["url"] + "/extend")
        assert "stop.time_s" in msg
        again = client.get(e["url"]).json()
        assert again["n_requested"] == 20 and again["status"] == "done", again
        ok = client.post(e["url"] + "/extend", json={"additional": 80})
        assert ok.status_code == 202, ok.text
    assert wait_for(client, e["url"])["n_done"] == 100


def test_the_bundled_examples_and_the_default_request_are_under_the_limits():
    from fragmodel import schema
    from services.catalog.ensembles.limits import EnsembleLimits, check_cost, check_request

    limits = EnsembleLimits()
    files = sorted(glob.glob(str(REPO / "examples" / "*study*.toml")))
    assert files
    for path in files:
        with open(path, "rb") as fh:
            d = tomllib.load(fh)
        tree = {k: d[k] for k in ("initial", "stop", "environment", "integrator") if k in d}
        tree.update(d["ensemble"])
        tree["output"] = {"drift_stations_m": d.get("analyses", {}).get("drift_stations_m", [])}
        canonical = schema.decode_ensemble(tree, where="")
        check_request(canonical, limits)
        check_cost(canonical, int(canonical["n"]), limits)
    # the default request (no time stop, max_steps 20,000,000) of 25,000 members passes
    default = schema.decode_ensemble({"n": 1, "stop": {"horizontal_speed_m_s": 1000.0}}, where="")
    check_request(default, limits)
    assert check_cost(default, 25_000, limits) == 25_000 * 20_000_000


# ---------------------------------------------------------------------------- item 3: output


def test_too_many_drift_stations_are_refused(client, settings, fragment):
    stations = [float(k) for k in range(1, 202)]
    _refused(client, settings, _body(fragment, output={"drift_stations_m": stations}),
             "output.drift_stations_m", "201 stations", "at most 200", "FRAGCAT_MAX_DRIFT_STATIONS")
    # the every/to spelling: 10,000 stations pass the library's own rule, not the service's
    _refused(client, settings,
             _body(fragment, output={"drift_station_every_m": 0.01, "drift_station_to_m": 100.0}),
             "output.drift_stations_m", "FRAGCAT_MAX_DRIFT_STATIONS")


def test_a_history_of_every_step_of_an_unbounded_flight_is_refused(client, settings, fragment):
    body = _body(fragment, stop={"horizontal_speed_m_s": 1000.0}, output={"history_every": 1})
    msg = _refused(client, settings, body, "output.history_every", "FRAGCAT_MAX_HISTORY_SAMPLES",
                   "20000001 samples", "at least 5")
    assert "integrator.max_steps" in msg and "stop.time_s" in msg
    # every step of a flight bounded by stop.time_s (0.2 s: 20,001 samples) is fine
    ok = client.post("/ensembles", json=_body(fragment, n=2, output={"history_every": 1}))
    assert ok.status_code == 202, ok.text


def test_the_history_endpoint_pages_its_samples(app, client, settings, fragment):
    r = client.post("/ensembles", json=_body(fragment, n=2, seed=9, output={"history_every": 10}))
    e = wait_for(client, r.json()["url"])
    assert e["status"] == "done", e
    url = e["url"] + "/members/0/history"
    whole = client.get(url).json()
    count = whole["count"]
    assert count == len(whole["time_s"]) > 100 and whole["offset"] == 0 and whole["next_offset"] is None
    with tighter(app, settings, history_page_samples=100):
        first = client.get(url).json()
        assert len(first["time_s"]) == 100 and first["count"] == count and first["next_offset"] == 100
        assert first["position_m"] == whole["position_m"][:100]
        last = client.get(url, params={"offset": 100, "limit": 1000}).json()
        assert len(last["time_s"]) == min(100, count - 100), "a page never exceeds the service's page size"
        assert last["time_s"] == whole["time_s"][100:200]
    bad = client.get(url, params={"limit": 0})
    assert bad.status_code == 422 and "limit" in bad.text


# ---------------------------------------------------------------------------- item 4: worker failures


def test_an_initial_speed_that_overflows_is_refused(client, settings, fragment):
    # before: accepted, and every batch failed ("initial_states row 0 is not finite")
    _refused(client, settings, _body(fragment, initial={"velocity_m_s": [1e300, 0.0, 0.0]}),
             "initial.velocity_m_s", "1e+300", "at most 100000 m/s")


def test_a_speed_spread_that_draws_negative_speeds_is_refused(client, settings, fragment):
    # before: accepted, and the batch failed ("member 0 drew a non-positive initial speed")
    msg = _refused(client, settings, _body(fragment, speed_sigma_m_s=1000.0), "speed_sigma_m_s",
                   "2500", "non-positive")
    assert "277.778" in msg and "a ninth" in msg  # 2500 / 9
    ok = client.post("/ensembles", json=_body(fragment, n=4, speed_sigma_m_s=250.0))
    assert ok.status_code == 202, ok.text
    assert wait_for(client, ok.json()["url"])["status"] == "done"


@pytest.fixture(scope="module")
def imported_table(client, fragment):
    from tests.services.test_issue9_warnings import drag_table_csv

    r = client.post(f"/fragments/{fragment['id']}/aero-databases:import",
                    files={"file": ("bounds-table.csv", drag_table_csv(), "text/csv")})
    assert r.status_code in (200, 201), r.text
    return wait_for(client, f"/fragments/{fragment['id']}/aero-databases/{r.json()['id']}")


def test_rate_damping_on_a_table_without_rate_derivatives_is_refused(client, settings, fragment,
                                                                     imported_table):
    assert imported_table["status"] == "ready", imported_table
    body = _body(fragment, aero={"kind": "table", "rate_damping": True},
                 aero_database_id=imported_table["id"])
    # before: accepted, and every batch failed ("rate_damping is on but the coefficient table has no
    # damping derivatives")
    _refused(client, settings, body, "aero.rate_damping", "no rate (damping) derivatives",
             "rate_damping false")
    # the same table without rate damping flies
    ok = client.post("/ensembles", json=_body(fragment, n=4, aero={"kind": "table"},
                                              aero_database_id=imported_table["id"]))
    assert ok.status_code == 202, ok.text
    assert wait_for(client, ok.json()["url"])["status"] == "done"


def test_a_table_of_another_fragment_or_one_not_ready_is_refused(client, settings, fragment, imported_table):
    """Already refused before this issue (kept here with the other submission checks): a table
    of another fragment (422 naming aero_database_id) and a table still being computed (409)."""
    other = client.post(
        "/fragments",
        files={"mesh": ("bounds-other.stl", box_stl((0.012, 0.011, 0.01)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "bounds-other"},
    ).json()
    before = _counts(settings)
    r = client.post("/ensembles", json=_body(other, aero=None, aero_database_id=imported_table["id"]))
    assert r.status_code == 422 and r.json()["error"]["field"] == "aero_database_id", r.text
    assert "belongs to fragment" in r.json()["error"]["message"]
    assert _counts(settings) == before
    building = client.post(f"/fragments/{other['id']}/aero-databases",
                           json={"method": "newtonian", "mach": [3.0], "step_deg": 15.0})
    assert building.status_code == 202, building.text
    r = client.post("/ensembles", json=_body(other, aero=None, aero_database_id=building.json()["id"]))
    if client.get(building.json()["url"]).json()["status"] != "ready":
        assert r.status_code == 409 and "not ready" in r.json()["error"]["message"], r.text
