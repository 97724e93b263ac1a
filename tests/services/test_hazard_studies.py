"""Hazard studies through HTTP (issue 24) on the embedded runner (spawned worker processes, real
PostgreSQL): the study assembled from batches equals ``fragmodel hazard``'s for the same
description and seed; extended from n to 4n it equals a fresh 4n study; bad input is refused
naming the key; the files are the library's files."""

from __future__ import annotations

import copy
import io

import numpy as np
import pytest
from sqlalchemy import func, select

from tests.hazard.helpers import comparable, library_json
from tests.hazard.test_run import CYL
from tests.services.conftest import wait_for

pytestmark = pytest.mark.filterwarnings("ignore::fragmodel.aero.table.MachClampWarning")


def _tree(n: int, seed: int, **over) -> dict:
    t = copy.deepcopy(CYL)
    t["ensemble"] = {"n": n, "seed": seed}
    t.update(over)
    return t


def _done(client, tree, timeout_s=240.0) -> dict:
    r = client.post("/hazard-studies", json=tree)
    assert r.status_code in (200, 202), r.text
    body = wait_for(client, r.json()["url"], timeout_s=timeout_s)
    assert body["status"] == "done", body
    return body


def _members(client, study) -> object:
    import pyarrow.parquet as pq

    r = client.get(f"{study['url']}/members?format=parquet")
    assert r.status_code == 200, r.text
    return pq.read_table(io.BytesIO(r.content))


@pytest.fixture(scope="module")
def study(client):
    return _done(client, _tree(120, 5))


def test_the_catalogue_study_is_the_library_study(client, study, settings, tmp_path):
    summary = client.get(study["summary_url"]).json()
    local = library_json(_tree(120, 5), tmp_path / "local")
    assert comparable(summary) == comparable(local)
    assert study["n_done"] == 120 and study["progress"] == 1.0 and study["summary_n"] == 120
    assert study["hfd_m"] == summary["hfd_m"]["value"]
    # five batches of 25 members (FRAGCAT_HAZARD_BATCH_SIZE), each stored once
    from services.catalog.db import session_scope
    from services.catalog.hazard.models import HazardBatch
    from services.catalog.jobs.models import Job

    with session_scope(settings.database_url_value) as s:
        ranges = s.execute(
            select(HazardBatch.start, HazardBatch.stop)
            .where(HazardBatch.study_id == study["id"])
            .order_by(HazardBatch.start)
        ).all()
        kinds = dict(
            s.execute(
                select(Job.kind, func.count()).where(Job.hazard_study_id == study["id"]).group_by(Job.kind)
            ).all()
        )
    assert [tuple(r) for r in ranges] == [(s, s + 25) for s in range(0, 100, 25)] + [(100, 120)]
    assert kinds == {"hazard_prepare": 1, "hazard_batch": 5, "hazard_assemble": 1}


def test_the_files_are_the_library_files(client, study, tmp_path):
    import xarray as xr

    assert {"hazard.json", "hazard.nc", "members.parquet", "crossings.parquet", "report.html"} <= set(
        study["files"]
    )
    assert study["figures"] and all(f.startswith("fig_") for f in study["figures"])
    nc = client.get(study["map_url"])
    assert nc.status_code == 200 and nc.headers["content-type"] == "application/x-netcdf"
    (tmp_path / "m.nc").write_bytes(nc.content)
    with xr.open_dataset(tmp_path / "m.nc", engine="h5netcdf") as ds:
        assert (
            ds["hazardous_inflight_density_m2"].attrs["units"] == "m-2"
            or "units" in ds["hazardous_inflight_density_m2"].attrs
        )
        assert ds.sizes["azimuth_deg"] == CYL["grid"]["sectors"]
    png = client.get(f"{study['url']}/figures/{study['figures'][0]}.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    members = _members(client, study)
    assert members.num_rows == 120 and members.column("member").to_pylist() == list(range(120))
    csv = client.get(f"{study['url']}/members?format=csv")
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.strip().splitlines()
    assert len(lines) == 121 and lines[0].split(",")[0].strip('"') == "member"
    assert client.get(f"{study['url']}/figures/nope.png").status_code == 404
    assert client.get(f"{study['url']}/files/..%2Fetc").status_code in (404, 422)


def test_resubmission_finds_the_same_study(client, study):
    r = client.post("/hazard-studies", json=_tree(120, 5))
    assert r.status_code == 200 and r.json()["id"] == study["id"]
    listed = client.get("/hazard-studies?status=done").json()
    assert study["id"] in [s["id"] for s in listed["data"]]


def test_extended_from_n_to_4n_equals_a_fresh_4n_study(client, study):
    """30 members extended by 90 against the module's fresh study of 120 (same seed)."""
    small = _done(client, _tree(30, 5))
    first = client.get(small["summary_url"]).json()
    r = client.post(f"{small['url']}/extend", json={"additional": 90})
    assert r.status_code == 202, r.text
    assert r.json()["n_requested"] == 120
    # the summary of 30 stays readable while the study grows
    assert client.get(small["summary_url"]).json()["n_members"] == 30
    extended = wait_for(client, small["url"], timeout_s=240.0)
    assert extended["status"] == "done" and extended["summary_n"] == 120
    fresh = study
    assert fresh["id"] != extended["id"]
    a, b = client.get(extended["summary_url"]).json(), client.get(fresh["summary_url"]).json()
    assert comparable(a) == comparable(b)
    assert a["n_members"] == 120 and first["n_members"] == 30
    ma, mb = _members(client, extended), _members(client, fresh)
    assert ma.equals(mb)


def test_a_catalogue_fragment_flies_as_its_bundled_shape(client):
    """The example mesh uploaded as a fragment, flown as a catalogue shape (its table built on the
    aero queue from [aero]), gives the study of the bundled example shape, number for number."""
    from fragmodel.geometry import example_fragment_path
    from fragmodel.geometry.fragment import EXAMPLE_FRAGMENT_LENGTH_UNIT

    with open(example_fragment_path(), "rb") as f:
        r = client.post(
            "/fragments",
            files={"mesh": ("example.stl", f.read(), "model/stl")},
            data={
                "length_unit": EXAMPLE_FRAGMENT_LENGTH_UNIT,
                "density_kg_m3": "7800",
                "name": "hazard-example",
            },
        )
    assert r.status_code in (200, 201), r.text
    frag = r.json()
    bundled = _done(client, _tree(60, 21, shapes=[{"kind": "example", "name": "example"}]))
    stored = _done(
        client,
        _tree(60, 21, shapes=[{"kind": "catalogue", "fragment_id": frag["id"], "name": "example"}]),
    )
    a, b = client.get(bundled["summary_url"]).json(), client.get(stored["summary_url"]).json()
    for key in ("hfd_m", "p_hit_range_m", "furthest_hazardous_m", "convergence", "flights"):
        assert a[key] == b[key], key
    assert b["shapes"][0]["fragment_id"] == frag["id"] and b["shapes"][0]["kind"] == "catalogue"
    assert stored["shapes"][0]["mass_kg"] == pytest.approx(bundled["shapes"][0]["mass_kg"], rel=1e-12)


@pytest.mark.parametrize(
    ("change", "status", "field"),
    [
        (lambda t: t["source"].update(wall_thickness_m=-0.01), 422, "source.wall_thickness_m"),
        (lambda t: t["source"].update(wall_thickness_m="0.01"), 422, "wall_thickness_m"),
        (lambda t: t["source"].update(colour="red"), 422, "colour"),
        (
            lambda t: t.update(shapes=[{"kind": "mesh", "mesh": "/etc/passwd", "length_unit": "m"}]),
            422,
            "shapes[0].mesh",
        ),
        (lambda t: t.update(shapes=[{"kind": "example", "table": "/tmp/t.npz"}]), 422, "shapes[0].table"),
        (lambda t: t.update(source={"kind": "zones", "csv": "zones.csv"}), 422, "source.csv"),
        (lambda t: t.update(ensemble={"n": 10**7}), 422, "ensemble.n"),
        (lambda t: t.update(shapes=[{"kind": "catalogue", "fragment_id": 99999}]), 404, None),
        (lambda t: t["grid"].update(growth=0.0), 422, "grid.growth"),
    ],
)
def test_bad_input_is_refused_naming_the_key(client, change, status, field):
    tree = _tree(10, 1)
    change(tree)
    before = client.get("/hazard-studies").json()["count"]
    r = client.post("/hazard-studies", json=tree)
    assert r.status_code == status, r.text
    if field is not None:
        assert field in r.text, r.text
    assert client.get("/hazard-studies").json()["count"] == before  # nothing half-written


def test_unknown_and_unfinished_studies(client, settings):
    assert client.get("/hazard-studies/999999").status_code == 404
    assert client.get("/hazard-studies/999999/summary").status_code == 404
    r = client.post("/hazard-studies", json=_tree(400, 31))
    assert r.status_code == 202
    study = r.json()
    early = client.get(study["summary_url"])
    assert early.status_code == 409 and "members" in early.json()["error"]["message"], early.text
    assert client.get(study["map_url"]).status_code == 409
    assert client.post(f"{study['url']}/extend", json={"additional": 0}).status_code == 422
    assert client.delete(study["url"]).status_code == 204
    assert client.get(study["url"]).status_code == 404
    from services.catalog.db import session_scope
    from services.catalog.hazard.models import HazardBatch
    from services.catalog.jobs.models import Job

    with session_scope(settings.database_url_value) as s:
        assert s.scalar(select(func.count()).select_from(Job).where(Job.hazard_study_id == study["id"])) == 0
        assert (
            s.scalar(select(func.count()).select_from(HazardBatch).where(HazardBatch.study_id == study["id"]))
            == 0
        )


def test_openapi_types_the_body(client):
    doc = client.get("/openapi.json").json()
    schemas = doc["components"]["schemas"]
    assert "HazardStudyCreate" in schemas and "HazardSource" in schemas
    assert schemas["HazardSource"]["properties"]["wall_thickness_m"]["anyOf"][0]["type"] == "number"
    assert "/hazard-studies/{study_id}/extend" in doc["paths"]


def test_the_hazard_ranking_across_fragments(client):
    """GET /catalogue/hazard: per fragment and table, the terminal energy from the table's mean
    drag, and the range to 78.64 J from the fragment's finished ensemble on the straight-line
    decay through each member's launch and final speeds."""
    from fragmodel.hazard.criteria import HAZARDOUS_ENERGY_J
    from fragmodel.hazard.ranking import terminal_energy_j
    from tests.services.meshes import box_stl

    r = client.post(
        "/fragments",
        files={"mesh": ("rank-box.stl", box_stl((0.02, 0.015, 0.01)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "rank-box"},
    )
    frag = r.json()
    table = client.post(f"/fragments/{frag['id']}/aero-databases", json={"mach": [3.0], "step_deg": 30.0})
    assert table.status_code in (200, 202), table.text
    table = wait_for(client, table.json()["url"])
    assert table["status"] == "ready", table
    ens = client.post(
        "/ensembles",
        json={
            "fragment_id": frag["id"],
            "aero_database_id": table["id"],
            "n": 20,
            "seed": 3,
            "stop": {"horizontal_speed_m_s": 100.0},
        },
    )
    assert ens.status_code == 202, ens.text
    ens = wait_for(client, ens.json()["url"], timeout_s=300)
    got = client.get("/catalogue/hazard?limit=1000").json()
    row = next(x for x in got["data"] if x["aero_database_id"] == table["id"])
    cda = table["cd_mean"] * table["reference_area_m2"]
    assert row["terminal_energy_j"] == pytest.approx(
        float(terminal_energy_j(frag["mass_kg"], cda)), rel=1e-12
    )
    assert row["terminal_hazardous"] == (row["terminal_energy_j"] >= HAZARDOUS_ENERGY_J)
    assert "Mach 3" in row["terminal_note"]  # a supersonic-only table says its drag is not subsonic
    assert row["range"]["ensemble_id"] == ens["id"] and row["range"]["n_members"] == 20
    # the members' launch and final speeds through the library's decay law (tested exactly in
    # tests/hazard/test_ranking.py): the row is that law applied to the stored members
    from fragmodel.hazard.ranking import range_to_energy_m

    members = client.get(f"/ensembles/{ens['id']}/members?limit=50").json()["data"]
    m = np.array(
        [[x["scale"], x["initial_speed_m_s"], x["final_speed_m_s"], x["distance_m"]] for x in members]
    )
    r, censored = range_to_energy_m(
        frag["mass_kg"] * m[:, 0] ** 3, m[:, 1], m[:, 2], m[:, 3], HAZARDOUS_ENERGY_J
    )
    assert row["range"]["n_censored"] == int(censored.sum())
    assert row["range_p50_m"] == pytest.approx(float(np.median(r)), rel=1e-12)
    assert 0 < row["range_p50_m"] <= ens["distance_max_m"]
    ordered = [x["terminal_energy_j"] for x in got["data"] if x["terminal_energy_j"] is not None]
    assert ordered == sorted(ordered, reverse=True)
    assert client.get("/catalogue/hazard?sort=colour").status_code == 422


def test_members_csv_cells_cannot_run_as_formulas(client):
    """Issue 25, item 10: a shape's name is the user's text and went unchanged into the members
    CSV; a spreadsheet would run ``=...`` as a formula. Text cells get a leading quote; numbers
    (negative coordinates included) are unchanged."""
    import csv

    bad = "=HYPERLINK(1)"
    tree = _tree(12, 31, shapes=[{"kind": "chunky", "seed": 1, "name": bad}])
    study = _done(client, tree)
    r = client.get(f"{study['url']}/members?format=csv")
    assert r.status_code == 200, r.text
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert rows and {row["shape"] for row in rows} == {"'" + bad}
    assert _members(client, study).column("shape").to_pylist() == [bad] * len(rows), "Parquet as given"
    others = [v for row in rows for k, v in row.items() if k != "shape" and v]
    assert any(v.startswith("-") for v in others), "the study has negative numbers"
    assert not any(v.startswith("'") for v in others), "numbers, negative ones too, are not quoted"
