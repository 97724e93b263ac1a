"""Execute one job by id, and sweep the job table: what every runner calls.

``execute_job(job_id)`` claims the job with a lease (recording this process as its owner),
heartbeats while its handler runs, and records the outcome: the handler's own result transaction
marks it done (fenced by the attempt number); an exception marks it ``queued`` again with an
exponential backoff when it is transient and attempts are left, else ``failed`` naming the error
(the dead letter). ``sweep(...)`` runs :func:`services.catalog.jobs.service.reap` and publishes
what it selected, after the commit.

The handler table is explicit: each domain's ``handlers.py`` holds its job bodies, imported here
(the domains never import this module, so there is no import circle).
"""

from __future__ import annotations

import errno
import logging
import threading
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

from sqlalchemy.exc import DBAPIError, InterfaceError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

from services.catalog.aero import handlers as aero_handlers
from services.catalog.blobs.store import BlobStore, make_backend
from services.catalog.db import configure_engines, session_factory
from services.catalog.ensembles import handlers as ensemble_handlers
from services.catalog.hazard import handlers as hazard_handlers
from services.catalog.jobs import service as jobs
from services.catalog.jobs.context import JobCancelled, JobContext, LeaseLost
from services.catalog.jobs.models import Job
from services.catalog.settings import Settings, get_settings

log = logging.getLogger("fragcat.jobs")


@dataclass(frozen=True)
class Handler:
    """A job body (``run(ctx) -> follow-up job ids``) and how a permanent failure propagates to
    its parent resource (``on_failed(session, job)``)."""

    run: Callable[[JobContext], list[int]]
    on_failed: Callable[[Session, Job], None]


HANDLERS: dict[str, Handler] = {
    "aero_chunk": Handler(aero_handlers.run_chunk, aero_handlers.on_failed),
    "aero_assemble": Handler(aero_handlers.run_assemble, aero_handlers.on_failed),
    "ensemble_batch": Handler(ensemble_handlers.run_batch, ensemble_handlers.on_failed),
    "cfd_mesh": Handler(aero_handlers.run_cfd_mesh, aero_handlers.on_failed),
    "cfd_orientation": Handler(aero_handlers.run_cfd_orientation, aero_handlers.on_failed),
    "hazard_prepare": Handler(hazard_handlers.run_prepare, hazard_handlers.on_failed),
    "hazard_batch": Handler(hazard_handlers.run_batch, hazard_handlers.on_failed),
    "hazard_assemble": Handler(hazard_handlers.run_assemble, hazard_handlers.on_failed),
}


def register(kind: str, handler: Handler) -> None:
    """Add a handler (a domain that is optional at install, such as the flow solver)."""
    jobs.queue_for(kind)
    HANDLERS[kind] = handler


#: OSError numbers worth a retry (the file system or network hiccupped); a missing file is not
TRANSIENT_ERRNOS = {
    errno.EAGAIN,
    errno.EINTR,
    errno.EIO,
    errno.EBUSY,
    errno.ENOSPC,
    errno.ETIMEDOUT,
    errno.ECONNRESET,
    errno.ECONNREFUSED,
    errno.ENETUNREACH,
    errno.EHOSTUNREACH,
    errno.ESTALE,
}


def is_transient(exc: BaseException) -> bool:
    """Errors worth a retry: the database unreachable or the connection lost, a lock or statement
    timeout, a network or I/O hiccup. Bad input, a missing blob (``FileNotFoundError``), a
    permission problem and every other error are permanent: retrying cannot help."""
    if isinstance(exc, OperationalError | InterfaceError):
        return True
    if isinstance(exc, DBAPIError) and exc.connection_invalidated:
        return True
    if isinstance(exc, ConnectionError | TimeoutError):
        return True
    return isinstance(exc, OSError) and exc.errno in TRANSIENT_ERRNOS


def mark_failed(session: Session, job: Job) -> None:
    """Propagate ``job``'s permanent failure to its aero database or ensemble."""
    handler = HANDLERS.get(job.kind)
    if handler is not None:
        handler.on_failed(session, job)


@dataclass
class Outcome:
    """What the runner does next: submit ``follow_ups``; re-submit the job after ``retry_in_s``."""

    follow_ups: list[int] = field(default_factory=list)
    retry_in_s: float | None = None
    status: str = "skipped"  # done | retry | failed | lease_lost | cancelled | skipped (not claimable)


def _sessions(settings: Settings) -> sessionmaker[Session]:
    configure_engines(settings)
    return session_factory(settings.database_url_value)


def execute_job(job_id: int, settings: Settings | None = None) -> Outcome:
    """Claim and run job ``job_id``.

    Returns ``Outcome(status="skipped")`` without doing anything when the job is not claimable
    (done, failed, out of attempts, or held by a live lease elsewhere: a message redelivered
    while the owner is alive is dropped here, and if that owner dies, its lease expires and the
    reaper publishes the job again). Database errors at the claim propagate (the caller backs
    off and retries the message).
    """
    settings = settings or get_settings()
    sessions = _sessions(settings)
    with sessions.begin() as session:
        attempt = jobs.claim(
            session=session,
            job_id=job_id,
            lease_s=settings.job_lease_s,
            max_attempts=settings.job_max_attempts,
        )
        if attempt is None:
            return Outcome()
        job = session.get_one(Job, job_id)
        ctx = JobContext(
            job_id=job_id,
            kind=job.kind,
            payload=dict(job.payload or {}),
            attempt=attempt,
            aero_database_id=job.aero_database_id,
            ensemble_id=job.ensemble_id,
            hazard_study_id=job.hazard_study_id,
            sessions=sessions,
            blobs=BlobStore(make_backend(settings.blob_location, settings.s3_endpoint_url)),
            settings=settings,
        )
    stop = threading.Event()
    beat = threading.Thread(
        target=_heartbeat_loop, args=(ctx, stop), daemon=True, name=f"fragcat-heartbeat-{job_id}"
    )
    beat.start()
    try:
        handler = HANDLERS.get(ctx.kind)
        if handler is None:
            raise LookupError(f"no handler for job kind {ctx.kind!r} in this process")
        return Outcome(follow_ups=list(handler.run(ctx)), status="done")
    except LeaseLost as exc:
        log.warning("%s", exc)
        return Outcome(status="lease_lost")
    except JobCancelled as exc:  # its parent was deleted: nothing to record, nothing to retry
        log.info("%s", exc)
        return Outcome(status="cancelled")
    except Exception as exc:  # recorded in the job row; never lost silently
        return _record_failure(ctx, exc, settings)
    finally:
        stop.set()
        beat.join(timeout=5)


def _record_failure(ctx: JobContext, exc: Exception, settings: Settings) -> Outcome:
    retry = is_transient(exc)
    message = f"{type(exc).__name__}: {exc}"
    delay = jobs.backoff_s(ctx.attempt, base_s=settings.job_retry_base_s, cap_s=settings.job_retry_cap_s)
    with ctx.sessions.begin() as session:
        status = jobs.fail(
            session=session,
            job_id=ctx.job_id,
            attempt=ctx.attempt,
            error=message,
            retry=retry,
            max_attempts=settings.job_max_attempts,
            retry_delay_s=delay,
        )
        if status == "failed":
            mark_failed(session, session.get_one(Job, ctx.job_id))
    if status == "queued":
        log.warning(
            "job %s (%s) attempt %s failed, retry in %.1f s: %s",
            ctx.job_id,
            ctx.kind,
            ctx.attempt,
            delay,
            message,
        )
        return Outcome(retry_in_s=delay, status="retry")
    log.error("job %s (%s) attempt %s failed for good: %s", ctx.job_id, ctx.kind, ctx.attempt, message)
    log.debug("%s", traceback.format_exc())
    return Outcome(status="failed" if status == "failed" else "lease_lost")


def _heartbeat_loop(ctx: JobContext, stop: threading.Event) -> None:
    interval = max(ctx.settings.job_lease_s / 3.0, 0.05)
    while not stop.wait(interval):
        try:
            with ctx.sessions.begin() as session:
                if not jobs.heartbeat(
                    session=session, job_id=ctx.job_id, attempt=ctx.attempt, lease_s=ctx.settings.job_lease_s
                ):
                    return
        except Exception as exc:  # the database may be back by the next beat
            log.warning("heartbeat of job %s failed: %s", ctx.job_id, exc)


def sweep(
    *,
    sessions: sessionmaker[Session],
    publish: Callable[[list[int]], None],
    settings: Settings,
    take_over_host: str | None = None,
    everything: bool = False,
    advisory_lock: int | None = None,
) -> jobs.ReapReport | None:
    """One reaper sweep: :func:`jobs.reap` in a transaction, then ``publish`` what it selected.

    ``advisory_lock``: on PostgreSQL, sweep only if this transaction-level advisory lock is free
    (several API processes or ``fragcat beat`` instances: exactly one sweeps at a time); returns
    None when another instance holds it. A publish that raises (the broker is down) resets the
    jobs' ``submitted_at``, so the next sweep sends them again.
    """
    from sqlalchemy import text

    with sessions.begin() as session:
        if advisory_lock is not None and session.get_bind().dialect.name == "postgresql":
            if not session.scalar(text("SELECT pg_try_advisory_xact_lock(:k)"), {"k": advisory_lock}):
                return None
        report = jobs.reap(
            session=session,
            max_attempts=settings.job_max_attempts,
            resend_after_s=settings.job_resend_after_s,
            on_failed=mark_failed,
            take_over_host=take_over_host,
            everything=everything,
        )
    # summaries cleared by migration 0005 (stored before the one summary builder) come back here
    from services.catalog.ensembles.summaries import refresh_missing_summaries

    try:
        refresh_missing_summaries(sessions=sessions)
    except Exception as exc:  # a summary must not stop the reaper; the next sweep tries again
        log.warning("could not refresh missing summaries: %s", exc)
    if report.published:
        try:
            publish(report.published)
        except Exception as exc:
            log.warning("could not publish %d job(s): %s; the next sweep retries", len(report.published), exc)
            with sessions.begin() as session:
                jobs.mark_submitted(session=session, job_ids=report.published, sent=False)
    return report
