"""The job machinery on its own PostgreSQL database (no API runner touching it): lease claims,
fencing, re-queue of expired leases and never-submitted jobs after a restart, permanent failures.
Runners here use the production executor (spawned worker processes)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from datetime import timedelta

import pytest
from alembic import command
from sqlalchemy import select, text, update

from services.catalog.blobs.store import BlobStore, LocalBlobBackend
from services.catalog.db import get_engine, session_scope, utcnow
from services.catalog.ensembles import creation as ensembles
from services.catalog.ensembles import members as ensemble_members
from services.catalog.ensembles.models import Ensemble
from services.catalog.fragments import service as fragments
from services.catalog.jobs import service as jobs
from services.catalog.jobs.context import JobContext, LeaseLost
from services.catalog.jobs.models import Job
from services.catalog.jobs.runner import LocalJobRunner
from services.catalog.settings import Settings
from tests.services.conftest import alembic_config, create_database, drop_database, wait_until


@pytest.fixture(scope="module")
def iso(pg_server, tmp_path_factory):
    """Settings of an isolated, migrated database and blob directory."""
    host, port = pg_server
    name = create_database(host, port)
    url = f"postgresql+psycopg://postgres@{host}:{port}/{name}"
    command.upgrade(alembic_config(url), "head")
    settings = Settings(
        database_url=url,
        blob_dir=str(tmp_path_factory.mktemp("iso-blobs")),
        job_executor="process",  # as fragcat serve runs jobs: spawned worker processes
        job_workers=2,
        job_lease_s=5.0,
        job_max_attempts=3,
        reaper_interval_s=3600.0,
        ensemble_batch_size=4,
    )
    yield settings
    from services.catalog.db import get_engine

    get_engine(url).dispose()
    drop_database(host, port, name)


def _ensemble(settings, n=8, seed=1, corrupt=False, name="jobs", require_new=True) -> tuple[int, list[int]]:
    """An ensemble and its queued batch jobs, created but NOT submitted (as if the API died)."""
    blobs = BlobStore(LocalBlobBackend(settings.blob_location))
    with session_scope(settings.database_url_value) as s:
        frag, _ = fragments.create_from_mass_properties(
            session=s,
            fragment_in=fragments.MassPropertiesInput(
                name=name,
                mass_kg=0.05,
                inertia_kg_m2=[[5e-6, 0, 0], [0, 4e-6, 0], [0, 0, 3e-6]],
                center_of_mass_m=[0, 0, 0],
            ),
        )
        row, created, ids = ensembles.create_ensemble(
            session=s,
            blobs=blobs,
            fragment_id=frag.id,
            aero_database_id=None,
            tree={
                "n": n,
                "seed": seed,
                "stop": {"horizontal_speed_m_s": 2000.0},
                "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
                "label": name,
            },
            max_members=1000,
            batch_size=settings.ensemble_batch_size,
        )
        assert created or not require_new
        if corrupt:
            spec = dict(row.spec)
            spec["stop"] = {}  # no stop condition: the batch cannot decode the stored tree
            row.spec = spec
        return row.id, ids


def _wait(settings, ensemble_id, timeout_s=60.0) -> Ensemble:
    t0 = time.monotonic()
    while True:
        with session_scope(settings.database_url_value) as s:
            e = s.get(Ensemble, ensemble_id)
            if e.status in ("done", "failed"):
                return e
        assert time.monotonic() - t0 < timeout_s, f"ensemble {ensemble_id} still {e.status}"
        time.sleep(0.1)


def test_claim_is_exclusive_and_fenced(iso):
    _, ids = _ensemble(iso, seed=2)
    job_id = ids[0]
    url = iso.database_url_value
    with session_scope(url) as s:
        first = jobs.claim(session=s, job_id=job_id, lease_s=60, max_attempts=3)
    with session_scope(url) as s:
        second = jobs.claim(session=s, job_id=job_id, lease_s=60, max_attempts=3)
    assert first == 1 and second is None, "a live lease cannot be claimed again"
    with session_scope(url) as s:  # the owner dies: its lease expires
        s.execute(update(Job).where(Job.id == job_id).values(lease_until=utcnow() - timedelta(seconds=1)))
    with session_scope(url) as s:
        third = jobs.claim(session=s, job_id=job_id, lease_s=60, max_attempts=3)
    assert third == 2, "an expired lease is re-claimed with the next attempt number"
    with session_scope(url) as s:
        assert not jobs.heartbeat(session=s, job_id=job_id, attempt=1, lease_s=60), "old owner lost the job"
        assert jobs.heartbeat(session=s, job_id=job_id, attempt=2, lease_s=60)
    ctx = JobContext(
        job_id=job_id,
        kind="ensemble_batch",
        payload={},
        attempt=1,
        aero_database_id=None,
        ensemble_id=None,
        sessions=None,
        blobs=None,
        settings=iso,
    )
    with pytest.raises(LeaseLost), session_scope(url) as s:
        ctx.finish(s)
    with session_scope(url) as s:
        assert s.get(Job, job_id).status == "running", "the stale owner's finish changed nothing"


def test_restart_requeues_never_submitted_and_expired_jobs(iso):
    eid, ids = _ensemble(iso, n=12, seed=3)
    assert len(ids) == 3
    url = iso.database_url_value
    with session_scope(url) as s:  # one batch was claimed by a worker that then died
        assert jobs.claim(session=s, job_id=ids[1], lease_s=60, max_attempts=3) == 1
        s.execute(update(Job).where(Job.id == ids[1]).values(lease_until=utcnow() - timedelta(seconds=1)))
    runner = LocalJobRunner(iso)  # "the API restarted": start() reaps once immediately
    runner.start()
    try:
        e = _wait(iso, eid)
    finally:
        runner.shutdown(wait=True)
    assert e.status == "done" and e.n_done == 12
    with session_scope(url) as s:
        rows = s.execute(select(Job.id, Job.status, Job.attempts).where(Job.ensemble_id == eid)).all()
    assert {r.status for r in rows} == {"done"}
    assert {r.id: r.attempts for r in rows}[ids[1]] == 2, "the dead worker's job ran once more"
    with session_scope(url) as s:
        members = ensemble_members.list_members(
            session=s, conditions=ensemble_members.member_conditions(ensemble_id=eid), limit=None
        )[0]
    assert [m.member_index for m in members] == list(range(12)), "every member exactly once"


def test_permanent_failure_marks_job_and_ensemble_failed(iso):
    eid, ids = _ensemble(iso, n=4, seed=4, corrupt=True)
    runner = LocalJobRunner(iso)
    runner.start()
    try:
        e = _wait(iso, eid)
    finally:
        runner.shutdown(wait=True)
    assert e.status == "failed" and "stop condition" in e.error, e.error
    with session_scope(iso.database_url_value) as s:
        job = s.get(Job, ids[0])
    assert job.status == "failed" and job.attempts == 1, "bad input is not retried"
    assert "SchemaError" in job.error, job.error  # a ValueError naming the field: bad input


def test_exhausted_attempts_are_failed_by_the_reaper(iso):
    eid, ids = _ensemble(iso, n=4, seed=5)
    url = iso.database_url_value
    with session_scope(url) as s:
        s.execute(
            update(Job)
            .where(Job.id == ids[0])
            .values(
                status="running", attempts=iso.job_max_attempts, lease_until=utcnow() - timedelta(seconds=1)
            )
        )
    runner = LocalJobRunner(iso)
    try:
        runner.reap()
    finally:
        runner.shutdown(wait=True)
    with session_scope(url) as s:
        assert s.get(Job, ids[0]).status == "failed"
        e = s.get(Ensemble, eid)
    assert e.status == "failed" and "worker lost" in e.error


def test_concurrent_identical_submissions_make_one_ensemble(iso):
    """Eight threads submit the same ensemble at once: one row, one set of jobs (unique input hash,
    the losers of the insert race find the winner's row)."""
    import threading

    from sqlalchemy import func

    results, errors = [], []
    barrier = threading.Barrier(8)

    def submit():
        try:
            barrier.wait()
            results.append(_ensemble_quiet(iso, n=8, seed=99))
        except Exception as exc:  # collected and asserted below
            errors.append(exc)

    threads = [threading.Thread(target=submit) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    assert len({eid for eid, _ in results}) == 1, results
    assert sum(len(ids) for _, ids in results) == 2, "8 members in batches of 4: two jobs, queued once"
    with session_scope(iso.database_url_value) as s:
        n = s.scalar(select(func.count()).select_from(Job).where(Job.ensemble_id == results[0][0]))
    assert n == 2


def _ensemble_quiet(settings, n, seed):
    """Like _ensemble but tolerant of an existing row (returns its id and no job ids)."""
    return _ensemble(settings, n=n, seed=seed, name="race", require_new=False)


def _children(pid: int) -> set[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return {int(x) for x in out.split()}


def _cmdline(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""


def _sessions_blocked_by(url: str, backend_pid: int) -> int:
    with get_engine(url).connect() as c:
        return c.execute(
            text("SELECT count(*) FROM pg_stat_activity WHERE :h = ANY(pg_blocking_pids(pid))"),
            {"h": backend_pid},
        ).scalar_one()


def test_a_killed_worker_process_loses_no_work(iso):
    """SIGKILL the pool process while it holds a job: the pool is replaced, the lease expires, the
    reaper re-submits the job and the second attempt completes it (the real "worker lost" path).

    The kill must land mid-job whatever the machine's speed or the numba cache: this test holds
    the ensemble row's lock (SELECT ... FOR UPDATE in an open transaction), the batch claims its
    job and then blocks on that row, and the test waits until PostgreSQL shows the worker's
    session waiting on the test's, then kills the worker and only then releases the row."""
    settings = iso.model_copy(
        update={"job_executor": "process", "job_workers": 1, "job_lease_s": 2.0, "reaper_interval_s": 0.5}
    )
    eid, ids = _ensemble(settings, n=2, seed=6)
    url = settings.database_url_value
    me = os.getpid()
    before = _children(me)
    with get_engine(url).connect() as barrier:
        tx = barrier.begin()
        barrier.execute(text("SELECT id FROM ensembles WHERE id = :id FOR UPDATE"), {"id": eid})
        holder = barrier.execute(text("SELECT pg_backend_pid()")).scalar_one()
        runner = LocalJobRunner(settings)
        runner.start()
        try:
            wait_until(  # from another session: pg_stat_activity is a per-transaction snapshot
                lambda: _sessions_blocked_by(url, holder),
                90.0,
                "the batch job never reached the ensemble row held by the test",
            )
            with session_scope(url) as s:
                job = s.get(Job, ids[0])
                status, attempts, owner = job.status, job.attempts, job.owner
            assert status == "running" and attempts == 1, (status, attempts)
            new = {p for p in _children(me) - before if "resource_tracker" not in _cmdline(p)}
            victims = new
            parts = (owner or "").split(":")
            if len(parts) >= 2 and parts[1].isdigit() and int(parts[1]) in new:
                victims = {int(parts[1])}  # the job's recorded owner process
            assert victims and me not in victims, (owner, new)
            for pid in victims:
                os.kill(pid, signal.SIGKILL)
            tx.commit()  # release the row: the dead worker's transaction rolls back, the re-run proceeds
            e = _wait(settings, eid, timeout_s=120)
        finally:
            if tx.is_active:
                tx.rollback()
            runner.shutdown(wait=True)
    assert e.status == "done" and e.n_done == 2
    with session_scope(url) as s:
        job = s.get(Job, ids[0])
    assert job.status == "done" and job.attempts == 2, "exactly one re-run after the kill"
