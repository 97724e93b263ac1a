"""Distributed execution on real Redis, real PostgreSQL and real ``fragcat worker`` processes
(issue 10): exactly-once members under crashes, redelivery, broker and database outages."""

from __future__ import annotations

import time

import numpy as np
import pytest

from tests.worker.conftest import wait_for, wait_until
from tests.worker.helpers import ensemble_body, make_fragment, member_indices, member_results

pytestmark = pytest.mark.slow


def _library_members(client, ensemble_id: int, n: int) -> dict[str, np.ndarray]:
    """The same members flown by the library in this process (what the local runner executes)."""
    from fragmodel.ensemble.run import run_members
    from services.catalog.blobs.store import BlobStore, make_backend
    from services.catalog.db import session_scope
    from services.catalog.ensembles.models import Ensemble
    from services.catalog.ensembles.spec import _science

    settings = client.app.state.settings
    blobs = BlobStore(make_backend(settings.blob_location, None))
    with session_scope(settings.database_url_value) as s:
        spec = _science(session=s, blobs=blobs, ensemble=s.get(Ensemble, ensemble_id))
    res = run_members(spec, indices=np.arange(n), workers=1, progress=False)
    c = res.columns
    return {k: np.asarray(c[k]) for k in ("distance_m", "time_s", "final_speed_m_s", "steps")}


def test_a_1000_member_ensemble_across_two_workers_is_exact(fleet):
    client = fleet.start_api()
    workers = [fleet.worker(queues="trajectories").wait_ready() for _ in range(2)]
    fid = make_fragment(client)
    r = client.post("/ensembles", json=ensemble_body(fid, n=1000, seed=11))
    assert r.status_code == 202, r.text
    eid = r.json()["id"]
    done = wait_for(client, r.json()["url"], timeout_s=240)
    assert done["status"] == "done" and done["n_done"] == 1000, done
    assert member_indices(fleet.direct_url, eid) == list(range(1000)), "indices 0..999, each once"
    got = member_results(fleet.direct_url, eid)
    ref = _library_members(client, eid, 1000)
    for key in ("distance_m", "time_s", "final_speed_m_s", "steps"):
        assert np.array_equal(got[key], ref[key]), f"{key}: workers' members differ from the library's"
    both = [w for w in workers if "fragcat.execute_job" in w.log() and "succeeded" in w.log()]
    assert len(both) == 2, "both worker processes executed batches"


def _jobs(url: str, ensemble_id: int):
    from sqlalchemy import select

    from services.catalog.db import session_scope
    from services.catalog.jobs.models import Job

    with session_scope(url) as s:
        return s.execute(
            select(Job.id, Job.status, Job.attempts, Job.error)
            .where(Job.ensemble_id == ensemble_id)
            .order_by(Job.id)
        ).all()


def test_kill_9_of_a_worker_group_mid_batch_loses_and_duplicates_nothing(fleet):
    client = fleet.start_api()
    first = fleet.worker(queues="trajectories").wait_ready()
    fid = make_fragment(client)
    # dt 1 us: ~40,000 RK4 steps a member, ~1-2 s a 50-member batch, so the kill lands inside one
    r = client.post("/ensembles", json=ensemble_body(fid, n=200, seed=12, dt_s=1e-6))
    assert r.status_code == 202, r.text
    eid = r.json()["id"]
    running = wait_until(
        lambda: [j for j in _jobs(fleet.direct_url, eid) if j.status == "running"],
        60,
        "a batch to be claimed",
    )
    first.kill_group()
    rows = {j.id: j for j in _jobs(fleet.direct_url, eid)}
    assert rows[running[0].id].status == "running", "the kill landed while the batch ran"
    assert len(member_indices(fleet.direct_url, eid)) < 200
    fleet.worker(queues="trajectories").wait_ready()  # the replacement
    done = wait_for(client, r.json()["url"], timeout_s=240)
    assert done["status"] == "done" and done["n_done"] == 200, done
    assert member_indices(fleet.direct_url, eid) == list(range(200)), "exactly the right members, each once"
    rows = {j.id: j for j in _jobs(fleet.direct_url, eid)}
    assert rows[running[0].id].attempts == 2, "the killed batch ran once more, after its lease expired"
    assert {j.status for j in rows.values()} == {"done"}


def test_kill_9_while_the_probe_plans_then_mid_plan_loses_and_duplicates_nothing(pg_server, tmp_path):
    """Issue 23's default plan (jobs sized from the probe's cost) under two kill -9: the worker
    dies while the probe job runs (no plan exists yet: it is in the probe's result transaction),
    the replacement re-runs the probe and plans once; then it dies inside a planned job. Every
    member lands exactly once, as the library flies it."""
    from sqlalchemy import select

    from services.catalog.db import session_scope
    from services.catalog.jobs.models import Job
    from tests.worker.conftest import Fleet

    fleet = Fleet(pg_server, tmp_path, ensemble_batch_size=None)
    try:
        client = fleet.start_api()
        first = fleet.worker(queues="trajectories").wait_ready()
        fid = make_fragment(client)
        n = 600
        r = client.post("/ensembles", json=ensemble_body(fid, n=n, seed=13, dt_s=1e-6))
        assert r.status_code == 202, r.text
        eid = r.json()["id"]

        def payloads():
            with session_scope(fleet.direct_url) as s:
                return [
                    (j.id, j.status, j.attempts, j.payload)
                    for j in s.scalars(select(Job).where(Job.ensemble_id == eid).order_by(Job.id))
                ]

        wait_until(
            lambda: any(st == "running" and "plan_until" in p for _, st, _, p in payloads()),
            60,
            "the probe job to be claimed",
        )
        first.kill_group()
        assert len(payloads()) == 2, "no plan before the probe's transaction commits"
        second = fleet.worker(queues="trajectories").wait_ready()
        wait_until(
            lambda: any(st == "running" for _, st, _, p in payloads()[2:]), 120, "a planned job to run"
        )
        second.kill_group()
        fleet.worker(queues="trajectories").wait_ready()
        done = wait_for(client, r.json()["url"], timeout_s=240)
        assert done["status"] == "done" and done["n_done"] == n, done
        assert member_indices(fleet.direct_url, eid) == list(range(n)), "exactly the right members, each once"
        jobs = payloads()
        ranges = sorted((p["start"], p["stop"]) for _, _, _, p in jobs)
        assert ranges[0][0] == 0 and ranges[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:], strict=False)), "one plan: a partition"
        assert {st for _, st, _, _ in jobs} == {"done"}
        probe = next(a for _, _, a, p in jobs if "plan_until" in p)
        assert probe == 2, "the killed probe ran once more"
        assert max(a for _, _, a, _ in jobs) == 2
        got = member_results(fleet.direct_url, eid)
        ref = _library_members(client, eid, n)
        for key in ("distance_m", "time_s", "final_speed_m_s", "steps"):
            assert np.array_equal(got[key], ref[key]), key
    finally:
        fleet.close()


def test_redis_killed_and_restarted_on_its_files_loses_no_queued_work(fleet):
    client = fleet.start_api()
    fid = make_fragment(client)
    r = client.post("/ensembles", json=ensemble_body(fid, n=150, seed=13))
    assert r.status_code == 202, r.text
    import redis

    depth = wait_until(
        lambda: redis.Redis(port=fleet.redis.port).llen("trajectories"), 10, "the batches to reach Redis"
    )
    assert depth == 3, "150 members in batches of 50: three messages wait (no worker runs yet)"
    fleet.redis.kill()
    health = client.get("/health")
    assert health.status_code == 503, health.text
    assert "broker unreachable" in " ".join(health.json()["job_runner"]["reasons"])
    # a submission while the broker is down still succeeds: the database committed; the reaper sends it later
    r2 = client.post("/ensembles", json=ensemble_body(fid, n=50, seed=14))
    assert r2.status_code == 202, r2.text
    fleet.redis.start()  # same port, same append-only files
    assert redis.Redis(port=fleet.redis.port).llen("trajectories") >= 3, "the queued messages survived"
    fleet.worker(queues="trajectories").wait_ready()
    for resp, n in ((r, 150), (r2, 50)):
        done = wait_for(client, resp.json()["url"], timeout_s=120)
        assert done["status"] == "done" and done["n_done"] == n, done
        assert member_indices(fleet.direct_url, resp.json()["id"]) == list(range(n))
    assert client.get("/health").status_code == 200


def test_the_same_message_delivered_twice_gives_one_set_of_results(fleet):
    from services.catalog.jobs.runner import CeleryPublisher

    client = fleet.start_api()
    fid = make_fragment(client)
    fleet.app.state.runner.shutdown()  # no reaper: only the messages sent by hand below
    r = client.post("/ensembles", json=ensemble_body(fid, n=50, seed=15))
    eid = r.json()["id"]
    (job,) = _jobs(fleet.direct_url, eid)
    publisher = CeleryPublisher(fleet.settings)
    publisher.publish([job.id])
    publisher.publish([job.id])  # a duplicate delivery (two messages for one job in the queue)
    fleet.worker(queues="trajectories", concurrency=2).wait_ready()
    done = wait_for(client, r.json()["url"], timeout_s=120)
    assert done["n_done"] == 50 and member_indices(fleet.direct_url, eid) == list(range(50))
    import redis

    wait_until(lambda: redis.Redis(port=fleet.redis.port).llen("trajectories") == 0, 30, "the queue to drain")
    time.sleep(1.0)
    (job,) = _jobs(fleet.direct_url, eid)
    assert job.status == "done" and job.attempts == 1, (
        "the second delivery found the job done and did nothing"
    )
    assert member_indices(fleet.direct_url, eid) == list(range(50))


def test_a_job_that_always_fails_ends_failed_after_the_attempt_limit(fleet):
    """Another writer holds the batch's member rows (an uncommitted insert of member 0): every
    attempt hits the lock timeout, a transient error, and is retried with backoff until the
    attempt limit; then the job and its ensemble are failed with the error, and nothing loops."""
    import psycopg

    client = fleet.start_api()
    fid = make_fragment(client)
    r = client.post("/ensembles", json=ensemble_body(fid, n=10, seed=16))
    eid = r.json()["id"]
    host, port = fleet.pg
    blocker = psycopg.connect(host=host, port=port, user="postgres", dbname=fleet.db_name)
    try:
        blocker.execute(
            "INSERT INTO trajectory_members (ensemble_id, member_index, scale, initial_speed_m_s, "
            "initial_angular_speed_rad_s, stop_reason, time_s, distance_m, steps, final_speed_m_s, "
            "final_horizontal_speed_m_s, final_angular_speed_rad_s, final_drift_m, tumbling, final_x_m, "
            "final_y_m, final_z_m, initial_state, final_state, stations) VALUES "
            "(%s, 0, 1, 0, 0, 'x', 0, 0, 0, 0, 0, 0, 0, '', 0, 0, 0, '{}', '{}', '{}')",
            (eid,),
        )  # left uncommitted: the row lock is held
        fleet.worker(queues="trajectories", db_lock_timeout_ms=300).wait_ready()
        final = wait_for(client, r.json()["url"], timeout_s=120)
    finally:
        blocker.rollback()
        blocker.close()
    assert final["status"] == "failed", final
    assert "lock" in final["error"].lower(), final["error"]
    (job,) = _jobs(fleet.direct_url, eid)
    assert job.status == "failed" and job.attempts == fleet.settings.job_max_attempts, job
    assert "LockNotAvailable" in job.error or "lock timeout" in job.error, job.error
    time.sleep(2.0)
    (again,) = _jobs(fleet.direct_url, eid)
    assert again == job, "nothing loops: the failed job is left alone"
    assert member_indices(fleet.direct_url, eid) == [], "no half-written members"


def test_a_table_built_on_the_aero_queue_equals_the_local_build(fleet):
    from fragmodel.aero import build_table
    from fragmodel.geometry import Fragment
    from services.catalog.fragments.service import load_mesh_bytes
    from tests.services.meshes import box_stl

    client = fleet.start_api()
    fleet.worker(queues="aero").wait_ready()
    stl = box_stl((0.03, 0.02, 0.01))
    up = client.post(
        "/fragments",
        files={"mesh": ("box.stl", stl, "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "aero-queue-box"},
    )
    assert up.status_code in (200, 201), up.text
    body = {"method": "newtonian", "mach": [3.0, 5.0], "step_deg": 15.0, "symmetry": "none"}
    r = client.post(f"/fragments/{up.json()['id']}/aero-databases", json=body)
    assert r.status_code == 202, r.text
    final = wait_for(client, r.json()["url"], timeout_s=120)
    assert final["status"] == "ready" and final["chunks_done"] == final["chunks_total"] >= 4, final
    arr = np.asarray(client.get(r.json()["coefficients_url"]).json()["coefficients"])
    loaded = load_mesh_bytes(stl, "box.stl", "m")
    direct = build_table(Fragment.from_mesh(loaded.mesh, 7800.0, name="b"), [3.0, 5.0], 15.0, symmetry="none")
    assert np.array_equal(arr, direct.coefficients), "chunks on the aero workers + assemble == build_table"


def test_database_unreachable_for_seconds_workers_back_off_and_resume(pg_server, tmp_path):
    """API and worker reach PostgreSQL through a proxy that is stopped for a few seconds in the
    middle of an ensemble: the API answers 503 meanwhile, the worker backs off, and the ensemble
    completes with every member exactly once."""
    from tests.worker.conftest import Fleet
    from tests.worker.proxy import TcpProxy

    proxy = TcpProxy(pg_server)
    fleet = Fleet(pg_server, tmp_path, db_host="127.0.0.1", db_port=proxy.port)
    try:
        client = fleet.start_api()
        fleet.worker(queues="trajectories").wait_ready()
        fid = make_fragment(client)
        r = client.post("/ensembles", json=ensemble_body(fid, n=300, seed=17, dt_s=4e-6))
        assert r.status_code == 202, r.text
        eid = r.json()["id"]
        wait_until(lambda: 0 < len(member_indices(fleet.direct_url, eid)), 60, "the first batch to land")
        proxy.stop()
        try:
            outage = client.get(f"/ensembles/{eid}")
            assert outage.status_code == 503, outage.text
            assert client.get("/health").status_code == 503
            time.sleep(4.0)
        finally:
            proxy.start()
        done = wait_for(client, r.json()["url"], timeout_s=180)
        assert done["status"] == "done" and done["n_done"] == 300, done
        assert member_indices(fleet.direct_url, eid) == list(range(300)), "every member exactly once"
        log = fleet.workers[0].log()
        assert "database unavailable" in log or "OperationalError" in log, "the worker saw the outage"
        # every try is retried, however long the outage: Celery's default of 3 retries used to
        # end in "raised unexpected" (the message acknowledged, the job left to the reaper)
        assert "raised unexpected" not in log, log[-3000:]
    finally:
        fleet.close()
        proxy.stop()


def test_progress_queue_depth_and_metrics_are_visible(fleet):
    """With no worker running, a submitted ensemble's batches wait in Redis: /jobs/queues and
    /metrics show them per queue; once a worker drains them, durations and counts appear."""
    client = fleet.start_api()
    fid = make_fragment(client)
    r = client.post("/ensembles", json=ensemble_body(fid, n=100, seed=18))
    assert r.status_code == 202, r.text

    seen = []

    def waiting():
        q = {x["queue"]: x for x in client.get("/jobs/queues").json()["data"]}
        seen.append(q["trajectories"])
        return q if q["trajectories"]["broker_depth"] == 2 else None

    try:
        q = wait_until(waiting, 10, "two batches to wait in the trajectories queue")
    except AssertionError as exc:
        raise AssertionError(f"{exc}; last seen {seen[-1:]}") from None
    assert q["trajectories"]["queued"] == 2 and q["aero"]["queued"] == 0
    m = client.get("/metrics")
    assert m.status_code == 200 and m.headers["content-type"].startswith("text/plain")
    assert 'fragcat_queue_depth{queue="trajectories"} 2.0' in m.text, m.text
    assert 'fragcat_jobs{kind="ensemble_batch",queue="trajectories",status="queued"} 2.0' in m.text
    fleet.worker(queues="trajectories").wait_ready()
    wait_for(client, r.json()["url"], timeout_s=120)
    m = client.get("/metrics").text
    assert 'fragcat_jobs{kind="ensemble_batch",queue="trajectories",status="done"} 2.0' in m
    assert 'fragcat_job_duration_seconds_count{kind="ensemble_batch"} 2.0' in m
    assert "fragcat_members_total 100.0" in m
    q = {x["queue"]: x for x in client.get("/jobs/queues").json()["data"]}
    assert q["trajectories"]["done"] == 2 and q["trajectories"]["done_last_minute"] == 2
    assert q["trajectories"]["eta_s"] == 0.0
