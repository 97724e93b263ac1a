"""A partial flow-solver table completed later (issue 14, pipeline step 3): a new ``openfoam``
database whose plan, mesh and solver options equal an earlier one's reuses its mesh and every
successful run at the same (Mach, grid node); only the missing runs go to the solver.

``test_matching_rule_*``: no solver, no worker (the earlier database's finished runs are written
into the catalogue as a worker would have: done job rows with their JSON result blobs), a
couple of seconds. The end-to-end case with real rhoCentralFoam runs through a real Celery
worker is the last step of test_cfd_jobs.py's job-path test (its tiny cube's two runs, then a
superset request that runs one more), so the suite pays for the two first runs once.
Skipped with the reason when OpenFOAM or gmsh is missing, except under CI=true."""

from __future__ import annotations

import json

import pytest
from sqlalchemy import select

from services.catalog.db import session_scope
from tests.services.meshes import box_stl
from tests.worker.conftest import wait_for
from tests.worker.test_cfd_jobs import TINY, L

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("openfoam_installed")]

#: two cube faces that ran stably in test_cfd_jobs.py, then a third face (the pole, beta = 90)
FIRST = [[0.0, 0.0], [90.0, 0.0]]
SUPERSET = [[0.0, 0.0], [90.0, 0.0], [0.0, 90.0]]


def _cube(client, name: str) -> int:
    up = client.post(
        "/fragments",
        files={"mesh": ("cube.stl", box_stl((L, L, L)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": name},
    )
    assert up.status_code in (200, 201), up.text
    return up.json()["id"]


def _body(directions, **solver) -> dict:
    options = {**TINY, "solver": {**TINY["solver"], **solver}, "directions": directions}
    return {
        "method": "openfoam",
        "mach": [3.0],
        "step_deg": 45.0,
        "reference_area_m2": L * L,
        "reference_length_m": L,
        "options": options,
    }


def _jobs(url: str, database_id: int) -> list[tuple[str, str, int, dict, str | None]]:
    """(kind, status, attempts, payload, result_sha256) of a database's jobs, in id order."""
    from services.catalog.jobs.models import Job

    with session_scope(url) as s:
        return [
            (j.kind, j.status, j.attempts, dict(j.payload or {}), j.result_sha256)
            for j in s.scalars(select(Job).where(Job.aero_database_id == database_id).order_by(Job.id))
        ]


def _pretend_ran(fleet, database_id: int, outcomes: list[dict]) -> None:
    """Write what the mesh job and the orientation jobs of ``database_id`` would have written."""
    from services.catalog.aero import cfd
    from services.catalog.aero.models import AeroDatabase
    from services.catalog.blobs.store import BlobStore, LocalBlobBackend
    from services.catalog.jobs.models import Job

    blobs = BlobStore(LocalBlobBackend(fleet.settings.blob_dir))
    with session_scope(fleet.direct_url) as s:
        db = s.get_one(AeroDatabase, database_id)
        mesh = blobs.put(session=s, data=b"not a real polyMesh archive", media_type=cfd.MESH_MEDIA_TYPE)
        db.parameters = {
            **db.parameters,
            "cfd": {**db.parameters["cfd"], "mesh_sha256": mesh, "mesh": {"cells": 1}},
        }
        for job in s.scalars(select(Job).where(Job.aero_database_id == database_id)):
            job.status = "done"  # the mesh job, and the orientations it would have queued below
        for p, outcome in zip(cfd.orientation_jobs(db), outcomes, strict=True):
            sha = blobs.put(session=s, data=json.dumps(outcome).encode(), media_type=cfd.RESULT_MEDIA_TYPE)
            s.add(
                Job(
                    kind="cfd_orientation",
                    input_hash=cfd.orientation_input_hash(db.input_hash, p["index"]),
                    payload=p,
                    status="done",
                    attempts=1,
                    aero_database_id=db.id,
                    result_sha256=sha,
                )
            )
        db.chunks_done = len(outcomes)


def test_matching_rule_reuses_successful_runs_of_the_same_plan_only(fleet):
    client = fleet.start_api()  # Celery mode, and no worker: nothing runs, we look at the rows
    fid = _cube(client, "cfd-completion-rule")
    first = client.post(f"/fragments/{fid}/aero-databases", json=_body(FIRST))
    assert first.status_code == 202, first.text
    first = first.json()
    ok = {"failed": False, "coefficients": [1.5, 0.0, 0.0, 0.0, 0.0, 0.0], "settled": True}
    bad = {"failed": True, "reason": "diverged", "error": "diverged at step 470"}
    _pretend_ran(fleet, first["id"], [ok, bad])  # node 2 ran, node 6 failed

    second = client.post(f"/fragments/{fid}/aero-databases", json=_body(SUPERSET))
    assert second.status_code == 202, second.text
    second = second.json()
    assert second["chunks_total"] == 3
    assert second["chunks_done"] == 1, "the successful run is reused; the failed one is retried"
    cfd = second["parameters"]["cfd"]
    assert cfd["reused"] == 1 and cfd["reused_from_databases"] == [first["id"]], cfd
    assert cfd["mesh_reused_from_database"] == first["id"], cfd
    rows = _jobs(fleet.direct_url, second["id"])
    mesh_jobs = [r for r in rows if r[0] == "cfd_mesh"]
    assert [(r[1], r[2], r[3]) for r in mesh_jobs] == [("done", 0, {"reused_from_database": first["id"]})]
    assert mesh_jobs[0][4] == cfd["mesh_sha256"], "the mesh blob is referenced by the new database's row"
    orient = sorted((r for r in rows if r[0] == "cfd_orientation"), key=lambda r: r[3]["node"])
    assert [(r[3]["node"], r[1], r[2]) for r in orient] == [
        (0, "queued", 0),
        (2, "done", 0),
        (6, "queued", 0),
    ]
    assert orient[1][3]["reused_from_database"] == first["id"]
    listed = client.get(f"{second['url']}/orientations").json()
    by_node_status = {(o["status"], o.get("reused_from_database")) for o in listed["data"]}
    assert by_node_status == {("queued", None), ("done", first["id"])}, listed["data"]
    assert listed["reused"] == 1 and listed["mesh_reused_from_database"] == first["id"]
    reused = next(o for o in listed["data"] if o["status"] == "done")
    assert reused["coefficients"] == ok["coefficients"]

    # idempotence: the same request is the same database (its hash does not depend on reuse)
    again = client.post(f"/fragments/{fid}/aero-databases", json=_body(SUPERSET))
    assert again.status_code == 200 and again.json()["id"] == second["id"]
    assert again.json()["input_hash"] == second["input_hash"]

    # another solver setting is another plan: nothing reused, the mesh job runs as usual
    other = client.post(f"/fragments/{fid}/aero-databases", json=_body(FIRST, max_steps=4001)).json()
    assert other["chunks_done"] == 0 and "reused" not in other["parameters"]["cfd"], other["parameters"]
    assert [r[0] for r in _jobs(fleet.direct_url, other["id"])] == ["cfd_mesh"]

    # a subset of what ran: nothing left to run, the assembly is queued at once
    subset = client.post(f"/fragments/{fid}/aero-databases", json=_body([[0.0, 0.0]])).json()
    assert subset["chunks_done"] == subset["chunks_total"] == 1, subset
    kinds = sorted((r[0], r[1]) for r in _jobs(fleet.direct_url, subset["id"]))
    assert kinds == [("aero_assemble", "queued"), ("cfd_mesh", "done"), ("cfd_orientation", "done")], kinds


@pytest.mark.timeout(300)
def test_late_reuse_runs_finished_after_a_request_are_taken_when_its_jobs_start(fleet):
    """A database requested while the earlier one's mesh and runs were still to come: its mesh job
    takes the mesh and its orientation job the result that exist by the time they start (a real
    worker, no solver run: the earlier database's outcomes are written as in the test above)."""
    client = fleet.start_api()
    fid = _cube(client, "cfd-completion-late")
    first = client.post(f"/fragments/{fid}/aero-databases", json=_body(FIRST)).json()
    second = client.post(f"/fragments/{fid}/aero-databases", json=_body([[0.0, 0.0]])).json()
    assert second["chunks_done"] == 0 and second["parameters"]["cfd"]["reused"] == 0, second
    ok = {"failed": False, "coefficients": [1.25, 0.0, 0.0, 0.0, 0.0, 0.0], "settled": True}
    _pretend_ran(fleet, first["id"], [ok, {**ok, "coefficients": [1.0, 0.0, 0.0, 0.0, 0.0, 0.25]}])
    fleet.worker(queues="aero", concurrency=1).wait_ready()
    final = wait_for(client, second["url"], timeout_s=120)
    assert final["status"] == "ready", final.get("error")
    cfd = final["parameters"]["cfd"]
    assert cfd["mesh_reused_from_database"] == first["id"] and cfd["reused"] == 1, cfd
    rows = _jobs(fleet.direct_url, second["id"])
    kinds = [(r[0], r[1]) for r in rows]
    assert kinds == [("cfd_mesh", "done"), ("cfd_orientation", "done"), ("aero_assemble", "done")], kinds
    assert rows[0][4] == cfd["mesh_sha256"], "the mesh job's result is the earlier database's mesh"
    assert rows[1][3]["reused_from_database"] == first["id"], rows[1]
    listed = client.get(f"{second['url']}/orientations").json()["data"]
    assert [o["coefficients"] for o in listed] == [ok["coefficients"]], listed
    coef = client.get(second["coefficients_url"]).json()
    ia, ib = coef["alpha_deg"].index(-180.0), coef["beta_deg"].index(0.0)
    assert coef["coefficients"][0][ia][ib] == ok["coefficients"], "the reused value is the CFD node's"
