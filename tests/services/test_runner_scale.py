"""The local job runner under real use (issue 9, items 1-2): a campaign of well over 1,000 jobs on
the process pool finishes; a pool that has work but no live process is reported unhealthy; an
embedded server killed with SIGKILL resumes its interrupted work within seconds of its restart,
and a graceful stop releases its leases at once."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from sqlalchemy import func, select

from services.catalog.db import session_scope
from services.catalog.ensembles import creation as ensembles
from services.catalog.ensembles.models import Ensemble
from services.catalog.fragments import service as fragments
from services.catalog.jobs.models import Job
from services.catalog.jobs.runner import LocalJobRunner
from tests.services.test_jobs import iso  # noqa: F401  (the isolated-database fixture)

REPO = Path(__file__).resolve().parents[2]
FRAGCAT = str(Path(sys.executable).with_name("fragcat"))
INERTIA = [[5e-6, 0, 0], [0, 4e-6, 0], [0, 0, 3e-6]]


def _fragment(session, name: str) -> int:
    frag, _ = fragments.create_from_mass_properties(
        session=session,
        fragment_in=fragments.MassPropertiesInput(
            name=name, mass_kg=0.05, inertia_kg_m2=INERTIA, center_of_mass_m=[0, 0, 0]
        ),
    )
    return frag.id


def _campaign(settings, n: int, batch: int, seed: int) -> tuple[int, list[int]]:
    """The issue's reproduction: a mass-properties fragment and a huge ensemble of tiny flights."""
    from services.catalog.blobs.store import BlobStore, LocalBlobBackend

    with session_scope(settings.database_url_value) as s:
        row, _, ids = ensembles.create_ensemble(
            session=s,
            blobs=BlobStore(LocalBlobBackend(settings.blob_location)),
            fragment_id=_fragment(s, f"campaign-{seed}"),
            aero_database_id=None,
            tree={"n": n, "seed": seed, "stop": {"time_s": 0.0002}, "aero": {"kind": "none"},
                  "label": "campaign"},
            max_members=n,
            batch_size=batch,
        )
        return row.id, ids


@pytest.mark.slow
def test_a_campaign_of_1100_jobs_on_the_process_pool_finishes(iso):  # noqa: F811
    """Before the fix the pool (max_tasks_per_child=200, 2 processes) stopped for good after 400
    jobs. Here 1,100 jobs run, and the pool is replaced every 300 jobs on the way."""
    settings = iso.model_copy(
        update={
            "job_executor": "process",
            "job_workers": 2,
            "job_recycle_after": 300,
            "reaper_interval_s": 1.0,
            "max_ensemble_members": 25_000,
        }
    )
    eid, ids = _campaign(settings, n=11_000, batch=10, seed=31)
    assert len(ids) == 1100
    runner = LocalJobRunner(settings)
    runner.start()
    try:
        runner.submit(ids)
        t0 = time.monotonic()
        while True:
            with session_scope(settings.database_url_value) as s:
                e = s.get(Ensemble, eid)
                status, n_done = e.status, e.n_done
            if status in ("done", "failed"):
                break
            assert runner.health()["ok"], runner.health()
            assert time.monotonic() - t0 < 400, f"campaign stuck at {n_done} of 11000 members"
            time.sleep(0.5)
    finally:
        runner.shutdown(wait=True)
    assert status == "done" and n_done == 11_000
    with session_scope(settings.database_url_value) as s:
        left = s.scalar(
            select(func.count()).select_from(Job).where(Job.ensemble_id == eid, Job.status != "done")
        )
    assert left == 0


_STALLED_POOL = """
import json, multiprocessing, os, sys, time
from concurrent.futures import ProcessPoolExecutor

from services.catalog.jobs.runner import LocalJobRunner, _run_in_child, _worker_init
from services.catalog.settings import Settings

settings = Settings(database_url=sys.argv[1], blob_dir=sys.argv[2], job_executor="process", job_workers=1)
ids = [int(x) for x in sys.argv[3].split(",")]
runner = LocalJobRunner(settings)
runner.start()
runner._executor.shutdown(wait=True)
# the CPython 3.11 behaviour (gh-115634): a process that exits after its quota is not replaced
runner._executor = ProcessPoolExecutor(
    max_workers=1, mp_context=multiprocessing.get_context("spawn"), max_tasks_per_child=1,
    initializer=_worker_init, initargs=(os.getpid(), settings),
)
runner._executor.submit(_run_in_child, ids[0]).result(timeout=120)
t0 = time.monotonic()
while any(p.is_alive() for p in list(runner._executor._processes.values())):
    assert time.monotonic() - t0 < 30, "the quota-exited process did not exit"
    time.sleep(0.1)
# gh-115634 itself: the exited worker is still counted idle, so submit() spawns no replacement;
# counting it here makes the stall certain (without it, the race sometimes spawned one)
runner._executor._idle_worker_semaphore.release()
runner.publish(ids[1:])  # queued behind a pool with no live process
assert not any(p.is_alive() for p in list(runner._executor._processes.values())), "a process was spawned"
print(json.dumps(runner.health()), flush=True)
os._exit(0)  # such a pool never finishes: interpreter exit would join its manager thread forever
"""


def test_a_pool_with_work_but_no_live_process_is_unhealthy(iso):  # noqa: F811
    """The state the old pool ended in: its processes exited (after their task quota) and none
    replaced them. /health must say so (the runner's health is what /health reports, 503).

    Reproduced in a child process: a pool in that state can never be shut down (its work items
    are 'running' with no process to run them), and joining its manager thread at exit hung the
    whole test session once after the last test had passed."""
    import json

    settings = iso.model_copy(update={"job_executor": "process", "job_workers": 1})
    _eid, ids = _campaign(settings, n=30, batch=10, seed=32)
    out = subprocess.run(
        [sys.executable, "-c", _STALLED_POOL, settings.database_url_value, settings.blob_location,
         ",".join(map(str, ids))],
        cwd=str(REPO), capture_output=True, text=True, timeout=240,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    health = json.loads(out.stdout.strip().splitlines()[-1])
    assert not health["ok"], health
    assert any("no live pool process" in r for r in health["reasons"]), health


# ------------------------------------------------------------------------------ embedded restarts


def _serve(data_dir: Path, port: int, log: Path) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
    env.update(
        FRAGCAT_DATA_DIR=str(data_dir),
        FRAGCAT_JOB_WORKERS="2",
        FRAGCAT_ENSEMBLE_BATCH_SIZE="10",
        PYTHONUNBUFFERED="1",
    )
    return subprocess.Popen(
        [FRAGCAT, "serve", "--port", str(port), "--log-level", "warning"],
        env=env,
        cwd=str(data_dir),
        stdout=log.open("ab"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


def _get(port: int, path: str) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as r:
        return json.load(r)


def _wait_health(port: int, proc: subprocess.Popen, log: Path) -> None:
    t0 = time.monotonic()
    while True:
        assert proc.poll() is None, f"fragcat serve exited: {log.read_text()[-2000:]}"
        try:
            if _get(port, "/health")["status"] == "ok":
                return
        except OSError:
            pass
        assert time.monotonic() - t0 < 60, f"fragcat serve never became healthy: {log.read_text()[-2000:]}"
        time.sleep(0.2)


def _jobs(db: Path) -> list[tuple]:
    with sqlite3.connect(db) as c:
        return c.execute("SELECT id, status, attempts, claimed_at FROM jobs ORDER BY id").fetchall()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
@pytest.mark.parametrize("how", ["kill", "term"])
def test_an_embedded_restart_resumes_interrupted_work_within_seconds(tmp_path, how):
    """Before the fix, batches interrupted by ``kill -9`` or SIGTERM of the server waited the full
    lease (120 s) after the restart. Now the restarted server takes them over at once (their owner
    processes are gone; a graceful stop even released them), well inside the 30 s lease."""
    from datetime import datetime

    data, log, port = tmp_path / "data", tmp_path / "serve.log", _free_port()
    data.mkdir()
    server = _serve(data, port, log)
    try:
        _wait_health(port, server, log)
        from services.catalog.auth.service import create_key

        db = data / "catalog.sqlite3"
        with session_scope(f"sqlite:///{db}") as s:
            key = create_key(session=s, name="restart")

        def post(path, body):
            req = urllib.request.Request(
                f"http://127.0.0.1:{port}{path}",
                data=json.dumps(body).encode(),
                headers={"Content-Type": "application/json", "X-API-Key": key},
            )
            with urllib.request.urlopen(req, timeout=10) as r:
                return json.load(r)

        fid = post(
            "/fragments",
            {"name": "r", "mass_kg": 0.05, "inertia_kg_m2": INERTIA, "center_of_mass_m": [0, 0, 0]},
        )["id"]
        ens = post(
            "/ensembles",
            {
                "fragment_id": fid,
                "n": 60,
                "seed": 33,
                "stop": {"horizontal_speed_m_s": 1500.0},
                "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
                "integrator": {"method": "rk4", "dt_s": 1e-6},
            },
        )
        t0 = time.monotonic()
        while not any(j[1] == "running" for j in _jobs(db)):
            assert time.monotonic() - t0 < 60, "no batch was ever claimed"
            time.sleep(0.05)
        os.killpg(server.pid, signal.SIGKILL if how == "kill" else signal.SIGTERM)
        server.wait(30)
        interrupted = [j[0] for j in _jobs(db) if j[1] == "running"]
        if how == "term":
            assert not interrupted, "a graceful stop puts its running jobs back in the queue"
            interrupted = [j[0] for j in _jobs(db) if j[1] == "queued" and j[2] >= 1]
        assert interrupted, _jobs(db)
        restarted_at = datetime.now().astimezone()
        server = _serve(data, port, log)
        _wait_health(port, server, log)
        t0 = time.monotonic()
        while _get(port, ens["url"])["status"] != "done":
            assert time.monotonic() - t0 < 90, _get(port, ens["url"])
            time.sleep(0.2)
        final = {j[0]: j for j in _jobs(db)}
        for job_id in interrupted:
            claimed = datetime.fromisoformat(final[job_id][3]).replace(tzinfo=restarted_at.tzinfo)
            delay = (claimed.astimezone() - restarted_at).total_seconds()
            assert final[job_id][2] == 2, "the interrupted batch ran once more"
            assert delay < 15, f"job {job_id} resumed {delay:.1f} s after the restart (lease 30 s)"
        assert _get(port, ens["url"])["n_done"] == 60
        assert "re-queue job" in log.read_text(), "each re-queue is logged"
    finally:
        if server.poll() is None:
            os.killpg(server.pid, signal.SIGTERM)
            server.wait(30)
