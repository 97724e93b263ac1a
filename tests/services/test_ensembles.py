"""Ensembles through HTTP: batches on the local runner, statistics, members, export, extension."""

from __future__ import annotations

import io

import numpy as np
import pytest
from sqlalchemy import func, select

from tests.services.conftest import wait_for
from tests.services.meshes import box_stl

STOP = {"horizontal_speed_m_s": 1000.0}
DRAG = {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 2.5e-4}


@pytest.fixture(scope="module")
def fragment(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("ens-box.stl", box_stl((0.02, 0.015, 0.01)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "ens-box", "tags": "ensemble"},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


def _body(fragment, **over):
    body = {
        "fragment_id": fragment["id"],
        "aero": DRAG,
        "n": 20,
        "seed": 7,
        "stop": STOP,
        "angular_speed_deg_s": {"kind": "uniform", "low": 0.0, "high": 2000.0},
        "output": {"drift_stations_m": [20.0, 50.0], "history_every": 20},
    }
    body.update(over)
    return body


def _jobs(settings, ensemble_id):
    from services.catalog.db import session_scope
    from services.catalog.jobs.models import Job

    with session_scope(settings.database_url_value) as s:
        return s.scalar(select(func.count()).select_from(Job).where(Job.ensemble_id == ensemble_id))


@pytest.fixture(scope="module")
def done_ensemble(client, fragment):
    r = client.post("/ensembles", json=_body(fragment))
    assert r.status_code == 202, r.text
    return wait_for(client, r.json()["url"])


def test_ensemble_runs_to_done_with_statistics(done_ensemble):
    e = done_ensemble
    assert e["status"] == "done", e
    assert e["n_done"] == e["n_requested"] == 20 and e["progress"] == 1.0
    s = e["summary"]
    assert s["n"] == 20 and s["distance_m"]["n"] == 20
    assert s["distance_m"]["min"] <= e["distance_p50_m"] <= e["distance_p95_m"] <= e["distance_max_m"]
    assert len(s["lateral_drift"]) == 2 and s["lateral_drift"][0]["x_m"] == 20.0


def test_the_stored_summary_is_exactly_the_summary_builders_block(client, done_ensemble):
    """One summary: the stored block is ``fragmodel.ensemble.summary.summarize`` of the members
    (the study's builder, same keys, bit-identical numbers) plus the catalogue's own keys; the
    rad/s query columns are the rad/s quantiles of the same members."""
    import pyarrow.parquet as pq

    from fragmodel.ensemble.results import MemberResults
    from fragmodel.ensemble.stats import quantile_block
    from fragmodel.ensemble.summary import SummaryOptions, summarize

    e = done_ensemble
    r = client.get(e["members_url"], params={"format": "parquet"})
    assert r.status_code == 200, r.text
    members = MemberResults.from_arrow(pq.read_table(io.BytesIO(r.content)))
    want = summarize(members, stations_m=[20.0, 50.0], options=SummaryOptions())
    stored = dict(e["summary"])
    assert {"refreshed_at", "warnings"} <= set(stored)
    own = {k: stored.pop(k) for k in ("refreshed_at", "warnings")}
    assert own["warnings"] == e["warnings"]
    assert stored == want, "the stored summary is the builder's output, nothing renamed or recomputed"
    assert "final_angular_speed_deg_s" in stored and "final_angular_speed_rad_s" not in stored
    omega = quantile_block(np.asarray(members["final_angular_speed_rad_s"], dtype=float))
    assert e["final_angular_speed_p50_rad_s"] == omega["median"]
    assert e["final_angular_speed_p95_rad_s"] == omega["p95"]


def test_constant_drag_distance_matches_the_one_dof_solution(done_ensemble, fragment):
    """Constant drag, default environment (constant atmosphere of report Table 3-1, no gravity):
    m dv/dx = -b v with b = 0.5 rho Cd A, so v(x) = v0 exp(-b x / m) and the 1000 m/s stop is at
    x = m / b ln(v0 / 1000) for every member whatever its attitude or spin."""
    rho = 101325.0 / (287.097 * 298.0)
    m = fragment["mass_kg"]
    b = 0.5 * rho * DRAG["cd"] * DRAG["reference_area_m2"]
    x_expected = m / b * np.log(2500.0 / 1000.0)
    d = done_ensemble["summary"]["distance_m"]
    assert d["max"] - d["min"] < 1e-6 * d["max"], "every member flies the same 1DOF path"
    assert d["median"] == pytest.approx(x_expected, rel=1e-3), (
        "exact exponential decay; 1e-3 allows for the integrator's tolerance and the stop-event location"
    )


def test_resubmission_returns_the_same_ensemble_without_new_jobs(client, fragment, done_ensemble, settings):
    n_jobs = _jobs(settings, done_ensemble["id"])
    r = client.post("/ensembles", json=_body(fragment))
    assert r.status_code == 200 and r.json()["id"] == done_ensemble["id"]
    assert _jobs(settings, done_ensemble["id"]) == n_jobs == 2, "20 members in batches of 10"


def test_members_pagination_filters_and_export(client, done_ensemble):
    url = done_ensemble["members_url"]
    p1 = client.get(url, params={"limit": 7}).json()
    p2 = client.get(url, params={"limit": 7, "offset": 7}).json()
    p3 = client.get(url, params={"limit": 7, "offset": 14}).json()
    idx = [m["member_index"] for m in p1["data"] + p2["data"] + p3["data"]]
    assert idx == list(range(20)) and p1["count"] == 20 and p1["stations_m"] == [20.0, 50.0]
    fast = client.get(url, params={"sort": "-initial_angular_speed_rad_s", "limit": 5}).json()["data"]
    spins = [m["initial_angular_speed_rad_s"] for m in fast]
    assert spins == sorted(spins, reverse=True)
    sub = client.get(url, params={"index_min": 5, "index_max": 9}).json()
    assert [m["member_index"] for m in sub["data"]] == [5, 6, 7, 8, 9]
    none = client.get(url, params={"stop_reason": "no-such-reason"}).json()
    assert none["count"] == 0
    csv = client.get(url, params={"format": "csv"})
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.strip().splitlines()
    assert len(lines) == 21 and "distance_m" in lines[0].split(",")
    pq = client.get(url, params={"format": "parquet"})
    import pyarrow.parquet as papq

    table = papq.read_table(io.BytesIO(pq.content))
    assert table.num_rows == 20
    assert np.allclose(
        sorted(table.column("distance_m").to_numpy()),
        sorted(m["distance_m"] for m in p1["data"] + p2["data"] + p3["data"]),
        rtol=0,
        atol=0,
    )


def test_history_member_and_figures(client, done_ensemble):
    eid = done_ensemble["id"]
    m = client.get(f"/ensembles/{eid}/members/3").json()
    assert m["member_index"] == 3 and m["has_history"]
    h = client.get(f"/ensembles/{eid}/members/3/history").json()
    t = np.asarray(h["time_s"])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and t[-1] == pytest.approx(m["time_s"])
    assert np.asarray(h["position_m"]).shape == (t.size, 3)
    assert client.get(f"/ensembles/{eid}/members/999/history").status_code == 404
    for name in (
        "distance_histogram",
        "angular_speed_histogram",
        "drift_boxplots",
        "trajectories",
        "velocity_distance",
    ):
        r = client.get(f"/ensembles/{eid}/figures/{name}.png")
        assert r.status_code == 200, (name, r.text)
        assert r.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert client.get(f"/ensembles/{eid}/figures/nope.png").status_code == 404


def test_extension_keeps_the_first_members(client, fragment):
    r = client.post("/ensembles", json=_body(fragment, n=10, seed=11))
    first = wait_for(client, r.json()["url"])
    before = client.get(first["members_url"], params={"limit": 100}).json()["data"]
    ext = client.post(f"/ensembles/{first['id']}/extend", json={"additional": 15})
    assert ext.status_code == 202 and ext.json()["n_requested"] == 25
    after_e = wait_for(client, first["url"])
    assert after_e["status"] == "done" and after_e["n_done"] == 25
    after = client.get(first["members_url"], params={"limit": 100}).json()["data"]
    assert [m["member_index"] for m in after] == list(range(25))
    assert after[:10] == before, "members 0..N-1 are untouched by an extension"
    # a fresh 25-member ensemble with the same seed has the same members (batching-independent draws)
    fresh = wait_for(client, client.post("/ensembles", json=_body(fragment, n=25, seed=11)).json()["url"])
    fresh_m = client.get(fresh["members_url"], params={"limit": 100}).json()["data"]
    assert [m["initial_state"] for m in fresh_m] == [m["initial_state"] for m in after]


@pytest.mark.parametrize(
    "over, status, needle",
    [
        ({"n": 0}, 422, "n"),
        ({"n": 10_000}, 422, "maximum"),
        ({"stop": {}}, 422, "stop"),
        ({"stop": {"warp": 9}}, 422, "stop.warp"),
        ({"angular_speed_deg_s": {"kind": "banana"}}, 422, "kind"),
        ({"aero": None}, 422, "aero"),
        ({"output": {"drift_station_m": [10.0]}}, 422, "drift_station_m"),
        ({"initial": {"speed": 3}}, 422, "initial.speed"),
        ({"environment": {"temperature": 300}}, 422, "temperature"),
        ({"output": {"drift_stations_m": "far"}}, 422, "drift_stations_m"),
        ({"output": {"history_every": "often"}}, 422, "history_every"),
        ({"speed_sigma_m_s": "lots"}, 422, "speed_sigma_m_s"),
        ({"stop": {"time_s": [1, 2]}}, 422, "time_s"),
        ({"fragment_id": 999999}, 404, "fragment"),
        ({"aero": None, "aero_database_id": 999999}, 404, "aero database"),
    ],
)
def test_bad_ensembles(client, fragment, over, status, needle):
    assert needle, "an empty needle is in every message: name the field the error must mention"
    r = client.post("/ensembles", json=_body(fragment, **over))
    assert r.status_code == status, r.text
    assert needle in r.json()["error"]["message"], r.json()


def test_extend_errors(client, done_ensemble):
    assert client.post("/ensembles/999999/extend", json={"additional": 3}).status_code == 404
    r = client.post(f"/ensembles/{done_ensemble['id']}/extend", json={"additional": 0})
    assert r.status_code == 422
    r = client.post(f"/ensembles/{done_ensemble['id']}/extend", json={"additional": 10_000})
    assert r.status_code == 422 and "maximum" in r.json()["error"]["message"]


def test_catalogue_summary_filters_on_p95_distance(client, fragment, done_ensemble):
    p95 = done_ensemble["distance_p95_m"]
    hit = client.get(
        "/catalogue/summary", params={"tag": "ensemble", "distance_p95_min_m": p95 * 0.99}
    ).json()
    assert [row["fragment"]["id"] for row in hit["data"]] == [fragment["id"]]
    assert hit["data"][0]["ensemble"]["distance_p95_m"] is not None
    miss = client.get(
        "/catalogue/summary", params={"tag": "ensemble", "distance_p95_min_m": p95 * 1.5}
    ).json()
    assert miss["count"] == 0


def test_list_ensembles_and_unknown_members(client, fragment, done_ensemble):
    listed = client.get("/ensembles", params={"fragment_id": fragment["id"], "status": "done"}).json()
    assert done_ensemble["id"] in [e["id"] for e in listed["data"]]
    assert all(e["fragment_id"] == fragment["id"] and e["status"] == "done" for e in listed["data"])
    assert client.get("/ensembles", params={"status": "exploded"}).status_code == 422
    assert client.get(f"/ensembles/{done_ensemble['id']}/members/20").status_code == 404
    assert client.get("/ensembles/999999").status_code == 404
    assert client.get("/ensembles/999999/members").status_code == 404
    assert client.get("/ensembles/999999/figures/distance_histogram.png").status_code == 404


def test_figures_and_history_that_need_missing_data(client, fragment):
    r = client.post("/ensembles", json=_body(fragment, n=3, seed=21, output={}))
    e = wait_for(client, r.json()["url"])
    assert e["status"] == "done"
    for name in ("drift_boxplots", "trajectories", "velocity_distance"):
        f = client.get(f"/ensembles/{e['id']}/figures/{name}.png")
        assert f.status_code == 409, (name, f.text)
        assert f.json()["error"]["code"] == "conflict"
    h = client.get(f"/ensembles/{e['id']}/members/0/history")
    assert h.status_code == 404 and "history_every" in h.json()["error"]["message"]
    assert client.get(f"/ensembles/{e['id']}/figures/distance_histogram.png").status_code == 200


def test_a_summary_of_the_old_format_is_cleared_by_migration_0005_and_recomputed_by_the_sweep(
        client, fragment, settings):
    """Summaries stored before the one summary builder (keys ``drift``,
    ``final_angular_speed_rad_s``) are unknown to today's readers: migration 0005 clears them
    and the reaper's sweep recomputes them from the stored members, identical to a fresh one."""
    import importlib.util
    from pathlib import Path

    from alembic.migration import MigrationContext
    from alembic.operations import Operations

    from services.catalog.db import session_factory
    from services.catalog.ensembles.models import Ensemble
    from services.catalog.jobs.execute import sweep

    r = client.post("/ensembles", json=_body(fragment, seed=70511))
    assert r.status_code == 202, r.text
    e = wait_for(client, r.json()["url"])
    assert e["status"] == "done", e
    fresh = dict(e["summary"])
    old = {"n": 20, "drift": [{"x_m": 20.0}], "final_angular_speed_rad_s": {"median": 1.0}}
    sessions = session_factory(settings.database_url_value)
    with sessions.begin() as s:
        s.get_one(Ensemble, e["id"]).summary = old
    path = Path(__file__).resolve().parents[2] / "migrations/versions/2026_12_20_summary_one_builder.py"
    spec = importlib.util.spec_from_file_location("m0005", path)
    m0005 = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m0005)
    assert m0005.old_format(old) and not m0005.old_format(fresh)
    from services.catalog.db import get_engine

    with get_engine(settings.database_url_value).connect() as conn:  # the upgrade on the live database
        with Operations.context(MigrationContext.configure(conn)):
            m0005.upgrade()
        conn.commit()
    with sessions() as s:
        assert s.get_one(Ensemble, e["id"]).summary is None, "cleared"
    assert sweep(sessions=sessions, publish=lambda ids: None, settings=settings) is not None
    again = client.get(e["url"]).json()["summary"]
    assert again is not None and "lateral_drift" in again and "drift" not in again
    fresh.pop("refreshed_at")
    again.pop("refreshed_at")
    assert again == fresh, "the recomputed summary is the one the ensemble had"
