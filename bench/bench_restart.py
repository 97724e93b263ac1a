"""How fast an embedded server resumes its interrupted ensemble after ``kill -9`` (issue 23).

Starts ``fragcat serve`` on SQLite with the local pool (2 workers, 10 members a job: the
server of tests/services/test_runner_scale.py), submits an ensemble, waits until a batch
runs, kills the server's whole process group with SIGKILL, starts it again and reports, per
repeat: the restarted server's
``/health``, the interrupted job's new claim (its ``claimed_at`` in the database) and the next
member stored, each in seconds after the restart command.

    .venv/bin/python bench/bench_restart.py --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
import statistics
import sys
import tempfile
import time
import urllib.request
from datetime import datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.services.test_runner_scale import INERTIA, _free_port, _get, _jobs, _serve, _wait_health  # noqa: E402


def _post(port: int, key: str, path: str, body: dict) -> dict:
    req = urllib.request.Request(
        f"http://127.0.0.1:{port}{path}",
        data=json.dumps(body).encode(),
        headers={"Content-Type": "application/json", "X-API-Key": key},
    )
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.load(r)


def one(tmp: Path, seed: int) -> dict[str, float]:
    from services.catalog.auth.service import create_key
    from services.catalog.db import dispose_engines, session_scope

    data, log, port = tmp / f"data-{seed}", tmp / f"serve-{seed}.log", _free_port()
    data.mkdir()
    server = _serve(data, port, log)
    try:
        _wait_health(port, server, log)
        db = data / "catalog.sqlite3"
        with session_scope(f"sqlite:///{db}") as s:
            key = create_key(session=s, name="restart")
        dispose_engines()
        fid = _post(
            port,
            key,
            "/fragments",
            {"name": "r", "mass_kg": 0.05, "inertia_kg_m2": INERTIA, "center_of_mass_m": [0, 0, 0]},
        )["id"]
        ens = _post(
            port,
            key,
            "/ensembles",
            {
                "fragment_id": fid,
                "n": 2000,
                "seed": seed,
                "stop": {"horizontal_speed_m_s": 1500.0},
                "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
                "integrator": {"method": "rk4", "dt_s": 1e-6},
            },
        )
        t0 = time.monotonic()
        while not any(j[1] == "running" for j in _jobs(db)):
            assert time.monotonic() - t0 < 60, "no batch was ever claimed"
            time.sleep(0.05)
        time.sleep(0.5)
        os.killpg(server.pid, signal.SIGKILL)
        server.wait(30)
        interrupted = [j[0] for j in _jobs(db) if j[1] == "running"]
        with sqlite3.connect(db) as c:
            before = c.execute("SELECT count(*) FROM trajectory_members").fetchone()[0]
        restarted_at = datetime.now().astimezone()
        t_restart = time.monotonic()
        server = _serve(data, port, log)
        _wait_health(port, server, log)
        health = time.monotonic() - t_restart
        claim = stored = None
        while claim is None or stored is None:
            final = {j[0]: j for j in _jobs(db)}
            if claim is None and all(final[i][2] >= 2 for i in interrupted):
                times = [
                    datetime.fromisoformat(final[i][3]).replace(tzinfo=restarted_at.tzinfo)
                    for i in interrupted
                ]
                claim = max((t.astimezone() - restarted_at).total_seconds() for t in times)
            with sqlite3.connect(db) as c:
                if (
                    stored is None
                    and c.execute("SELECT count(*) FROM trajectory_members").fetchone()[0] > before
                ):
                    stored = time.monotonic() - t_restart
            assert time.monotonic() - t_restart < 120, "nothing resumed in 120 s"
            time.sleep(0.05)
        assert _get(port, ens["url"])["status"] in ("running", "done")
        return {"health": health, "claim": claim, "stored": stored}
    finally:
        if server.poll() is None:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(30)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}", flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="fragcat-restart-"))
    runs = []
    for r in range(args.repeats):
        got = one(tmp, 100 + r)
        runs.append(got)
        print(
            f"  run {r + 1}: /health {got['health']:.2f} s, interrupted job re-claimed {got['claim']:.2f} s, "
            f"next member stored {got['stored']:.2f} s after the restart",
            flush=True,
        )
    for k in ("health", "claim", "stored"):
        print(f"median {k}: {statistics.median(x[k] for x in runs):.2f} s")
    print(f"load average at end: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
