"""Hazard studies in Celery mode (issue 24): two worker processes on Redis and PostgreSQL, a
worker killed with -9 in the middle of the study. Every batch of members lands exactly once,
every job ends done, and the assembled study is ``fragmodel hazard``'s for the same
description and seed."""

from __future__ import annotations

import copy

from sqlalchemy import select

from tests.hazard.helpers import comparable, library_json
from tests.hazard.test_run import CYL
from tests.worker.conftest import wait_for, wait_until


def test_kill_9_during_a_hazard_study_loses_and_duplicates_nothing(pg_server, tmp_path):
    from services.catalog.db import session_scope
    from services.catalog.hazard.models import HazardBatch
    from services.catalog.jobs.models import Job
    from tests.worker.conftest import Fleet

    n = 240
    tree = copy.deepcopy(CYL)
    tree["ensemble"] = {"n": n, "seed": 17}
    fleet = Fleet(pg_server, tmp_path, hazard_batch_size=20)
    try:
        client = fleet.start_api()
        first = fleet.worker().wait_ready()
        fleet.worker().wait_ready()
        r = client.post("/hazard-studies", json=tree)
        assert r.status_code == 202, r.text
        sid = r.json()["id"]

        def jobs():
            with session_scope(fleet.direct_url) as s:
                return [
                    (j.kind, j.status, j.attempts, j.payload)
                    for j in s.scalars(select(Job).where(Job.hazard_study_id == sid).order_by(Job.id))
                ]

        def both_flying():
            js = jobs()
            done = sum(1 for k, st, *_ in js if k == "hazard_batch" and st == "done")
            running = sum(1 for k, st, *_ in js if k == "hazard_batch" and st == "running")
            return done >= 2 and running >= 2  # one batch on each worker (concurrency 1)

        wait_until(both_flying, 180, "batches done and one running on each worker")
        first.kill_group()
        fleet.worker().wait_ready()  # the replacement
        done = wait_for(client, r.json()["url"], timeout_s=300)
        assert done["status"] == "done" and done["n_done"] == n, done
        final = jobs()
        assert {st for _, st, *_ in final} == {"done"}, final
        kinds = [k for k, *_ in final]
        assert kinds.count("hazard_prepare") == 1 and kinds.count("hazard_assemble") == 1
        assert kinds.count("hazard_batch") == n // 20
        assert max(a for _, _, a, _ in final) >= 2, "a job ran again after the kill"
        with session_scope(fleet.direct_url) as s:
            ranges = [
                tuple(x)
                for x in s.execute(
                    select(HazardBatch.start, HazardBatch.stop)
                    .where(HazardBatch.study_id == sid)
                    .order_by(HazardBatch.start)
                ).all()
            ]
        assert ranges == [(a, a + 20) for a in range(0, n, 20)], "every member once"
        summary = client.get(done["summary_url"]).json()
        assert comparable(summary) == comparable(library_json(tree, tmp_path / "local"))
    finally:
        fleet.close()
