"""Job rows: enqueue (idempotent), claim with a lease, heartbeat, finish, fail with backoff, reap.

The lease claim is one conditional UPDATE, so two workers can never both own a job::

    UPDATE jobs SET status='running', attempts=attempts+1, lease_until=now()+ttl, owner=:owner
    WHERE id=:id AND attempts < :max AND (status='queued' OR (status='running' AND lease_until < now()))
    RETURNING attempts

The returned attempt number is a fencing token: heartbeats and the final write only succeed for
the current owner (``attempts = :attempt``), so a worker whose lease expired and whose job was
re-claimed cannot overwrite the new owner's result. ``owner`` is ``host:pid:start`` of the
claiming process, so a process on the same host can tell at once that an owner is gone (an
embedded server restarting after ``kill -9``) instead of waiting for the lease.

Timestamps come from the database clock on PostgreSQL and from this process's UTC clock on
SQLite (single machine).

Publishing (the runner sending a job id to its pool or broker) is recorded in ``submitted_at``;
:func:`reap` re-publishes a queued job only when it was never sent, its send failed, or its send
is older than ``resend_after_s`` -- never the whole backlog at every sweep.
"""

from __future__ import annotations

import logging
import os
import random
import socket
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from typing import Any, cast

from sqlalchemy import CursorResult, Result, func, or_, select, text, update
from sqlalchemy.orm import Session

from services.catalog.db import insert_or_skip, utcnow
from services.catalog.jobs.models import JOB_KINDS, Job

log = logging.getLogger("fragcat.jobs")

#: job kind -> queue. Long aero/CFD work and short trajectory batches never share a queue.
QUEUES: dict[str, str] = {
    "aero_chunk": "aero",
    "aero_assemble": "aero",
    "cfd_mesh": "aero",
    "cfd_orientation": "aero",
    "ensemble_batch": "trajectories",
    # a hazard study's tables are built on the aero queue, its flights and their assembly on the
    # trajectories queue (a study's fan-in job is short beside its batches)
    "hazard_prepare": "aero",
    "hazard_batch": "trajectories",
    "hazard_assemble": "trajectories",
}
QUEUE_NAMES = ("aero", "trajectories")
assert set(QUEUES) == set(JOB_KINDS)

#: the Celery task that executes a job by id (sent by name: the catalogue never imports the worker)
TASK_NAME = "fragcat.execute_job"

_CLAIM_PG = text(
    "UPDATE jobs SET status = 'running', attempts = attempts + 1, "
    "lease_until = now() + make_interval(secs => :ttl), heartbeat_at = now(), claimed_at = now(), "
    "owner = :owner, started_at = COALESCE(started_at, now()) "
    "WHERE id = :id AND attempts < :max_attempts AND (status = 'queued' OR "
    "(status = 'running' AND lease_until < now())) RETURNING attempts"
)


def queue_for(kind: str) -> str:
    """The queue of a job kind (``aero`` or ``trajectories``)."""
    try:
        return QUEUES[kind]
    except KeyError:
        raise ValueError(f"unknown job kind {kind!r}; known: {', '.join(QUEUES)}") from None


# ------------------------------------------------------------------------------ owners


def _proc_start_ticks(pid: int) -> str | None:
    """Start time of process ``pid`` in clock ticks since boot (``/proc/PID/stat`` field 22);
    None when there is no such process, or it has exited and only its exit status waits to be
    collected (a zombie: a killed server's pool children stay zombies until init reaps them,
    seen for several seconds here, and their jobs waited a whole reaper interval and the
    queue behind them: 15-18 s to resume instead of ~2, bench/bench_restart.py)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read().decode(errors="replace")
    except OSError:
        return None
    # the command name (field 2) is in parentheses and may contain spaces
    fields = stat.rsplit(")", 1)[1].split()
    if fields[0] in ("Z", "X", "x"):  # field 3, the state: zombie or dead
        return None
    return fields[19]


_owner_cache: tuple[int, str] | None = None


def process_owner() -> str:
    """``host:pid:start`` of this process (recomputed after a fork)."""
    global _owner_cache
    pid = os.getpid()
    if _owner_cache is None or _owner_cache[0] != pid:
        _owner_cache = (pid, f"{socket.gethostname()}:{pid}:{_proc_start_ticks(pid) or 0}")
    return _owner_cache[1]


def owner_alive(owner: str | None, host: str | None = None) -> bool | None:
    """Whether the process named by ``owner`` is still running: True/False on this host,
    None (unknown) for another host or an unparsable owner."""
    if not owner:
        return None
    try:
        owner_host, pid_s, start = owner.rsplit(":", 2)
        pid = int(pid_s)
    except ValueError:
        return None
    if owner_host != (host or socket.gethostname()):
        return None
    current = _proc_start_ticks(pid)
    return current is not None and current == start


# ------------------------------------------------------------------------------ rows


def _now(session: Session):
    """The database clock on PostgreSQL, this process's UTC clock on SQLite."""
    return func.now() if session.get_bind().dialect.name == "postgresql" else utcnow()


def _db_now(session: Session) -> datetime:
    """The database clock's value (PostgreSQL) or this process's UTC clock (SQLite)."""
    if session.get_bind().dialect.name == "postgresql":
        return session.execute(select(func.now())).scalar_one()
    return utcnow()


def enqueue(
    *,
    session: Session,
    kind: str,
    input_hash: str,
    payload: dict,
    aero_database_id: int | None = None,
    ensemble_id: int | None = None,
    hazard_study_id: int | None = None,
) -> tuple[int, bool]:
    """Insert a job unless one with ``input_hash`` exists; returns ``(job_id, created)``.

    Part of the caller's transaction: submit the id to the runner only after the commit. The
    row is born with ``submitted_at`` set (the creator publishes it after the commit; a publish
    that fails resets it, so the reaper sends it at its next sweep): otherwise a sweep between
    the commit and the creator's publish would send it a second time. A creator that dies in
    that window leaves the job to the reaper's ``resend_after_s`` (or, embedded, to the next
    start, which publishes every queued job).
    """
    queue_for(kind)
    stmt = (
        insert_or_skip(session, Job, index_elements=["input_hash"])
        .values(
            kind=kind,
            input_hash=input_hash,
            payload=payload,
            status="queued",
            attempts=0,
            aero_database_id=aero_database_id,
            ensemble_id=ensemble_id,
            hazard_study_id=hazard_study_id,
            submitted_at=_now(session),
        )
        .returning(Job.id)
    )
    job_id = session.scalar(stmt)
    if job_id is not None:
        return job_id, True
    return session.execute(select(Job.id).where(Job.input_hash == input_hash)).scalar_one(), False


def enqueue_many(
    *,
    session: Session,
    kind: str,
    jobs: list[tuple[str, dict]],
    aero_database_id: int | None = None,
    ensemble_id: int | None = None,
    hazard_study_id: int | None = None,
) -> list[int]:
    """:func:`enqueue` of many jobs ``(input_hash, payload)`` in one executemany statement (an
    ensemble's planned batches: ~150 jobs in one round trip instead of two each); returns the ids
    of the jobs created (those whose hash existed are skipped)."""
    queue_for(kind)
    if not jobs:
        return []
    now = _db_now(session)
    rows = [
        {
            "kind": kind,
            "input_hash": h,
            "payload": payload,
            "status": "queued",
            "attempts": 0,
            "aero_database_id": aero_database_id,
            "ensemble_id": ensemble_id,
            "hazard_study_id": hazard_study_id,
            "submitted_at": now,
        }
        for h, payload in jobs
    ]
    stmt = insert_or_skip(session, Job, index_elements=["input_hash"]).returning(Job.id)
    return [int(r[0]) for r in session.execute(stmt, rows).all()]


def claim(
    *, session: Session, job_id: int, lease_s: float, max_attempts: int, owner: str | None = None
) -> int | None:
    """Claim ``job_id`` for ``lease_s`` seconds; the attempt number, or None if not claimable
    (done, failed, out of attempts, or held by a live lease)."""
    owner = owner or process_owner()
    if session.get_bind().dialect.name == "postgresql":
        return session.scalar(
            _CLAIM_PG,
            {"id": job_id, "ttl": float(lease_s), "max_attempts": max_attempts, "owner": owner},
        )
    now = utcnow()
    stmt = (
        update(Job)
        .where(
            Job.id == job_id,
            Job.attempts < max_attempts,
            or_(Job.status == "queued", (Job.status == "running") & (Job.lease_until < now)),
        )
        .values(
            status="running",
            attempts=Job.attempts + 1,
            lease_until=now + timedelta(seconds=lease_s),
            heartbeat_at=now,
            claimed_at=now,
            owner=owner,
        )
        .returning(Job.attempts)
    )
    attempt = session.scalar(stmt)
    if attempt is not None:
        session.execute(update(Job).where(Job.id == job_id, Job.started_at.is_(None)).values(started_at=now))
    return attempt


def _changed(result: Result[Any]) -> int:
    """Rows an UPDATE changed (``Session.execute`` is typed as returning a plain ``Result``)."""
    return cast("CursorResult[Any]", result).rowcount


def heartbeat(*, session: Session, job_id: int, attempt: int, lease_s: float) -> bool:
    """Extend the lease of a job this owner still holds; False if it lost the job."""
    now = _now(session)
    result = session.execute(
        update(Job)
        .where(Job.id == job_id, Job.attempts == attempt, Job.status == "running")
        .values(lease_until=now + timedelta(seconds=lease_s), heartbeat_at=now)
    )
    return _changed(result) == 1


def ownership(*, session: Session, job_id: int) -> tuple[str, int] | None:
    """``(status, attempts)`` of a job, or None when its row is gone (deleted with its parent)."""
    row = session.execute(select(Job.status, Job.attempts).where(Job.id == job_id)).first()
    return None if row is None else (str(row[0]), int(row[1]))


def finish(*, session: Session, job_id: int, attempt: int, result_sha256: str | None = None) -> bool:
    """Mark the job done if this owner still holds it (same transaction as its results)."""
    result = session.execute(
        update(Job)
        .where(Job.id == job_id, Job.attempts == attempt, Job.status == "running")
        .values(
            status="done",
            lease_until=None,
            finished_at=_now(session),
            error=None,
            result_sha256=result_sha256,
        )
    )
    return _changed(result) == 1


def backoff_s(attempt: int, *, base_s: float, cap_s: float, rng: random.Random | None = None) -> float:
    """Delay before retry number ``attempt`` (1, 2, ...): ``base * 2**(attempt-1)``, capped, with
    jitter uniform in [0.5, 1.5) so that workers failing together do not retry together."""
    jitter = (rng or random).random()
    return min(cap_s, base_s * 2.0 ** max(attempt - 1, 0)) * (0.5 + jitter)


def fail(
    *,
    session: Session,
    job_id: int,
    attempt: int,
    error: str,
    retry: bool,
    max_attempts: int,
    retry_delay_s: float = 0.0,
) -> str | None:
    """Record an error: back to ``queued`` (not published before ``retry_delay_s``) for a
    transient error with attempts left, else ``failed`` (the dead letter, naming the error).

    Returns the new status, or None if this owner no longer holds the job.
    """
    job = session.get(Job, job_id)
    if job is None or job.status != "running" or job.attempts != attempt:
        return None
    status = "queued" if retry and job.attempts < max_attempts else "failed"
    job.status = status
    job.error = error[:4000]
    job.lease_until = None
    job.owner = None
    if status == "queued":
        job.not_before = _db_now(session) + timedelta(seconds=retry_delay_s)
        job.submitted_at = None
    else:
        job.finished_at = _db_now(session)
    return status


def mark_submitted(*, session: Session, job_ids: Iterable[int], sent: bool = True) -> None:
    """Record that ``job_ids`` were published now (``sent=False``: their publish failed)."""
    ids = list(job_ids)
    if ids:
        session.execute(
            update(Job)
            .where(Job.id.in_(ids), Job.status.in_(("queued", "running")))
            .values(submitted_at=_now(session) if sent else None)
        )


def release(*, session: Session, owners: Iterable[str], reason: str) -> list[int]:
    """Put the running jobs held by ``owners`` back in the queue at once (a graceful stop, or
    owners known to be dead); returns their ids. Their attempt is fenced out: a late finish
    by the old owner fails."""
    owners = [o for o in owners if o]
    if not owners:
        return []
    rows = list(
        session.execute(
            select(Job.id, Job.kind, Job.owner).where(Job.status == "running", Job.owner.in_(owners))
        )
    )
    if rows:
        session.execute(
            update(Job)
            .where(Job.id.in_([r.id for r in rows]), Job.status == "running")
            .values(status="queued", lease_until=None, owner=None, submitted_at=None, not_before=None)
        )
    for r in rows:
        log.warning("re-queue job %s (%s): %s (owner %s)", r.id, r.kind, reason, r.owner)
    return [r.id for r in rows]


def take_over_dead(*, session: Session, host: str | None = None) -> list[int]:
    """Re-queue at once the running jobs whose owner process on this host is provably gone."""
    host = host or socket.gethostname()
    owners = session.scalars(
        select(Job.owner).where(Job.status == "running", Job.owner.like(f"{host}:%")).distinct()
    )
    dead = [o for o in owners if o is not None and owner_alive(o, host) is False]
    return release(session=session, owners=dead, reason="its owner process is gone")


def claimable_ids(*, session: Session, max_attempts: int) -> list[int]:
    """Jobs that could be claimed now: queued, or running with an expired lease."""
    now = _now(session)
    return list(
        session.scalars(
            select(Job.id)
            .where(
                Job.attempts < max_attempts,
                or_(Job.status == "queued", (Job.status == "running") & (Job.lease_until < now)),
            )
            .order_by(Job.id)
        )
    )


def exhausted(*, session: Session, max_attempts: int) -> list[Job]:
    """Running jobs whose lease expired on their last allowed attempt (their worker was lost)."""
    now = _now(session)
    return list(
        session.scalars(
            select(Job).where(Job.status == "running", Job.lease_until < now, Job.attempts >= max_attempts)
        )
    )


@dataclass
class ReapReport:
    """What one sweep did (job ids)."""

    failed: list[int] = field(default_factory=list)
    requeued: list[int] = field(default_factory=list)
    published: list[int] = field(default_factory=list)


def reap(
    *,
    session: Session,
    max_attempts: int,
    resend_after_s: float,
    on_failed: Callable[[Session, Job], None] | None = None,
    limit: int = 2000,
    take_over_host: str | None = None,
    everything: bool = False,
) -> ReapReport:
    """One sweep of the job table, in the caller's transaction; any runner (or ``fragcat beat``)
    calls it periodically through :func:`services.catalog.jobs.execute.sweep`, which commits and
    then publishes ``report.published``.

    1. Jobs whose lease expired on their last attempt are failed (``on_failed`` propagates it).
    2. Running jobs whose lease expired, or whose owner on ``take_over_host`` is provably gone,
       go back to ``queued`` (each logged).
    3. Queued jobs past their backoff that were never sent, whose send failed, or whose send is
       older than ``resend_after_s`` (``everything=True``: every queued job, for a runner that
       just started and holds nothing) are marked sent; the caller publishes them after its
       commit (and resets ``submitted_at`` with :func:`mark_submitted` if the publish fails).
       A new job is born "sent" (:func:`enqueue`): its creator publishes it right after the
       commit, and only a failed publish hands it to the reaper at once.

    Returns what it did. ``limit`` bounds the jobs published per sweep.
    """
    report = ReapReport()
    now = _db_now(session)
    for job in exhausted(session=session, max_attempts=max_attempts):
        job.status = "failed"
        job.error = ((job.error or "") + f" lease expired on attempt {job.attempts} (worker lost)").strip()
        job.finished_at = now
        job.lease_until = None
        log.error("job %s (%s) failed: lease expired on its last attempt %s", job.id, job.kind, job.attempts)
        if on_failed is not None:
            on_failed(session, job)
        report.failed.append(job.id)
    expired = list(
        session.execute(
            select(Job.id, Job.kind, Job.owner, Job.lease_until).where(
                Job.status == "running", Job.lease_until < now, Job.attempts < max_attempts
            )
        )
    )
    for r in expired:
        log.warning(
            "re-queue job %s (%s): lease expired at %s (owner %s)", r.id, r.kind, r.lease_until, r.owner
        )
    if expired:
        session.execute(
            update(Job)
            .where(Job.id.in_([r.id for r in expired]), Job.status == "running", Job.lease_until < now)
            .values(status="queued", lease_until=None, owner=None, submitted_at=None)
        )
    report.requeued = [r.id for r in expired]
    if take_over_host is not None:
        report.requeued += take_over_dead(session=session, host=take_over_host)
    cond = [Job.status == "queued", or_(Job.not_before.is_(None), Job.not_before <= now)]
    if not everything:
        cond.append(
            or_(Job.submitted_at.is_(None), Job.submitted_at < now - timedelta(seconds=resend_after_s))
        )
    ids = list(session.scalars(select(Job.id).where(*cond).order_by(Job.id).limit(limit)))
    if ids:
        session.execute(update(Job).where(Job.id.in_(ids)).values(submitted_at=now))
    report.published = ids
    return report


def counts(*, session: Session) -> list[tuple[str, str, int]]:
    """``(kind, status, count)`` over all jobs."""
    return [
        (k, s, int(n))
        for k, s, n in session.execute(
            select(Job.kind, Job.status, func.count()).group_by(Job.kind, Job.status)
        )
    ]


def requeue(*, session: Session, job_ids: Iterable[int]) -> list[int]:
    """Operator action: put failed jobs back in the queue with fresh attempts; returns their ids.

    The attempt counter restarts, so only requeue a job whose workers are gone (a failed job has
    no lease; the reaper failed it after its last lease expired, or its handler failed it).
    """
    ids = list(session.scalars(select(Job.id).where(Job.id.in_(list(job_ids)), Job.status == "failed")))
    if ids:
        session.execute(
            update(Job)
            .where(Job.id.in_(ids))
            .values(
                status="queued", attempts=0, not_before=None, submitted_at=None, finished_at=None, owner=None
            )
        )
    return ids


def cancel(*, session: Session, job_ids: Iterable[int], on_failed=None) -> list[int]:
    """Operator action: fail queued or running jobs now (a running one is fenced out: its result is
    refused); ``on_failed`` propagates the failure to the parent resource. Returns their ids."""
    rows = list(
        session.scalars(select(Job).where(Job.id.in_(list(job_ids)), Job.status.in_(("queued", "running"))))
    )
    now = _db_now(session)
    for job in rows:
        job.status = "failed"
        job.error = "cancelled by an operator"
        job.lease_until = None
        job.finished_at = now
        session.flush()
        if on_failed is not None:
            on_failed(session, job)
    return [j.id for j in rows]
