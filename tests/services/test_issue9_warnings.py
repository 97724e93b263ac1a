"""Issue 9 items 3, 4 and 11: science warnings, the full member export, tumbling without histories.

A table of Mach 3-4 flown at 2.5 km/s (Mach 7.2 at sea level) ended ``done`` with ``error: null``
and only the server's stderr said that every trajectory evaluated it outside its Mach range. The
warnings are now counted per kind on the ensemble (API body, stored summary, catalogue summary)
and on the table; the member export has every column of the library's ``MEMBER_COLUMNS``, and an
ensemble without histories says that its members could not be classified.
"""

from __future__ import annotations

import io
import math

import numpy as np
import pytest

from tests.services.conftest import wait_for
from tests.services.meshes import box_stl


def drag_table_csv(mach=(3.0, 4.0), step_deg=30.0, cd=1.1) -> bytes:
    """CSV of a table with drag ``-cd d`` along the flight direction d and a small restoring
    moment ``0.02 (x_body x d)`` (so attitude matters), reference 2.5e-4 m^2 and 0.02 m."""
    import tempfile
    from pathlib import Path

    from fragmodel.aero import CoefficientTable, direction_grid

    a, b = direction_grid(step_deg)
    t = CoefficientTable(
        mach=list(mach),
        alpha_deg=a,
        beta_deg=b,
        coefficients=np.zeros((len(mach), a.size, b.size, 6)),
        reference_area_m2=2.5e-4,
        reference_length_m=0.02,
    )
    d = t.directions()
    coef = np.concatenate([-cd * d, 0.02 * np.cross([1.0, 0.0, 0.0], d)], axis=-1)
    t = CoefficientTable(
        mach=list(mach),
        alpha_deg=a,
        beta_deg=b,
        coefficients=np.broadcast_to(coef, t.coefficients.shape),
        reference_area_m2=2.5e-4,
        reference_length_m=0.02,
    )
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "t.csv"
        t.to_csv(p)
        return p.read_bytes()


@pytest.fixture(scope="module")
def fragment(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("warn-box.stl", box_stl((0.018, 0.012, 0.009)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "warn-box"},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


@pytest.fixture(scope="module")
def mach34(client, fragment):
    r = client.post(
        f"/fragments/{fragment['id']}/aero-databases:import",
        files={"file": ("mach34.csv", drag_table_csv(), "text/csv")},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


def _ensemble(client, fragment, table, **over):
    body = {
        "fragment_id": fragment["id"],
        "aero_database_id": table["id"],
        "n": 6,
        "seed": 3,
        "stop": {"distance_m": 10.0, "time_s": 0.002},
        "angular_speed_deg_s": {"kind": "uniform", "low": 0.0, "high": 3000.0},
        "output": {"drift_stations_m": [2.0, 8.0]},
    }
    body.update(over)
    r = client.post("/ensembles", json=body)
    assert r.status_code in (200, 202), r.text
    e = wait_for(client, r.json()["url"])
    assert e["status"] == "done", e
    return e


@pytest.fixture(scope="module")
def no_history(client, fragment, mach34):
    return _ensemble(client, fragment, mach34)


@pytest.fixture(scope="module")
def with_history(client, fragment, mach34):
    return _ensemble(
        client,
        fragment,
        mach34,
        stop={"distance_m": 4.0},
        output={"history_every": 5, "drift_stations_m": [2.0]},
    )


def _kinds(warnings) -> dict:
    return {w["kind"]: w for w in warnings}


def test_mach_clamped_warning_through_the_api(client, fragment, no_history):
    e = no_history
    assert e["error"] is None
    w = _kinds(e["warnings"])
    assert "mach_clamped" in w, e["warnings"]
    assert w["mach_clamped"]["count"] == 6, "every member flies at Mach ~7 against a Mach 3-4 table"
    assert w["mach_clamped"]["evaluations"] > 6 * 100, "every step's load evaluations were clamped"
    assert "[3, 4]" in w["mach_clamped"]["message"]
    assert _kinds(e["summary"]["warnings"]) == w, "the stored summary carries the same warnings"
    got = client.get(f"/ensembles/{e['id']}").json()
    assert _kinds(got["warnings"]) == w
    cat = client.get("/catalogue/summary", params={"limit": 1000}).json()["data"]
    row = next(r for r in cat if r["fragment"]["id"] == fragment["id"])
    assert row["ensemble"] is not None and "mach_clamped" in _kinds(row["ensemble"]["warnings"])
    members = client.get(e["members_url"]).json()["data"]
    assert all(m["mach_clamped_evaluations"] > 0 for m in members), members[0]


def test_members_short_of_stations_and_stop_distance_are_counted(no_history):
    """0.002 s at 2.5 km/s is ~5 m: no member reaches the 8 m station or the 10 m stop distance."""
    w = _kinds(no_history["warnings"])
    assert w["station_not_reached"]["count"] == 6, w
    assert w["station_not_reached"]["stations"] == [{"x_m": 2.0, "members": 0}, {"x_m": 8.0, "members": 6}]
    assert w["stop_distance_not_reached"]["count"] == 6 and w["stop_distance_not_reached"][
        "stop_reasons"
    ] == {"time": 6}


def test_tumbling_without_histories_says_so(client, no_history, with_history):
    t = no_history["summary"]["tumbling"]
    assert t["classified"] is False and "history_every > 0" in t["reason"], t
    w = _kinds(no_history["warnings"])
    assert (
        w["tumbling_not_classified"]["count"] == 6
        and "history_every" in w["tumbling_not_classified"]["message"]
    )
    t = with_history["summary"]["tumbling"]
    assert t["classified"] is True and t["n"] == 6 and t["n_unclassified"] == 0, t
    assert "tumbling_not_classified" not in _kinds(with_history["warnings"])


def test_unknown_tumbling_filter_is_refused_with_the_valid_values(client, with_history):
    r = client.get(with_history["members_url"], params={"tumbling": "min_axis"})
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["field"] == "tumbling" and "max, min, other, unclassified" in err["message"], err
    everyone = client.get(with_history["members_url"]).json()["count"]
    counts = [
        client.get(with_history["members_url"], params={"tumbling": c}).json()["count"]
        for c in ("max", "min", "other", "unclassified")
    ]
    assert sum(counts) == everyone == 6 and counts[3] == 0, counts


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_member_export_is_every_library_column_bit_for_bit(client, app, with_history, fmt):
    """The export has exactly the library's columns (``flat_column_names``), in its order, and
    the values of the same members flown again by ``run_members`` with the stored spec."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    from fragmodel.ensemble.run import run_members
    from services.catalog.ensembles.models import Ensemble
    from services.catalog.ensembles.spec import _science

    e = with_history
    r = client.get(e["members_url"], params={"format": fmt})
    assert r.status_code == 200, r.text
    if fmt == "csv":
        table = pacsv.read_csv(io.BytesIO(r.content))
    else:
        table = pq.read_table(io.BytesIO(r.content))
    with app.state.sessions() as s:
        spec = _science(session=s, blobs=app.state.blobs, ensemble=s.get(Ensemble, e["id"]))
    ref = run_members(spec, indices=np.arange(6), workers=1, progress=False).flat_columns()
    from fragmodel.ensemble.results import csv_column_name, flat_column_names

    # the CSV names angular speeds in deg/s (issue 25, item 7); Parquet keeps the library's rad/s
    named = csv_column_name if fmt == "csv" else str
    missing = [c for c in ref if named(c) not in table.column_names]
    assert not missing, f"library columns missing from the export: {missing}"
    assert [named(c) for c in ref] == table.column_names, "the same columns in the library's order"
    assert table.column_names == [named(c) for c in flat_column_names([2.0])], "one list: MEMBER_COLUMNS"
    if fmt == "csv":
        got = table.column("final_angular_speed_deg_s").to_numpy(zero_copy_only=False)
        assert np.array_equal(got, np.degrees(np.asarray(ref["final_angular_speed_rad_s"], dtype=float)))
    for name in (
        "mach_clamped_evaluations",
        "tumbling_alignment_max_axis",
        "tumbling_alignment_mid_axis",
        "tumbling_alignment_min_axis",
        "distance_m",
        "final_quaternion_w",
        "station_drift_m@2m",
    ):
        got = table.column(name).to_numpy(zero_copy_only=False)
        want = np.asarray(ref[name])
        assert np.array_equal(got.astype(float), want.astype(float), equal_nan=True), (name, got, want)
    assert np.all(np.asarray(ref["tumbling_alignment_max_axis"]) >= 0), "classified members have alignments"


def test_warnings_of_counts_failed_and_step_limited_members():
    from services.catalog.ensembles.summaries import warnings_of

    cols = {
        "stop_reason": ["failed", "max_steps", "distance", "failed"],
        "mach_clamped_evaluations": [0, 0, 0, 0],
        "station_drift_m": np.full((4, 0), math.nan),
        "tumbling": ["max", "min", "other", "other"],
    }
    w = _kinds(warnings_of(cols, spec={"stop": {"distance_m": 5.0}, "output": {"history_every": 3}}))
    assert w["members_failed"]["count"] == 2 and w["max_steps"]["count"] == 1
    assert w["stop_distance_not_reached"]["count"] == 3
    assert set(w) == {"members_failed", "max_steps", "stop_distance_not_reached"}


def test_table_warnings_reach_the_table_and_its_ensembles(client, fragment):
    """A computed table with a Mach number below the surrogate's range is scaled, not computed."""
    r = client.post(
        f"/fragments/{fragment['id']}/aero-databases", json={"mach": [0.8, 3.0], "step_deg": 30.0}
    )
    assert r.status_code in (200, 202), r.text
    t = wait_for(client, r.json()["url"])
    assert t["status"] == "ready", t
    w = _kinds(t["warnings"])
    assert w["subsonic_extrapolated"]["mach"] == [0.8] and "0.8" in w["subsonic_extrapolated"]["message"], t
    e = _ensemble(client, fragment, t, n=2, stop={"time_s": 0.0005}, output={})
    assert _kinds(e["warnings"])["subsonic_extrapolated"]["source"] == "aero_database"
