"""Aero databases through HTTP: chunked build by the local job runner, idempotency, errors."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import func, select

from tests.services.conftest import wait_for
from tests.services.meshes import box_stl


@pytest.fixture(scope="module")
def box_fragment(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("aero-box.stl", box_stl((0.03, 0.02, 0.01)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "aero-box"},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


def _count_jobs(settings, aero_id: int) -> int:
    from services.catalog.db import session_scope
    from services.catalog.jobs.models import Job

    with session_scope(settings.database_url_value) as s:
        return s.scalar(select(func.count()).select_from(Job).where(Job.aero_database_id == aero_id))


def test_build_table_in_chunks_matches_the_direct_build(client, box_fragment, settings):
    fid = box_fragment["id"]
    body = {"method": "newtonian", "mach": [3.0], "step_deg": 15.0, "symmetry": "none"}
    r = client.post(f"/fragments/{fid}/aero-databases", json=body)
    assert r.status_code == 202, r.text
    created = r.json()
    assert created["chunks_total"] >= 2, (
        f"a 15 deg grid (24 x 13 nodes) spans several 100-direction chunks, got {created['chunks_total']}"
    )
    assert r.headers["location"] == created["url"]
    final = wait_for(client, created["url"])
    assert final["status"] == "ready", final
    assert final["progress"] == 1.0 and final["chunks_done"] == final["chunks_total"]
    assert 0 < final["cd_min"] <= final["cd_mean"] <= final["cd_max"]
    coef = client.get(created["coefficients_url"]).json()
    arr = np.asarray(coef["coefficients"])
    assert arr.shape == (1, 24, 13, 6)
    # the chunked build must equal fragmodel's own one-shot build_table exactly (same plan, same provider)
    from fragmodel.aero import build_table
    from fragmodel.geometry import Fragment
    from services.catalog.fragments.service import load_mesh_bytes

    loaded = load_mesh_bytes(box_stl((0.03, 0.02, 0.01)), "aero-box.stl", "m")
    direct = build_table(
        Fragment.from_mesh(loaded.mesh, 7800.0, name="aero-box"), [3.0], 15.0, symmetry="none"
    )
    assert np.allclose(arr, direct.coefficients, rtol=0, atol=1e-12), (
        "chunked jobs + assemble_table must reproduce build_table to rounding"
    )
    csv = client.get(created["coefficients_url"], params={"format": "csv"})
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    # resubmission: the same resource, no new jobs
    n_jobs = _count_jobs(settings, created["id"])
    again = client.post(f"/fragments/{fid}/aero-databases", json=body)
    assert again.status_code == 200 and again.json()["id"] == created["id"]
    assert _count_jobs(settings, created["id"]) == n_jobs
    listed = client.get(f"/fragments/{fid}/aero-databases").json()
    assert created["id"] in [d["id"] for d in listed["data"]]


@pytest.mark.parametrize(
    "body, needle",
    [
        ({"method": "newtonian", "mach": []}, "mach"),
        ({"method": "cfd-magic", "mach": [3.0]}, "unknown method"),
        ({"method": "newtonian", "mach": [3.0], "step_deg": 7.0}, "step_deg"),
        ({"method": "newtonian", "mach": [-2.0]}, "mach"),
        ({"method": "newtonian", "mach": [3.0], "options": {"gamma": 9}}, "gamma"),
        # the message names the option (it was Python's "'<' not supported between ... 'str'")
        ({"method": "newtonian", "mach": [3.0], "options": {"gamma": "heavy"}}, "gamma must be a number"),
        ({"method": "newtonian", "mach": [3.0], "options": {"no_such_option": 1}}, "no_such_option"),
        # a grid whose planning alone would exhaust the server's memory (it was OOM-killed)
        ({"method": "newtonian", "mach": [3.0], "step_deg": 0.01}, "step_deg"),
        # 1440 x 721 directions x 50 Mach numbers = 52 million points > FRAGCAT_MAX_TABLE_POINTS
        ({"method": "newtonian", "mach": [1.5 + 0.1 * i for i in range(50)], "step_deg": 0.25}, "2,000,000"),
    ],
)
def test_bad_build_requests_are_422(client, box_fragment, body, needle):
    assert needle, "an empty needle is in every message: name the field the error must mention"
    r = client.post(f"/fragments/{box_fragment['id']}/aero-databases", json=body)
    assert r.status_code == 422, r.text
    assert needle in r.json()["error"]["message"], r.json()


def test_unknown_fragment_or_database_is_404(client, box_fragment):
    assert client.post("/fragments/999999/aero-databases", json={"mach": [3.0]}).status_code == 404
    assert client.get(f"/fragments/{box_fragment['id']}/aero-databases/999999").status_code == 404
    assert (
        client.get(f"/fragments/{box_fragment['id']}/aero-databases/999999/coefficients").status_code == 404
    )


def test_mass_properties_fragment_cannot_be_computed(client):
    r = client.post(
        "/fragments",
        json={
            "name": "no-mesh",
            "mass_kg": 0.01,
            "inertia_kg_m2": [[2e-7, 0, 0], [0, 2e-7, 0], [0, 0, 2e-7]],
        },
    )
    r = client.post(f"/fragments/{r.json()['id']}/aero-databases", json={"mach": [3.0]})
    assert r.status_code == 422 and "mesh" in r.json()["error"]["message"]


def test_csv_export_import_round_trip_and_refusals(client, box_fragment):
    fid = box_fragment["id"]
    r = client.post(f"/fragments/{fid}/aero-databases", json={"mach": [2.0, 4.0], "step_deg": 30.0})
    built = wait_for(client, r.json()["url"])
    assert built["status"] == "ready", built
    csv = client.get(built["coefficients_url"], params={"format": "csv"}).content
    target = client.post(
        "/fragments",
        json={
            "name": "imported-target",
            "mass_kg": 0.02,
            "inertia_kg_m2": [[3e-7, 0, 0], [0, 2e-7, 0], [0, 0, 2e-7]],
        },
    ).json()
    url = f"/fragments/{target['id']}/aero-databases:import"
    imp = client.post(url, files={"file": ("box.csv", csv, "text/csv")})
    assert imp.status_code == 201, imp.text
    assert imp.json()["status"] == "ready" and imp.json()["method"] == "import"
    a = np.asarray(client.get(built["coefficients_url"]).json()["coefficients"])
    b = np.asarray(client.get(imp.json()["coefficients_url"]).json()["coefficients"])
    assert np.array_equal(a, b), "the CSV writes 17 significant digits: the round trip is exact"
    assert imp.json()["cd_mean"] == built["cd_mean"]
    again = client.post(url, files={"file": ("box.csv", csv, "text/csv")})
    assert again.status_code == 200 and again.json()["id"] == imp.json()["id"]
    lines = csv.decode().splitlines()
    broken = "\n".join(lines[:-3] + [lines[-3].replace(",", ",abc,", 1)] + lines[-2:]).encode()
    bad = client.post(url, files={"file": ("broken.csv", broken, "text/csv")})
    assert bad.status_code == 422 and "broken.csv" in bad.json()["error"]["message"], bad.text
    assert "fragcat-csv" not in bad.json()["error"]["message"]
    assert client.post(url, files={"file": ("empty.csv", b"", "text/csv")}).status_code == 422
    assert (
        client.post(url, files={"file": ("x.csv", csv, "text/csv")}, data={"mach": "-1"}).status_code == 422
    )
    assert (
        client.post(
            "/fragments/999999/aero-databases:import", files={"file": ("box.csv", csv, "text/csv")}
        ).status_code
        == 404
    )
