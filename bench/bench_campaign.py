"""A catalogue campaign at scale (issue 23): 10^6 members of several fragments through the
Celery fleet on this machine, then what the catalogue serves at that size, and at 10^7.

1. **Campaign.** ``--fragments`` fragments (the example mesh at several densities: several
   fragments of one shape), each with its Newtonian table (Mach 3 / 6, 10-degree grid), and one
   ensemble of ``--members / --fragments`` members each (the orientation study's flight: RK4
   dt = 1e-5 s, 2.5 -> 1 km/s), all submitted at once to ``--workers`` ``fragcat worker
   --concurrency 1`` processes on the service's default job settings. Prints members/s over
   time and in all, and the CPU seconds per process group.
2. **Size.** Bytes per stored member (table, indexes and TOAST) and of the whole database.
3. **Latencies** (median of ``--repeats``): an ensemble's record (its statistics), a page of its
   members filtered and sorted, one member, the CSV and Parquet exports of a whole ensemble, and
   recomputing its statistics from the stored members (what the last batch does).
4. **Write ceiling.** Member rows/s that PostgreSQL takes from 1, 2 and 4 concurrent writers
   doing exactly what a batch does (COPY of synthetic 1,000-member batches and the commit), no
   flights: the ceiling for the 32-worker projection.
5. **10^7 members** (``--total``): the stored members copied server-side into more ensembles
   until the table holds ``--total`` rows, then the latencies of 3 again.

Needs PostgreSQL at 127.0.0.1:5432 (user postgres, trust) and redis-server on PATH. Uses a
throw-away database (~9 GB at 10^7 members).

    .venv/bin/python bench/bench_campaign.py --members 1000000 --fragments 4 --total 10000000
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.bench_fleet import FLIGHT, _cpu_by_process, _cpu_groups, _default_job_settings  # noqa: E402
from services.catalog.db import session_scope  # noqa: E402
from services.catalog.ensembles.models import Ensemble  # noqa: E402
from tests.worker.conftest import Fleet, wait_until  # noqa: E402

_ENSEMBLE_COLS = (
    "fragment_id, aero_database_id, spec, root_seed, n_requested, n_done, status, input_hash, "
    "compute_time_s, summary, warnings, distance_p05_m, distance_p50_m, distance_p95_m, distance_max_m"
)
#: a copy of ensemble :src under a new id (its seed and hash made unique with :k)
COPY_ENSEMBLE = (
    f"INSERT INTO ensembles ({_ENSEMBLE_COLS}) SELECT "
    + _ENSEMBLE_COLS.replace("root_seed", "root_seed + :k").replace("input_hash", "md5(input_hash || :k)")
    + " FROM ensembles WHERE id = :src RETURNING id"
)


def _median_s(fn, repeats: int) -> tuple[float, list[float]]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), times


def latencies(client, url: str, eid: int, repeats: int, label: str) -> dict:
    from services.catalog.ensembles.summaries import compute_summary

    def ok(r):
        assert r.status_code == 200, r.text[:300]
        return r

    out = {}
    cases = {
        "ensemble record (statistics)": lambda: ok(client.get(f"/ensembles/{eid}")),
        "members page (stop_reason filter, sort -distance_m, 50 rows)": lambda: ok(
            client.get(
                f"/ensembles/{eid}/members",
                params={"sort": "-distance_m", "limit": 50, "stop_reason": "horizontal_speed"},
            )
        ),
        "members page at offset 100,000 (sort member_index)": lambda: ok(
            client.get(f"/ensembles/{eid}/members", params={"offset": 100_000, "limit": 50})
        ),
        "one member": lambda: ok(client.get(f"/ensembles/{eid}/members/12345")),
        "CSV export of the ensemble": lambda: ok(
            client.get(f"/ensembles/{eid}/members", params={"format": "csv"})
        ),
        "Parquet export of the ensemble": lambda: ok(
            client.get(f"/ensembles/{eid}/members", params={"format": "parquet"})
        ),
    }

    def summary():
        with session_scope(url) as s:
            compute_summary(session=s, ensemble=s.get(Ensemble, eid))

    cases["statistics recomputed from the stored members"] = summary
    print(f"\n{label}: latencies, median of {repeats} (runs)", flush=True)
    for name, fn in cases.items():
        reps = repeats if "export" not in name and "recomputed" not in name else max(1, min(3, repeats))
        med, runs = _median_s(fn, reps)
        out[name] = med
        print(f"  {name:62s} {med * 1e3:10.1f} ms  ({', '.join(f'{x * 1e3:.0f}' for x in runs)})", flush=True)
    return out


def _writer(url: str, ensemble_id: int, base: int, batches: int, q) -> None:
    """One writer process: ``batches`` synthetic 1,000-member batches, as a batch writes them."""
    from fragmodel.ensemble.results import MemberResults
    from services.catalog.db import session_factory
    from services.catalog.ensembles.members import write_members

    template = np.load(os.environ["BENCH_TEMPLATE"], allow_pickle=True)["columns"].item()
    stations = np.zeros(0)
    sessions = session_factory(url)
    t0 = time.perf_counter()
    for b in range(batches):
        c = dict(template)
        c["member_index"] = np.arange(1000) + base + 1000 * b
        with sessions.begin() as s:
            write_members(s, ensemble_id, MemberResults(c, stations), [None] * 1000)
    q.put((batches * 1000, time.perf_counter() - t0))


def write_ceiling(url: str, template_path: Path, ensemble_id: int) -> dict[int, float]:
    print(
        "\nwrite ceiling: member rows/s PostgreSQL takes from concurrent writers (COPY + commit, no flights)"
    )
    out = {}
    base = 50_000_000
    os.environ["BENCH_TEMPLATE"] = str(template_path)
    ctx = mp.get_context("spawn")
    for writers in (1, 2, 4):
        q = ctx.Queue()
        batches = 40
        procs = [
            ctx.Process(target=_writer, args=(url, ensemble_id, base + w * 10_000_000, batches, q))
            for w in range(writers)
        ]
        t0 = time.perf_counter()
        for p in procs:
            p.start()
        got = [q.get(timeout=600) for _ in procs]
        for p in procs:
            p.join()
        wall = time.perf_counter() - t0
        rows = sum(g[0] for g in got)
        # rows over the longest writer's own time (process start-up excluded)
        rate = rows / max(g[1] for g in got)
        out[writers] = rate
        print(
            f"  {writers} writer(s): {rate:,.0f} rows/s ({rows:,} rows; wall with start-up {wall:.1f} s)",
            flush=True,
        )
        base += 100_000_000
        with session_scope(url) as s:
            from sqlalchemy import text

            s.execute(text("DELETE FROM trajectory_members WHERE member_index >= 50000000"))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--members", type=int, default=1_000_000, help="members of the campaign, all fragments")
    ap.add_argument("--fragments", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2, help="fragcat worker processes (--concurrency 1 each)")
    ap.add_argument(
        "--total",
        type=int,
        default=0,
        help="grow the members table to this many rows for the second set of latencies (0: skip)",
    )
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    from sqlalchemy import text

    from fragmodel.geometry import example_fragment_path

    print(f"load average at start: {os.getloadavg()}", flush=True)
    per = args.members // args.fragments
    overrides = _default_job_settings()
    overrides["max_ensemble_members"] = max(per, 100_000)
    fleet = Fleet(("127.0.0.1", 5432), Path(tempfile.mkdtemp(prefix="fragcat-campaign-")), **overrides)
    url = fleet.direct_url
    try:
        client = fleet.start_api()
        path = Path(example_fragment_path())
        workers = [
            fleet.worker(queues="aero,trajectories", concurrency=1).wait_ready() for _ in range(args.workers)
        ]
        frags, tables = [], []
        for k in range(args.fragments):
            density = 7800.0 + 50.0 * k
            fid = client.post(
                "/fragments",
                files={"mesh": (path.name, path.read_bytes(), "model/stl")},
                data={"length_unit": "mm", "density_kg_m3": str(density), "name": f"campaign-{density:g}"},
            ).json()["id"]
            frags.append(fid)
            tables.append(
                client.post(
                    f"/fragments/{fid}/aero-databases", json={"mach": [3.0, 6.0], "step_deg": 10.0}
                ).json()
            )
        for t in tables:
            wait_until(lambda t=t: client.get(t["url"]).json()["status"] == "ready", 900, "a table")

        # ------------------------------------------------------------------ 1. the campaign
        print(
            f"\n1. campaign: {args.fragments} fragments x {per:,} members = "
            f"{per * args.fragments:,} members, {args.workers} workers",
            flush=True,
        )
        cpu0 = _cpu_by_process()
        t0 = time.perf_counter()
        ids = []
        for k, (fid, t) in enumerate(zip(frags, tables, strict=True)):
            r = client.post(
                "/ensembles",
                json={"fragment_id": fid, "aero_database_id": t["id"], "n": per, "seed": 500 + k, **FLIGHT},
            )
            assert r.status_code == 202, r.text
            ids.append(r.json()["id"])
        last_t, last_n = t0, 0
        while True:
            with session_scope(url) as s:
                rows = [s.get(Ensemble, i) for i in ids]
                done = sum(e.n_done for e in rows)
                failed = [e.error for e in rows if e.status == "failed"]
                finished = all(e.status == "done" for e in rows)
            assert not failed, failed
            now = time.perf_counter()
            if finished:
                break
            if now - last_t >= 60:
                print(
                    f"  t = {now - t0:6.0f} s: {done:>9,} members stored, "
                    f"{(done - last_n) / (now - last_t):7.0f} members/s over the last minute",
                    flush=True,
                )
                last_t, last_n = now, done
            time.sleep(0.5)
        wall = time.perf_counter() - t0
        total = per * args.fragments
        groups = _cpu_groups(cpu0, _cpu_by_process(), workers)
        with session_scope(url) as s:
            compute = sum(s.get(Ensemble, i).compute_time_s for i in ids)
        print(
            f"  done: {total:,} members in {wall:.1f} s = {total / wall:,.0f} members/s "
            f"({total / wall / args.workers:,.0f} per worker); the flights' own wall {compute:.1f} s "
            f"({100 * compute / (wall * args.workers):.1f} % of the workers' time)",
            flush=True,
        )
        print(
            "  CPU s during the campaign ("
            + f"{wall * os.cpu_count():.0f} available): "
            + ", ".join(f"{k} {v:.1f}" for k, v in sorted(groups.items(), key=lambda kv: -kv[1])),
            flush=True,
        )

        # ------------------------------------------------------------------ 2. size
        with session_scope(url) as s:
            n_rows = s.scalar(text("SELECT count(*) FROM trajectory_members"))
            table_b = s.scalar(text("SELECT pg_total_relation_size('trajectory_members')"))
            heap_b = s.scalar(text("SELECT pg_relation_size('trajectory_members')"))
            db_b = s.scalar(text("SELECT pg_database_size(current_database())"))
        print(
            f"\n2. size: {n_rows:,} member rows; table with indexes {table_b / 1e9:.2f} GB = "
            f"{table_b / n_rows:.0f} bytes/member (heap {heap_b / n_rows:.0f}); database {db_b / 1e9:.2f} GB",
            flush=True,
        )

        # ------------------------------------------------------------------ 3. latencies
        lat_1 = latencies(
            client, url, ids[0], args.repeats, f"3. at {n_rows:,} members ({per:,} in the ensemble)"
        )

        # ------------------------------------------------------------------ 4. write ceiling
        from fragmodel.ensemble.results import MemberResults  # noqa: F401 - the writers' import, warmed
        from services.catalog.ensembles.summaries import _stored_members

        with session_scope(url) as s:
            members = _stored_members(s, s.get(Ensemble, ids[0]))
        from services.catalog.ensembles.members import member_results
        from services.catalog.ensembles.models import TrajectoryMember

        with session_scope(url) as s:
            ens = s.get(Ensemble, ids[0])
            rows1k = list(
                s.scalars(
                    __import__("sqlalchemy")
                    .select(TrajectoryMember)
                    .where(TrajectoryMember.ensemble_id == ids[0])
                    .order_by(TrajectoryMember.member_index)
                    .limit(1000)
                )
            )
            template = member_results(ensemble=ens, rows=rows1k).columns
        assert members is not None
        tpath = Path(fleet.tmp) / "template.npz"
        np.savez(tpath, columns=np.array(template, dtype=object))
        ceiling = write_ceiling(url, tpath, ids[-1])

        # ------------------------------------------------------------------ 5. 10^7
        lat_2 = None
        if args.total > n_rows:
            print(
                f"\n5. growing the members table to {args.total:,} rows (server-side copies of the campaign)",
                flush=True,
            )
            t1 = time.perf_counter()
            copies = 0
            from services.catalog.ensembles.members import MEMBER_WRITE_COLUMNS

            cols = ", ".join(c for c in MEMBER_WRITE_COLUMNS if c != "ensemble_id")
            while n_rows < args.total:
                for src in ids:
                    if n_rows >= args.total:
                        break
                    copies += 1
                    with session_scope(url) as s:
                        new = s.scalar(text(COPY_ENSEMBLE), {"k": copies, "src": src})
                        s.execute(
                            text(
                                f"INSERT INTO trajectory_members (ensemble_id, {cols}) "
                                f"SELECT :new, {cols} FROM trajectory_members WHERE ensemble_id = :src"
                            ),
                            {"new": new, "src": src},
                        )
                    n_rows += per
                print(f"  {n_rows:,} rows after {time.perf_counter() - t1:.0f} s", flush=True)
            with session_scope(url) as s:
                s.execute(text("ANALYZE trajectory_members"))
                table_b = s.scalar(text("SELECT pg_total_relation_size('trajectory_members')"))
            print(
                f"  table with indexes {table_b / 1e9:.2f} GB = {table_b / n_rows:.0f} bytes/member",
                flush=True,
            )
            lat_2 = latencies(
                client, url, ids[0], args.repeats, f"5. at {n_rows:,} members ({per:,} in the ensemble)"
            )

        # ------------------------------------------------------------------ projection
        per_worker = total / wall / args.workers
        print(
            f"\nprojection: 32 workers at the measured {per_worker:,.0f} members/s each ask for "
            f"{32 * per_worker:,.0f} member rows/s; the write ceiling measured here is "
            + ", ".join(f"{v:,.0f} rows/s with {k} writer(s)" for k, v in ceiling.items()),
            flush=True,
        )
        if lat_2:
            print(
                "latency ratio 10^7 / 10^6: "
                + ", ".join(f"{k.split(' (')[0]} {lat_2[k] / lat_1[k]:.2f}" for k in lat_1),
                flush=True,
            )
        for w in workers:
            w.stop()
        print(f"\nload average at end: {os.getloadavg()}")
    finally:
        fleet.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
