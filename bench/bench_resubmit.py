"""Latency of a repeated POST /ensembles (the same input again: 200 with the existing ensemble).

Issue 9 item 10: a repeat for a mesh fragment re-read and re-validated the stored mesh before it
found the existing row by its input hash. This measures the repeat through the HTTP app
(TestClient, in-process, PostgreSQL) for the bundled example fragment (416 faces) and a finer
sphere mesh, median of ``--repeats`` requests after one warm-up. Run it from two checkouts
(``PYTHONPATH`` = each checkout) to compare code versions side by side.

Needs PostgreSQL at 127.0.0.1:5432 (user postgres, trust); uses a throw-away database.

    .venv/bin/python bench/bench_resubmit.py --repeats 20
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path

import psycopg

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--sphere-subdivisions", type=int, default=5, help="icosphere level (5: 20,480 faces)")
    args = ap.parse_args()

    import trimesh
    from fastapi.testclient import TestClient

    from fragmodel.geometry import example_fragment_path
    from services.api.app import create_app
    from services.api.cli import upgrade
    from services.catalog.auth.service import create_key
    from services.catalog.db import dispose_engines, session_scope
    from services.catalog.settings import Settings

    name = f"fragcat_bench_{uuid.uuid4().hex[:8]}"
    admin = {"host": "127.0.0.1", "port": 5432, "user": "postgres", "dbname": "postgres", "autocommit": True}
    with psycopg.connect(**admin) as c:
        c.execute(f'CREATE DATABASE "{name}"')
    url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    try:
        upgrade(url)
        with tempfile.TemporaryDirectory() as tmp:
            settings = Settings(database_url=url, blob_dir=tmp, job_executor="thread")
            with session_scope(url) as s:
                key = create_key(session=s, name="bench")
            app = create_app(settings, start_runner=False)  # the repeat needs no job to run
            meshes = {
                "example (416 faces)": (Path(example_fragment_path()).read_bytes(), "mm"),
                f"icosphere {args.sphere_subdivisions}": (
                    trimesh.creation.icosphere(subdivisions=args.sphere_subdivisions, radius=0.01).export(
                        file_type="stl"
                    ),
                    "m",
                ),
            }
            with TestClient(app, headers={"X-API-Key": key}) as client:
                for label, (data, unit) in meshes.items():
                    f = client.post(
                        "/fragments",
                        files={"mesh": ("m.stl", data, "model/stl")},
                        data={"length_unit": unit, "density_kg_m3": "7800"},
                    ).json()
                    body = {
                        "fragment_id": f["id"],
                        "aero": {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 3e-4},
                        "n": 100,
                        "seed": 1,
                        "stop": {"horizontal_speed_m_s": 1000.0},
                    }
                    first = client.post("/ensembles", json=body)
                    assert first.status_code == 202, first.text
                    client.post("/ensembles", json=body)  # warm-up
                    times = []
                    for _ in range(args.repeats):
                        t0 = time.perf_counter()
                        r = client.post("/ensembles", json=body)
                        times.append(time.perf_counter() - t0)
                        assert r.status_code == 200 and r.json()["id"] == first.json()["id"], r.text
                    print(
                        f"{label:>22}: repeat POST /ensembles median {1e3 * statistics.median(times):7.1f} ms"
                        " "
                        f"(min {1e3 * min(times):.1f}, max {1e3 * max(times):.1f}, {args.repeats} requests)"
                    )
    finally:
        dispose_engines()
        with psycopg.connect(**admin) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    return 0


if __name__ == "__main__":
    sys.exit(main())
