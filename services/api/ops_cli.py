"""``fragcat worker``, ``fragcat beat`` and ``fragcat jobs``: running and operating the Celery fleet.

fragcat worker [--queues aero,trajectories] [--concurrency N]
    a Celery worker executing catalogue jobs (defaults: every queue, one process per core)
fragcat beat
    the periodic reaper (expired leases, unsent or lost messages, exhausted jobs); several
    instances are safe: a PostgreSQL advisory lock lets exactly one sweep at a time (the API
    in Celery mode also sweeps under the same lock, so beat is optional beside it)
fragcat jobs list [--status S] [--kind K] [--ensemble ID] [--aero-database ID] [--limit N] [--json]
fragcat jobs requeue ID [ID ...]   put failed jobs back in the queue (fresh attempts) and publish
fragcat jobs cancel ID [ID ...]    fail queued or running jobs now (their ensemble/table fails)
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading


def _settings():
    from services.api.cli import _settings as settings

    return settings()


def cmd_worker(args) -> int:
    from services.catalog.jobs.service import QUEUE_NAMES

    queues = [q.strip() for q in args.queues.split(",") if q.strip()]
    unknown = sorted(set(queues) - set(QUEUE_NAMES))
    if unknown or not queues:
        from services.api.cli import UserError

        raise UserError(
            f"unknown queue(s) {', '.join(unknown) or '(none)'}; the queues are {', '.join(QUEUE_NAMES)}"
        )
    settings = _settings()
    if settings.broker_url is None or settings.is_sqlite:
        from services.api.cli import UserError

        raise UserError(
            "fragcat worker needs FRAGCAT_BROKER_URL=redis://... and FRAGCAT_DATABASE_URL=postgresql://... "
            "(the embedded default runs jobs inside `fragcat serve` and needs no worker)"
        )
    from services.worker.app import app

    concurrency = args.concurrency or os.cpu_count() or 1
    argv = [
        "worker",
        "--queues",
        ",".join(queues),
        "--concurrency",
        str(concurrency),
        "-O",
        "fair",
        "--loglevel",
        args.log_level.upper(),
        "--hostname",
        f"fragcat-{'-'.join(queues)}-{os.getpid()}@%h",
        "--without-gossip",
        "--without-mingle",
    ]
    print(f"fragcat: worker on queues {', '.join(queues)} with {concurrency} process(es)", file=sys.stderr)
    app.worker_main(argv)
    return 0


def cmd_beat(args) -> int:
    from services.catalog.db import configure_engines, session_factory
    from services.catalog.jobs.execute import sweep
    from services.catalog.jobs.runner import REAPER_LOCK_KEY, CeleryPublisher

    settings = _settings()
    if settings.broker_url is None or settings.is_sqlite:
        from services.api.cli import UserError

        raise UserError(
            "fragcat beat needs FRAGCAT_BROKER_URL=redis://... and a PostgreSQL FRAGCAT_DATABASE_URL"
        )
    configure_engines(settings)
    publisher = CeleryPublisher(settings)
    sessions = session_factory(settings.database_url_value)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    interval = args.interval or settings.reaper_interval_s
    print(f"fragcat: beat sweeping the job table every {interval} s", file=sys.stderr)
    while not stop.is_set():
        try:
            report = sweep(
                sessions=sessions, publish=publisher.publish, settings=settings, advisory_lock=REAPER_LOCK_KEY
            )
            if report and (report.failed or report.requeued or report.published):
                print(
                    f"fragcat beat: failed {len(report.failed)}, re-queued {len(report.requeued)}, "
                    f"published {len(report.published)}",
                    file=sys.stderr,
                    flush=True,
                )
        except Exception as exc:  # the database or the broker is down: next round
            print(f"fragcat beat: sweep failed: {type(exc).__name__}: {exc}", file=sys.stderr, flush=True)
        stop.wait(interval)
    return 0


def _jobs_session():
    from services.api.cli import _session

    return _session()


def cmd_jobs_list(args) -> int:
    from sqlalchemy import select

    from services.catalog.jobs.models import Job
    from services.catalog.jobs.service import queue_for

    with _jobs_session() as session:
        q = select(Job).order_by(Job.id.desc()).limit(args.limit)
        if args.status:
            q = q.where(Job.status == args.status)
        if args.kind:
            q = q.where(Job.kind == args.kind)
        if args.ensemble is not None:
            q = q.where(Job.ensemble_id == args.ensemble)
        if args.aero_database is not None:
            q = q.where(Job.aero_database_id == args.aero_database)
        rows = [
            {
                "id": j.id,
                "kind": j.kind,
                "queue": queue_for(j.kind),
                "status": j.status,
                "attempts": j.attempts,
                "owner": j.owner,
                "ensemble_id": j.ensemble_id,
                "aero_database_id": j.aero_database_id,
                "created_at": j.created_at.isoformat() if j.created_at else None,
                "submitted_at": j.submitted_at.isoformat() if j.submitted_at else None,
                "finished_at": j.finished_at.isoformat() if j.finished_at else None,
                "error": j.error,
            }
            for j in session.scalars(q)
        ]
    if args.json:
        print(json.dumps(rows))
        return 0
    print("id\tkind\tqueue\tstatus\tattempts\towner\terror")
    for r in rows:
        err = (r["error"] or "").replace("\n", " ")[:80]
        print(
            f"{r['id']}\t{r['kind']}\t{r['queue']}\t{r['status']}\t{r['attempts']}\t{r['owner'] or ''}\t{err}"
        )
    return 0


def _publish(settings, ids: list[int]) -> None:
    if not ids:
        return
    if settings.job_runner == "celery":
        from services.catalog.jobs.runner import CeleryPublisher

        CeleryPublisher(settings).submit(ids)
    # local runner: the serving process's reaper publishes queued jobs at its next sweep


def cmd_jobs_requeue(args) -> int:
    from services.catalog.jobs import service as jobs

    settings = _settings()
    with _jobs_session() as session:
        ids = jobs.requeue(session=session, job_ids=args.ids)
    _publish(settings, ids)
    skipped = sorted(set(args.ids) - set(ids))
    print(
        f"fragcat jobs: re-queued {ids}" + (f"; not failed (left alone): {skipped}" if skipped else ""),
        file=sys.stderr,
    )
    return 0


def cmd_jobs_cancel(args) -> int:
    from services.catalog.jobs import service as jobs
    from services.catalog.jobs.execute import mark_failed

    with _jobs_session() as session:
        ids = jobs.cancel(session=session, job_ids=args.ids, on_failed=mark_failed)
    skipped = sorted(set(args.ids) - set(ids))
    print(
        f"fragcat jobs: cancelled {ids}" + (f"; already finished (left alone): {skipped}" if skipped else ""),
        file=sys.stderr,
    )
    return 0


def add_ops_commands(sub) -> None:
    """Add ``worker``, ``beat`` and ``jobs`` to the ``fragcat`` parser's subcommands."""
    from services.catalog.jobs.models import JOB_KINDS, JOB_STATUSES
    from services.catalog.jobs.service import QUEUE_NAMES

    worker = sub.add_parser(
        "worker", help="run a Celery worker executing catalogue jobs (needs Redis + PostgreSQL)"
    )
    worker.add_argument(
        "--queues",
        default=",".join(QUEUE_NAMES),
        help=f"comma-separated queues to consume (default: all, {','.join(QUEUE_NAMES)}); aero = "
        "coefficient-table and flow-solver jobs (long), trajectories = ensemble batches (short)",
    )
    worker.add_argument(
        "--concurrency", type=int, default=None, help="worker processes (default: one per core)"
    )
    worker.add_argument(
        "--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"]
    )
    worker.set_defaults(func=cmd_worker)

    beat = sub.add_parser("beat", help="run the periodic job reaper for a Celery fleet")
    beat.add_argument(
        "--interval",
        type=float,
        default=None,
        help="seconds between sweeps (default FRAGCAT_REAPER_INTERVAL_S)",
    )
    beat.set_defaults(func=cmd_beat)

    jobs = sub.add_parser("jobs", help="inspect and operate on jobs")
    jsub = jobs.add_subparsers(dest="jobs_command", metavar="ACTION")
    ls = jsub.add_parser("list", help="newest jobs first, with state, attempts, owner and error")
    ls.add_argument("--status", choices=JOB_STATUSES)
    ls.add_argument("--kind", choices=JOB_KINDS)
    ls.add_argument("--ensemble", type=int, help="jobs of this ensemble id")
    ls.add_argument("--aero-database", type=int, help="jobs of this aero database id")
    ls.add_argument("--limit", type=int, default=50)
    ls.add_argument("--json", action="store_true", help="one JSON array")
    ls.set_defaults(func=cmd_jobs_list)
    rq = jsub.add_parser("requeue", help="put failed jobs back in the queue with fresh attempts")
    rq.add_argument("ids", type=int, nargs="+", metavar="ID")
    rq.set_defaults(func=cmd_jobs_requeue)
    cancel = jsub.add_parser("cancel", help="fail queued or running jobs now (their ensemble or table fails)")
    cancel.add_argument("ids", type=int, nargs="+", metavar="ID")
    cancel.set_defaults(func=cmd_jobs_cancel)
