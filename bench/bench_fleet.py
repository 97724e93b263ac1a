"""Scaling evidence of the Celery fleet (issue 10), measured side by side in one run.

* Overhead per job: ``execute_job`` in this process on ensemble batches of several sizes (the
  example fragment on a Newtonian table, the report's orientation-study flight), split into the
  compute (``run_members``, recorded by the batch itself) and the rest (claim, reads, member
  insert, counter, summary, commits); the batch size at which the rest is below 5 %.
* Members per second end to end (POST to ``done``) with 1 and 2 ``fragcat worker`` processes,
  against ``run_members`` (``fly_batch``) on the same members with 1 and 2 processes.
* The member insert rate PostgreSQL sustains on this path (the batch's executemany INSERT with
  ON CONFLICT DO NOTHING RETURNING), rows/s.

* ``--rate N [N ...]`` (issue 23's "Done when"): for each ensemble size N, the bare rate
  (``run_members`` on all cores, the members of the same spec: what ``fragmodel study`` computes)
  and the catalogue's rate (POST to ``done``, two ``fragcat worker --concurrency 1`` processes on
  the service's DEFAULT job settings, workers already warm), side by side, alternating, and their
  ratio. Example fragment, Newtonian table at Mach 3 / 6 on a 10-degree grid, 2.5 -> 1 km/s,
  RK4 dt = 1e-5 s. Sections A-C are skipped with ``--rate``.

Needs PostgreSQL at 127.0.0.1:5432 (user postgres, trust) and redis-server on PATH (a private
one is started). Uses a throw-away database.

    .venv/bin/python bench/bench_fleet.py --repeats 3
    .venv/bin/python bench/bench_fleet.py --rate 20000 100000 --repeats 3
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from services.catalog.db import session_scope  # noqa: E402
from services.catalog.ensembles.models import Ensemble  # noqa: E402
from tests.worker.conftest import Fleet, wait_until  # noqa: E402

FLIGHT = {
    "stop": {"horizontal_speed_m_s": 1000.0},
    "integrator": {"method": "rk4", "dt_s": 1e-5},
}


def _ensemble(client, fid, aid, n, seed):
    r = client.post(
        "/ensembles", json={"fragment_id": fid, "aero_database_id": aid, "n": n, "seed": seed, **FLIGHT}
    )
    assert r.status_code == 202, r.text
    return r.json()


def _wait_done(url, eid, timeout_s=900):
    def done():
        with session_scope(url) as s:
            e = s.get(Ensemble, eid)
            if e.status == "failed":
                raise RuntimeError(e.error)
            return e.status == "done"

    wait_until(done, timeout_s, f"ensemble {eid}", interval_s=0.05)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--members", type=int, default=1000, help="members of the end-to-end ensembles")
    ap.add_argument("--batch", type=int, default=100, help="members per job in the end-to-end runs")
    ap.add_argument("--step-deg", type=float, default=5.0)
    ap.add_argument(
        "--rate",
        type=int,
        nargs="+",
        default=None,
        metavar="N",
        help="issue 23: bare vs catalogue members/s for ensembles of N members (skips A-C)",
    )
    ap.add_argument("--workers", type=int, default=2, help="fragcat worker processes for --rate")
    args = ap.parse_args()
    if args.rate:
        return rate(args)

    from fragmodel.ensemble.run import run_members
    from fragmodel.geometry import example_fragment_path
    from services.catalog.blobs.store import BlobStore, make_backend
    from services.catalog.ensembles.spec import _science
    from services.catalog.jobs.execute import execute_job

    print(f"load average at start: {os.getloadavg()}", flush=True)
    fleet = Fleet(
        ("127.0.0.1", 5432),
        Path(tempfile.mkdtemp(prefix="fragcat-fleet-")),
        ensemble_batch_size=args.batch,
        max_ensemble_members=100_000,
        job_lease_s=30.0,
    )
    try:
        client = fleet.start_api()
        path = Path(example_fragment_path())
        up = client.post(
            "/fragments",
            files={"mesh": (path.name, path.read_bytes(), "model/stl")},
            data={"length_unit": "mm", "density_kg_m3": "7800", "name": "example"},
        )
        fid = up.json()["id"]
        aero_worker = fleet.worker(queues="aero", concurrency=2).wait_ready()
        t = client.post(
            f"/fragments/{fid}/aero-databases", json={"mach": [2.5, 4.0, 7.5], "step_deg": args.step_deg}
        ).json()
        wait_until(lambda: client.get(t["url"]).json()["status"] == "ready", 600, "the table")
        aero_worker.stop()
        aid = t["id"]
        blobs = BlobStore(make_backend(fleet.settings.blob_location, None))
        settings = fleet.settings

        # ---------------------------------------------------------------- A: overhead per job
        print("\nA. per job, in this process (execute_job; no broker): compute vs the rest", flush=True)
        print("batch  jobs  total/job ms  compute/job ms  rest/job ms  rest %  per-member compute ms")
        rest_ms = []
        seed = 100
        for batch in (10, 50, 200):
            rows = []
            for _ in range(args.repeats):
                seed += 1
                s2 = settings.model_copy(update={"ensemble_batch_size": batch})
                from services.catalog.ensembles import creation as ens_service

                with session_scope(fleet.direct_url) as s:
                    row, _, ids = ens_service.create_ensemble(
                        session=s,
                        blobs=blobs,
                        fragment_id=fid,
                        aero_database_id=aid,
                        tree={"n": batch * 4, "seed": seed, "label": "bench", **FLIGHT},
                        max_members=100_000,
                        batch_size=batch,
                    )
                    eid = row.id
                execute_job(ids[0], s2)  # warm (numba cache, table cache)
                t0 = time.perf_counter()
                for j in ids[1:]:
                    execute_job(j, s2)
                total = (time.perf_counter() - t0) / (len(ids) - 1)
                with session_scope(fleet.direct_url) as s:
                    compute = s.get(Ensemble, eid).compute_time_s / len(ids)
                rows.append((total, compute))
            total = statistics.median(r[0] for r in rows)
            compute = statistics.median(r[1] for r in rows)
            rest = total - compute
            rest_ms.append(rest * 1e3)
            print(
                f"{batch:5d}  {3 * args.repeats:4d}  {total * 1e3:12.1f}  {compute * 1e3:14.1f}  "
                f"{rest * 1e3:11.1f}  {100 * rest / total:6.1f}  {compute / batch * 1e3:10.3f}",
                flush=True,
            )
        per_member = compute / 200
        rest = statistics.median(rest_ms) / 1e3
        print(
            f"batch size for rest < 5 % of the job: {rest / (0.05 / 0.95 * per_member):.0f} members "
            f"(rest {rest * 1e3:.1f} ms per job, {per_member * 1e3:.3f} ms compute per member)"
        )

        # ---------------------------------------------------------------- B: end to end
        print(f"\nB. members/s end to end, {args.members} members, {args.batch} per job", flush=True)
        with session_scope(fleet.direct_url) as s:
            spec_eid = _ensemble(client, fid, aid, args.members, 1)["id"]
        workers = []
        for n_workers in (1, 2):
            while len(workers) < n_workers:
                workers.append(fleet.worker(queues="trajectories", concurrency=1).wait_ready())
            times = []
            for r in range(args.repeats):
                e = _ensemble(client, fid, aid, args.members, 1000 * n_workers + r)
                t0 = time.perf_counter()
                _wait_done(fleet.direct_url, e["id"])
                times.append(time.perf_counter() - t0)
            wall = statistics.median(times)
            print(
                f"fleet, {n_workers} worker process(es): {wall:7.2f} s  "
                f"{args.members / wall:8.0f} members/s (runs {', '.join(f'{x:.2f}' for x in times)})",
                flush=True,
            )
        with session_scope(fleet.direct_url) as s:
            spec = _science(session=s, blobs=blobs, ensemble=s.get(Ensemble, spec_eid))
        for w in (1, 2):
            times = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                run_members(spec, indices=np.arange(args.members), workers=w, progress=False)
                times.append(time.perf_counter() - t0)
            wall = statistics.median(times)
            print(
                f"run_members (fly_batch), workers={w}: {wall:7.2f} s  {args.members / wall:8.0f} members/s  "
                f"(runs {', '.join(f'{x:.2f}' for x in times)})",
                flush=True,
            )
        for w in workers:
            w.stop()

        # ---------------------------------------------------------------- C: insert rate
        print("\nC. member insert rate, one connection: the executemany INSERT ... ON CONFLICT DO NOTHING of")
        print("   issue 10 against write_members (COPY, issue 23), alternating, 20,000 rows a run")
        from sqlalchemy.dialects.postgresql import insert as pg_insert

        from fragmodel.ensemble.results import MemberResults
        from services.catalog.ensembles.members import INSERT_ROWS, _member_rows, write_members
        from services.catalog.ensembles.models import TrajectoryMember

        res = run_members(spec, indices=np.arange(200), workers=1, progress=False)
        template = _member_rows(spec_eid, res, [None] * 200)
        stmt = (
            pg_insert(TrajectoryMember)
            .on_conflict_do_nothing(index_elements=["ensemble_id", "member_index"])
            .returning(TrajectoryMember.member_index)
        )
        rates: dict[str, list[float]] = {"executemany": [], "write_members (COPY)": []}
        base = 10_000_000
        n_rows = 20_000
        for _ in range(args.repeats):
            values = [dict(template[i % 200], member_index=base + i) for i in range(n_rows)]
            base += n_rows
            t0 = time.perf_counter()
            with session_scope(fleet.direct_url) as s:
                for k in range(0, n_rows, INSERT_ROWS):
                    s.execute(stmt, values[k : k + INSERT_ROWS]).all()
            rates["executemany"].append(n_rows / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            for k in range(0, n_rows, 1000):  # batches of 1,000 members, a transaction each
                cols = {c: np.concatenate([np.asarray(v)] * 5) for c, v in res.columns.items()}
                cols["member_index"] = np.arange(1000) + base + k
                with session_scope(fleet.direct_url) as s:
                    write_members(s, spec_eid, MemberResults(cols, res.stations_m), [None] * 1000)
            base += n_rows
            rates["write_members (COPY)"].append(n_rows / (time.perf_counter() - t0))
        for name, runs in rates.items():
            print(
                f"  {name:22s} {statistics.median(runs):9,.0f} rows/s "
                f"(runs {', '.join(f'{x:,.0f}' for x in runs)})"
            )
        print(f"\nload average at end: {os.getloadavg()}")
    finally:
        fleet.close()
    return 0


def _default_job_settings() -> dict:
    """The service's own defaults for everything the test fleet overrides (lease, reaper, retry,
    batch size): the catalogue is measured as deployed, not as the fault tests tune it."""
    from services.catalog.settings import Settings

    keys = (
        "job_lease_s",
        "reaper_interval_s",
        "job_retry_base_s",
        "job_retry_cap_s",
        "job_resend_after_s",
        "aero_chunk_directions",
        "broker_visibility_timeout_s",
    )
    out = {k: Settings.model_fields[k].default for k in keys}
    out["ensemble_batch_size"] = Settings.model_fields["ensemble_batch_size"].default  # None: from cost
    return out


def _cpu_by_process() -> dict[int, tuple[str, float]]:
    """CPU seconds (user + system) of every live process, by pid, with its command name."""
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                raw = f.read()
            with open(f"/proc/{d}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = raw[raw.rindex(")") + 2 :].split()
        out[int(d)] = (
            cmd or raw[raw.index("(") + 1 : raw.rindex(")")],
            (int(fields[11]) + int(fields[12])) / tick,
        )
    return out


def _cpu_groups(before: dict, after: dict, workers) -> dict[str, float]:
    """CPU seconds spent between two :func:`_cpu_by_process` readings, grouped: the worker
    processes (main and pool children), PostgreSQL, Redis, this process, the rest."""
    mains = {w.proc.pid for w in workers}
    groups: dict[str, float] = {}
    for pid, (cmd, t) in after.items():
        dt = t - before.get(pid, (cmd, 0.0))[1]
        if dt <= 0:
            continue
        try:
            with open(f"/proc/{pid}/stat") as f:
                raw = f.read()
            ppid = int(raw[raw.rindex(")") + 2 :].split()[1])
        except OSError:
            ppid = -1
        if pid in mains:
            g = "worker main processes"
        elif ppid in mains:
            g = "worker pool children (the flights)"
        elif "postgres" in cmd:
            g = "postgresql"
        elif "redis" in cmd:
            g = "redis"
        elif pid == os.getpid():
            g = "this bench (API + polling)"
        else:
            g = "other"
        groups[g] = groups.get(g, 0.0) + dt
    return groups


def _phases(workers, ensemble_id: int, wall_s: float) -> None:
    """Where the last catalogue run's worker time went, from the workers' batch log lines."""
    import re

    pat = re.compile(
        rf"batch of ensemble {ensemble_id} members \d+-\d+: fly ([\d.]+) s, write and commit "
        r"([\d.]+) s \((\d+) inserted in ([\d.]+) s\), summary after ([\d.]+) s"
    )
    fly = write = summ = members = 0.0
    n = 0
    for w in workers:
        for m in pat.finditer(w.log()):
            fly += float(m[1])
            write += float(m[2])
            members += float(m[4])
            summ += float(m[5])
            n += 1
    avail = wall_s * len(workers)
    print(
        f"          worker time {avail:.1f} s: fly {fly:.1f} ({100 * fly / avail:.1f} %), write+commit "
        f"{write:.1f} ({100 * write / avail:.1f} %; the member rows {members:.1f}), summary after {summ:.1f} "
        f"({100 * summ / avail:.1f} %), the rest {avail - fly - write - summ:.1f} s "
        f"({100 * (avail - fly - write - summ) / avail:.1f} %: claim, reads, broker, idle) over {n} batches",
        flush=True,
    )


def rate(args) -> int:
    from fragmodel.ensemble.run import run_members
    from fragmodel.geometry import example_fragment_path
    from services.catalog.blobs.store import BlobStore, make_backend
    from services.catalog.ensembles.spec import _science

    print(f"load average at start: {os.getloadavg()}", flush=True)
    overrides = _default_job_settings()
    overrides["max_ensemble_members"] = max(max(args.rate), 100_000)
    print(f"catalogue settings: {overrides}", flush=True)
    fleet = Fleet(("127.0.0.1", 5432), Path(tempfile.mkdtemp(prefix="fragcat-rate-")), **overrides)
    try:
        client = fleet.start_api()
        path = Path(example_fragment_path())
        fid = client.post(
            "/fragments",
            files={"mesh": (path.name, path.read_bytes(), "model/stl")},
            data={"length_unit": "mm", "density_kg_m3": "7800", "name": "example"},
        ).json()["id"]
        workers = [
            fleet.worker(queues="aero,trajectories", concurrency=1).wait_ready() for _ in range(args.workers)
        ]
        t = client.post(
            f"/fragments/{fid}/aero-databases", json={"mach": [3.0, 6.0], "step_deg": 10.0}
        ).json()
        wait_until(lambda: client.get(t["url"]).json()["status"] == "ready", 600, "the table")
        aid = t["id"]
        blobs = BlobStore(make_backend(fleet.settings.blob_location, None))
        # warm: every worker has flown a batch of this table (numba cache, table, spec)
        warm = _ensemble(client, fid, aid, 400 * args.workers, 7)
        _wait_done(fleet.direct_url, warm["id"])
        with session_scope(fleet.direct_url) as s:
            spec0 = _science(session=s, blobs=blobs, ensemble=s.get(Ensemble, warm["id"]))
        run_members(spec0, indices=np.arange(200), workers=None, progress=False)  # warm the bare path
        seed = 1000
        print(f"\n{'members':>8}  {'bare s':>8}  {'bare m/s':>9}  {'cat s':>8}  {'cat m/s':>9}  ratio")
        for n in args.rate:
            bare, cat = [], []
            for _ in range(args.repeats):
                seed += 1
                cpu0 = _cpu_by_process()
                e = _ensemble(client, fid, aid, n, seed)
                t0 = time.perf_counter()
                _wait_done(fleet.direct_url, e["id"], timeout_s=3600)
                cat.append(time.perf_counter() - t0)
                groups = _cpu_groups(cpu0, _cpu_by_process(), workers)
                with session_scope(fleet.direct_url) as s:
                    spec = _science(session=s, blobs=blobs, ensemble=s.get(Ensemble, e["id"]))
                t0 = time.perf_counter()
                run_members(spec, indices=np.arange(n), workers=None, progress=False)
                bare.append(time.perf_counter() - t0)
                print(
                    f"  run: bare {bare[-1]:.2f} s, catalogue {cat[-1]:.2f} s "
                    f"(ratio {bare[-1] / cat[-1]:.3f})",
                    flush=True,
                )
            b, c = statistics.median(bare), statistics.median(cat)
            print(
                f"{n:8d}  {b:8.2f}  {n / b:9.0f}  {c:8.2f}  {n / c:9.0f}  {b / c:.3f}  "
                f"(medians of {args.repeats}; ratios per run "
                f"{', '.join(f'{x / y:.3f}' for x, y in zip(bare, cat, strict=True))})",
                flush=True,
            )
            with session_scope(fleet.direct_url) as s:
                from services.catalog.jobs.models import Job

                row = s.get(Ensemble, e["id"])
                sizes = sorted(
                    j.payload["stop"] - j.payload["start"]
                    for j in s.query(Job).filter(Job.ensemble_id == row.id)
                )
                print(
                    f"          last catalogue run: compute_time_s {row.compute_time_s:.1f} over "
                    f"{args.workers} workers; {len(sizes)} jobs of {sizes[0]}-{sizes[-1]} members "
                    f"(median {sizes[len(sizes) // 2]})",
                    flush=True,
                )
            _phases(workers, row.id, cat[-1])
            print(
                f"          CPU s during the last catalogue run ({cat[-1] * os.cpu_count():.1f} available): "
                + ", ".join(f"{k} {v:.1f}" for k, v in sorted(groups.items(), key=lambda kv: -kv[1])),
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
