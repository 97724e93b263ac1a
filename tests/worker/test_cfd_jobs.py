"""The flow-solver pipeline through a real Celery worker on the aero queue (issue 14): a coarse
cube is meshed once, two orientations run rhoCentralFoam (each its own job), and the table is
completed by the CFD-corrected surrogate, with every run's outcome and log in the catalogue; then
a request with one more direction completes it (the mesh and the two runs reused, one new run).

Skipped with the reason when OpenFOAM or gmsh is missing, except under CI=true (CI installs
them). About a minute and a half on the 2-core test machine (two ~20 s solver runs side by side, then one)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.services.meshes import box_stl
from tests.worker.conftest import wait_for

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("openfoam_installed")]

L = 0.03
TINY = {
    # the input triangulation subdivided: on the gmsh-remeshed cube the vanLeer start diverges (~470
    # steps) and only the safer retry finishes (docs/validation.md)
    "mesh": {"wall_spacing_lengths": 0.25, "farfield_spacing_lengths": 1.2, "surface": "subdivide"},
    "solver": {
        "startup_flow_times": 2.0,
        "settle_window_flow_times": 2.0,
        "min_flow_times": 6.0,
        "settle_rel_tol": 0.01,
        "max_steps": 4000,
        "max_wall_s": 150.0,
        "poll_s": 0.5,
    },
}


@pytest.mark.timeout(900)
def test_openfoam_orientations_on_the_aero_workers_fill_a_corrected_table(fleet):
    from fragmodel.frames import flight_direction

    client = fleet.start_api()
    assert "openfoam" in client.get("/version").json()["aero_methods"]
    fleet.worker(queues="aero", concurrency=2).wait_ready()
    up = client.post(
        "/fragments",
        files={"mesh": ("cube.stl", box_stl((L, L, L)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "cfd-cube"},
    )
    assert up.status_code in (200, 201), up.text
    fid = up.json()["id"]
    body = {
        "method": "openfoam",
        "mach": [3.0],
        "step_deg": 45.0,
        "reference_area_m2": L * L,
        "reference_length_m": L,
        "options": {**TINY, "directions": [[0.0, 0.0], [90.0, 0.0]]},  # two faces: stable on the tiny mesh
    }
    r = client.post(f"/fragments/{fid}/aero-databases", json=body)
    assert r.status_code == 202, r.text
    created = r.json()
    assert created["chunks_total"] == 2, "two orientations at one Mach number"
    final = wait_for(client, created["url"], timeout_s=540)
    orient = client.get(f"{created['url']}/orientations").json()
    assert final["status"] == "ready", (final.get("error"), orient)
    assert orient["count"] == 2 and orient["mode"] == "corrected"
    assert orient["mesh"]["cells"] > 1000
    by_alpha = {round(o["alpha_deg"]): o for o in orient["data"]}
    # the cube's three mirror planes fold (0, 0) onto (-180, 0) and (90, 0) onto (-90, 0): the plan
    # runs one representative of each orbit
    assert set(by_alpha) == {-180, -90}, by_alpha.keys()
    for alpha, o in by_alpha.items():
        assert o["status"] == "done" and o["settled"], (
            o.get("error"),
            o.get("reason"),
            o.get("first_failure"),
            (o.get("log_tail") or "")[-1500:],
        )
        assert o["steps"] > 100 and o["wall_s"] > 0 and o["cells"] == orient["mesh"]["cells"]
        c = np.asarray(o["coefficients"])
        d = flight_direction(np.deg2rad(alpha), 0.0)
        assert -c[:3] @ d > 1.0, f"drag opposes the flow at alpha={alpha}: {c}"
        log = client.get(o["log_url"])
        assert log.status_code == 200 and "rhoCentralFoam" in log.text
        hist = client.get(o["history_url"])
        assert hist.text.startswith("time_s,Cx,Cy,Cz,Cl,Cm,Cn")
    face_on = np.asarray(by_alpha[-180]["coefficients"])
    cd = face_on[0]  # flight along -x: drag along +x
    assert abs(face_on[1]) < 0.03 * cd and abs(face_on[2]) < 0.03 * cd, "a cube face-on has no side force"
    # the table: CFD at its two nodes and their mirror images (provenance 1); two directions are
    # too few to fit and cross-validate a correction (4 needed), so the surrogate fills the rest (2)
    coef = client.get(created["coefficients_url"]).json()
    prov = np.asarray(coef["flags"]["provenance"])
    assert (prov == 1).sum() >= 2 and (prov == 2).sum() > 0, coef["flags"]["provenance_codes"]
    kinds = {w["kind"] for w in final["warnings"]}
    assert "cfd_correction_not_fitted" in kinds, final["warnings"]
    arr = np.asarray(coef["coefficients"])
    ia = coef["alpha_deg"].index(-180.0)
    ib = coef["beta_deg"].index(0.0)
    assert np.allclose(arr[0, ia, ib], face_on, rtol=0, atol=1e-12), "the CFD node keeps the CFD value"
    # resubmission: the same database, nothing run again
    again = client.post(f"/fragments/{fid}/aero-databases", json=body)
    assert again.status_code == 200 and again.json()["id"] == created["id"]
    # completed later (pipeline step 3): a superset request runs only the new direction
    _completed_by_a_superset(fleet, client, fid, body, created, orient)


def _completed_by_a_superset(fleet, client, fid: int, body: dict, first: dict, o1: dict) -> None:
    """A later request with one more direction reuses the mesh and the two runs of ``first``
    (bit for bit), runs one solver job, and survives the deletion of ``first``."""
    from tests.worker.test_cfd_completion import _jobs

    superset = {**body, "options": {**body["options"], "directions": [[0.0, 0.0], [90.0, 0.0], [0.0, 90.0]]}}
    r = client.post(f"/fragments/{fid}/aero-databases", json=superset)
    assert r.status_code == 202, r.text
    second = r.json()
    assert second["chunks_total"] == 3 and second["chunks_done"] == 2, second
    done2 = wait_for(client, second["url"], timeout_s=540)
    o2 = client.get(f"{second['url']}/orientations").json()
    assert done2["status"] == "ready", (done2.get("error"), o2)

    # one solver run: the new node's job ran, the other two are the first database's, not re-run
    rows = _jobs(fleet.direct_url, second["id"])
    mesh_jobs = [r for r in rows if r[0] == "cfd_mesh"]
    assert [(r[1], r[2]) for r in mesh_jobs] == [("done", 0)], "the mesh was reused, not meshed again"
    orient = [r for r in rows if r[0] == "cfd_orientation"]
    ran = [r for r in orient if "reused_from_database" not in r[3]]
    reused = [r for r in orient if r[3].get("reused_from_database") == first["id"]]
    assert len(ran) == 1 and ran[0][2] >= 1 and len(reused) == 2, orient
    assert all(r[2] == 0 for r in reused), "a reused run was never claimed by a worker"
    assert done2["parameters"]["cfd"]["reused"] == 2 and o2["reused"] == 2
    assert o2["mesh"] == o1["mesh"] and o2["mesh_reused_from_database"] == first["id"]
    first_by_angle = {(o["alpha_deg"], o["beta_deg"]): o for o in o1["data"]}
    for o in o2["data"]:
        key = (o["alpha_deg"], o["beta_deg"])
        if key in first_by_angle:
            assert o["reused_from_database"] == first["id"] and o["attempts"] == 0, o
            assert o["coefficients"] == first_by_angle[key]["coefficients"], "bit for bit the first's"
        else:
            assert o["reused_from_database"] is None and o["status"] in ("done", "failed"), o
            assert o["status"] == "done" or o.get("reason"), o

    # the table: the reused CFD nodes keep their values
    coef2 = client.get(second["coefficients_url"]).json()
    arr = np.asarray(coef2["coefficients"])
    face_on = first_by_angle[(-180.0, 0.0)]["coefficients"]
    ia, ib = coef2["alpha_deg"].index(-180.0), coef2["beta_deg"].index(0.0)
    assert arr[0, ia, ib].tolist() == face_on, "a reused CFD node keeps the first database's value"
    prov = np.asarray(coef2["flags"]["provenance"])
    assert (prov == 1).sum() >= 3, coef2["flags"]

    # deleting the first database leaves the second whole: table, orientations, logs
    logs = {o["index"]: client.get(o["log_url"]).text for o in o2["data"] if o.get("log_url")}
    assert len(logs) >= 2 and all("rhoCentralFoam" in t for t in logs.values())
    d = client.delete(first["url"])
    assert d.status_code in (200, 204), d.text
    assert client.get(first["url"]).status_code == 404
    assert client.get(second["coefficients_url"]).json()["coefficients"] == coef2["coefficients"]
    after = client.get(f"{second['url']}/orientations").json()
    assert [o["coefficients"] for o in after["data"]] == [o["coefficients"] for o in o2["data"]]
    for o in after["data"]:
        if o.get("log_url"):
            assert client.get(o["log_url"]).text == logs[o["index"]]
            assert client.get(o["history_url"]).text.startswith("time_s,Cx,Cy,Cz,Cl,Cm,Cn")


def test_openfoam_requests_are_refused_with_a_reason(fleet):
    client = fleet.start_api()
    up = client.post(
        "/fragments",
        files={"mesh": ("cube.stl", box_stl((L, L, L)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "cfd-cube-bad"},
    )
    fid = up.json()["id"]
    for options, needle in (
        ({"directions": "many"}, "options.directions"),
        ({"directions": [[0.0, 120.0]]}, "beta_deg"),
        ({"directions": 10_000}, "options.directions"),
        ({"mesh": "ultra"}, "mesh preset"),
    ):
        r = client.post(
            f"/fragments/{fid}/aero-databases",
            json={"method": "openfoam", "mach": [3.0], "step_deg": 45.0, "options": options},
        )
        assert r.status_code == 422 and needle in r.text, (options, r.text)
