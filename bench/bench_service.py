"""Overhead of the catalogue's job machinery against calling fragmodel directly.

Side by side in the same run, several repeats, medians:

* coefficient table: ``fragmodel.aero.build_table`` (baseline, one process) vs the service path
  (``services.catalog.aero.service.create_computed`` -> orientation-chunk jobs on a
  LocalJobRunner -> ``assemble_table``), measured from submission to ``ready``;
* ensemble: ``fragmodel.ensemble.run.run_members`` (baseline) vs member-batch jobs on the
  runner, measured from submission to ``done`` (members written to PostgreSQL, statistics
  refreshed).

Needs PostgreSQL at 127.0.0.1:5432 (user postgres, trust); uses a throw-away database.

    .venv/bin/python bench/bench_service.py --repeats 3 --workers 2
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

from services.api.cli import upgrade  # noqa: E402
from services.catalog.aero import service as aero  # noqa: E402
from services.catalog.aero.models import AeroDatabase  # noqa: E402
from services.catalog.blobs.store import BlobStore, LocalBlobBackend  # noqa: E402
from services.catalog.db import dispose_engines, session_scope  # noqa: E402
from services.catalog.ensembles import creation as ensembles  # noqa: E402
from services.catalog.ensembles.models import Ensemble  # noqa: E402
from services.catalog.ensembles.spec import build_spec  # noqa: E402
from services.catalog.fragments import service as fragments  # noqa: E402
from services.catalog.jobs.runner import LocalJobRunner  # noqa: E402
from services.catalog.settings import Settings  # noqa: E402


def _wait(url, model, row_id, done_status, timeout_s=600):
    t0 = time.monotonic()
    while True:
        with session_scope(url) as s:
            row = s.get(model, row_id)
            if row.status in (done_status, "failed"):
                if row.status == "failed":
                    raise RuntimeError(row.error)
                return
        if time.monotonic() - t0 > timeout_s:
            raise TimeoutError(f"{model.__name__} {row_id} still {row.status}")
        time.sleep(0.02)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2, help="job pool size (and run_members workers)")
    ap.add_argument("--executor", choices=["process", "thread"], default="process")
    ap.add_argument("--step-deg", type=float, default=10.0)
    ap.add_argument("--members", type=int, default=100)
    args = ap.parse_args()

    from fragmodel.aero import build_table
    from fragmodel.ensemble.run import run_members
    from fragmodel.geometry import example_fragment, example_fragment_path

    name = f"fragcat_bench_{uuid.uuid4().hex[:8]}"
    with psycopg.connect(host="127.0.0.1", user="postgres", dbname="postgres", autocommit=True) as c:
        c.execute(f'CREATE DATABASE "{name}"')
    url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    tmp = tempfile.mkdtemp(prefix="fragcat-bench-")
    try:
        upgrade(url)
        settings = Settings(
            database_url=url,
            blob_dir=tmp,
            job_executor=args.executor,
            job_workers=args.workers,
            reaper_interval_s=3600,
            aero_chunk_directions=256,
            ensemble_batch_size=25,
            max_ensemble_members=10_000,
        )
        blobs = BlobStore(LocalBlobBackend(tmp))
        runner = LocalJobRunner(settings)
        runner.start()
        mesh = Path(example_fragment_path()).read_bytes()
        with session_scope(url) as s:
            frag, _ = fragments.create_from_mesh(
                session=s,
                blobs=blobs,
                upload=fragments.MeshUpload(
                    data=mesh, filename="example_fragment.stl", length_unit="mm", density_kg_m3=7800.0
                ),
            )
            fid = frag.id
        science = example_fragment()
        print(
            f"example fragment: {len(science.mesh.faces)} faces; grid {args.step_deg} deg, Mach 5; "
            f"{args.workers} {args.executor} workers",
            flush=True,
        )

        direct, service_t = [], []
        for r in range(args.repeats):
            t0 = time.perf_counter()
            build_table(science, [5.0], args.step_deg)
            direct.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            with session_scope(url) as s:
                row, _, ids = aero.create_computed(
                    session=s,
                    blobs=blobs,
                    fragment=s.get(type(frag), fid),
                    method="newtonian",
                    mach=[5.0],
                    step_deg=args.step_deg,
                    chunk_directions=settings.aero_chunk_directions,
                )
                aid, n_chunks = row.id, row.chunks_total
            for j in ids:
                runner.submit(j)
            _wait(url, AeroDatabase, aid, "ready")
            service_t.append(time.perf_counter() - t0)
            if r < args.repeats - 1:
                with session_scope(url) as s:  # free the input hash for the next repeat
                    s.delete(s.get(AeroDatabase, aid))
            print(
                f"  table run {r}: direct {direct[-1]:.2f} s, service {service_t[-1]:.2f} s "
                f"({n_chunks} chunk jobs + assembly)",
                flush=True,
            )
        print(
            f"TABLE median: build_table {statistics.median(direct):.2f} s | service jobs "
            f"{statistics.median(service_t):.2f} s",
            flush=True,
        )

        with session_scope(url) as s:
            table = aero.load_table(blobs=blobs, row=s.get(AeroDatabase, aid))
        stop = {"horizontal_speed_m_s": 1000.0}
        spin = {"kind": "uniform", "low": 0.0, "high": 1000.0}  # angular_speed_deg_s
        direct, service_t = [], []
        for r in range(args.repeats):
            tree = {"n": args.members, "seed": r, "stop": stop, "angular_speed_deg_s": spin, "label": "bench"}
            spec = build_spec(science_fragment=science, table=table, tree={**tree, "aero": {"kind": "table"}})
            t0 = time.perf_counter()
            run_members(spec, workers=args.workers, progress=False)
            direct.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            with session_scope(url) as s:
                row, _, ids = ensembles.create_ensemble(
                    session=s,
                    blobs=blobs,
                    fragment_id=fid,
                    aero_database_id=aid,
                    tree=tree,
                    max_members=10_000,
                    batch_size=settings.ensemble_batch_size,
                )
                eid = row.id
            for j in ids:
                runner.submit(j)
            _wait(url, Ensemble, eid, "done")
            service_t.append(time.perf_counter() - t0)
            print(
                f"  ensemble run {r}: direct {direct[-1]:.2f} s, service {service_t[-1]:.2f} s "
                f"({len(ids)} batch jobs)",
                flush=True,
            )
        print(
            f"ENSEMBLE ({args.members} members) median: run_members {statistics.median(direct):.2f} s | "
            f"service jobs {statistics.median(service_t):.2f} s",
            flush=True,
        )
        runner.shutdown(wait=True)

    finally:
        dispose_engines()
        with psycopg.connect(host="127.0.0.1", user="postgres", dbname="postgres", autocommit=True) as c:
            c.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
    return 0


if __name__ == "__main__":
    sys.exit(main())
