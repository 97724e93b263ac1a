"""Make ``spec_v1_rows.json``: v1 ensemble rows exactly as the pre-issue-11 service stored them.

Run ONCE with the code before issue 11 (commit 091282e):
``.venv/bin/python tests/services/data/make_spec_v1_rows.py``. It migrates a throw-away
PostgreSQL database, uploads the fragments below, POSTs the v1 bodies and dumps each request
with the stored ``spec``, ``input_hash``, the fragment's and table's hashes and the batch jobs'
input hashes. The migration test (``tests/services/test_spec_v2_migration.py``) rebuilds these
rows at the previous revision, upgrades, and resubmits the same requests. Kept to say how the
file was made; with today's code it would write v2 rows and must not be re-run.
"""

from __future__ import annotations

import base64
import json
import sys
from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import select

REPO = Path(__file__).resolve().parents[3]
sys.path.insert(0, str(REPO))

from tests.services.conftest import alembic_config, create_database, drop_database  # noqa: E402
from tests.services.meshes import box_stl  # noqa: E402

STOP = {"horizontal_speed_m_s": 1000.0}
DRAG = {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 2.5e-4}

#: (name, v1 body without fragment_id/aero_database_id, uses the table)
CASES = [
    ("drag_sampling_options", {
        "aero": DRAG, "n": 20, "seed": 7, "stop": STOP,
        "sampling": {"angular_speed_deg_s": {"kind": "uniform", "low": 0.0, "high": 2000.0}},
        "options": {"drift_stations_m": [20.0, 50.0], "history_every": 20},
    }, False),
    ("none_defaults", {"aero": {"kind": "none"}, "n": 3, "seed": 0, "stop": {"time_s": 0.01}}, False),
    ("drag_everything", {
        "aero": {"kind": "constant_drag", "cd": 0.9, "reference_area_m2": 3e-4}, "n": 5, "seed": 42,
        "label": "full", "stop": {"speed_m_s": 500.0, "distance_m": 2000.0, "ground": False},
        "sampling": {
            "initial": {"position_m": [0.0, 0.0, 100.0], "velocity_m_s": [2000.0, 0.0, 100.0],
                        "quaternion": [1.0, 0.0, 0.0, 0.0], "omega_body_rad_s": [10.0, 0.0, 5.0]},
            "attitude": "fixed", "angular_speed_deg_s": None, "speed_sigma_m_s": 25.0,
            "direction_cone_deg": 2.0, "scale": {"kind": "fixed", "value": 1.05},
        },
        "options": {"environment": {"atmosphere": "constant", "temperature_k": 250.0},
                    "integrator": {"method": "adaptive", "rtol": 1e-7}, "rate_damping": True,
                    "drift_stations_m": [100.0], "history_every": 0},
    }, False),
    ("table_spin", {
        "n": 4, "seed": 3, "stop": STOP, "options": {"drift_stations_m": [10.0]},
        "sampling": {"angular_speed_deg_s": 500.0},
    }, True),
]


def main() -> None:
    from alembic import command

    from services.api.app import create_app
    from services.catalog.db import dispose_engines, session_scope
    from services.catalog.ensembles.models import Ensemble
    from services.catalog.jobs.models import Job
    from services.catalog.settings import Settings
    from tests.services.conftest import SETTINGS_FOR_TESTS, wait_for

    host, port = "127.0.0.1", 5432
    name = create_database(host, port)
    url = f"postgresql+psycopg://postgres@{host}:{port}/{name}"
    import tempfile

    blobs = tempfile.mkdtemp()
    try:
        command.upgrade(alembic_config(url), "head")
        over = {**SETTINGS_FOR_TESTS, "job_executor": "thread"}
        settings = Settings(database_url=url, blob_dir=blobs, **over)
        from services.catalog.auth.service import create_key

        with session_scope(url) as s:
            key = create_key(session=s, name="fixture")
        app = create_app(settings)
        mesh = box_stl((0.02, 0.015, 0.01))
        form = {"length_unit": "m", "density_kg_m3": "7800", "name": "v1-box", "tags": "v1"}
        out = {"made_by": "tests/services/data/make_spec_v1_rows.py at 091282e", "alembic_revision": "0003",
               "fragment": {"mesh_stl_base64": base64.b64encode(mesh).decode(), "form": form},
               "table_request": {"method": "newtonian", "mach": [3.0], "step_deg": 30.0, "symmetry": "none"},
               "rows": []}
        with TestClient(app, raise_server_exceptions=True, headers={"X-API-Key": key}) as c:
            r = c.post("/fragments", files={"mesh": ("v1-box.stl", mesh, "model/stl")}, data=form)
            assert r.status_code in (200, 201), r.text
            frag = r.json()
            out["fragment"]["input_hash"] = frag["input_hash"]
            r = c.post(f"/fragments/{frag['id']}/aero-databases", json=out["table_request"])
            assert r.status_code == 202, r.text
            table = wait_for(c, r.json()["url"])
            assert table["status"] == "ready", table
            out["table_input_hash"] = table["input_hash"]
            for case, body, uses_table in CASES:
                req = {"fragment_id": frag["id"], **body}
                if uses_table:
                    req["aero_database_id"] = table["id"]
                r = c.post("/ensembles", json=req)
                assert r.status_code == 202, r.text
                e = wait_for(c, r.json()["url"])
                assert e["status"] == "done", e
                with session_scope(url) as s:
                    row = s.get(Ensemble, e["id"])
                    jobs = s.scalars(select(Job).where(Job.ensemble_id == e["id"]).order_by(Job.id)).all()
                    out["rows"].append({
                        "case": case, "body": body, "uses_table": uses_table,
                        "spec": row.spec, "input_hash": row.input_hash, "root_seed": row.root_seed,
                        "n_requested": row.n_requested,
                        "batch_jobs": [{"payload": j.payload, "input_hash": j.input_hash} for j in jobs],
                    })
            app.state.runner.shutdown(wait=True)
        path = Path(__file__).with_name("spec_v1_rows.json")
        path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
        print("wrote", path)
    finally:
        dispose_engines()
        drop_database(host, port, name)


if __name__ == "__main__":
    main()
