"""Deleting an ensemble stops its running batches on a real ``fragcat worker`` (issue 25,
item 10): before, a deleted ensemble's batch kept its core busy to the end (11.5 minutes seen)
and then failed on the members' foreign key."""

from __future__ import annotations

import re
import time

import pytest

from tests.worker.conftest import Fleet, wait_for, wait_until
from tests.worker.helpers import ensemble_body, make_fragment, member_count

pytestmark = pytest.mark.slow


@pytest.fixture
def one_batch_fleet(pg_server, tmp_path):  # noqa: F811 - pg_server comes from the conftest
    f = Fleet(pg_server, tmp_path, ensemble_batch_size=2000)  # one job flies the whole ensemble
    try:
        yield f
    finally:
        f.close()


def _job_rows(url: str, ensemble_id: int) -> list:
    from sqlalchemy import select

    from services.catalog.db import session_scope
    from services.catalog.jobs.models import Job

    with session_scope(url) as s:
        return list(s.execute(select(Job.id, Job.status).where(Job.ensemble_id == ensemble_id)).all())


def test_a_deleted_ensembles_running_batch_stops_and_the_worker_is_free_at_once(one_batch_fleet):
    fleet = one_batch_fleet
    client = fleet.start_api()
    worker = fleet.worker(queues="trajectories", concurrency=1).wait_ready()
    fid = make_fragment(client, name="delete-me")
    # 2000 members of ~375,000 steps (dt 2e-7 s): 7.5e8 member-steps, about a minute of one core
    r = client.post("/ensembles", json=ensemble_body(fid, n=2000, seed=5, dt_s=2e-7))
    assert r.status_code == 202, r.text
    long = r.json()
    wait_until(lambda: [s for _, s in _job_rows(fleet.direct_url, long["id"])] == ["running"], 60,
               "the long batch to run")
    time.sleep(3.0)  # well inside the flight (a minute), past the kernel's load
    assert client.get(long["url"]).json()["n_done"] == 0, "the batch is still flying"

    t_delete = time.monotonic()
    assert client.delete(long["url"]).status_code == 204
    # a small ensemble submitted right after runs promptly on the same (single) worker process:
    # before, it waited for the deleted ensemble's batch to fly to its end (~a minute here)
    r = client.post("/ensembles", json=ensemble_body(fid, n=10, seed=6))
    assert r.status_code == 202, r.text
    small = wait_for(client, r.json()["url"], timeout_s=30)
    took = time.monotonic() - t_delete
    assert small["status"] == "done", small
    assert took < 15, f"the next job finished {took:.1f} s after the delete: the worker was still busy"
    assert "was deleted" in worker.log(), worker.log()[-3000:]

    # nothing of the deleted ensemble came back, and the worker said so quietly (no traceback)
    time.sleep(1.0)
    assert client.get(long["url"]).status_code == 404
    assert member_count(fleet.direct_url, long["id"]) == 0
    assert _job_rows(fleet.direct_url, long["id"]) == []
    log = worker.log()
    assert "succeeded" in log and re.search(r"succeeded in [0-9.]+s: 'cancelled'", log), log[-3000:]
    assert "Traceback" not in log and "ForeignKeyViolation" not in log, log[-3000:]
