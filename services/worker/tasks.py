"""The one task: execute a catalogue job by id (ids in, one ``execute_job`` call, ids out).

What happens to each message:

* the job is claimed with a lease and run (:func:`services.catalog.jobs.execute.execute_job`);
  follow-up jobs (a table's assemble step) are published on their own queues;
* a transient failure is recorded in the job row (queued with a backoff) and the job is
  published again with that countdown;
* a message for a job that is done, failed, or held by a LIVE lease (a redelivery while its
  owner works) is dropped: if that owner dies, its lease expires and the reaper publishes the
  job again, so nothing is lost and nothing runs twice at once;
* the database unreachable at the claim (or while recording the outcome): the task retries
  itself with exponential backoff (0.25 s doubling to 5 s), without limit, until the database
  is back (a job it had claimed is fenced by its attempt number and re-queued by the reaper when
  its lease expires).
"""

from __future__ import annotations

import logging

from sqlalchemy.exc import DBAPIError, InterfaceError, OperationalError

from services.catalog.jobs import service as jobs
from services.catalog.jobs.execute import execute_job
from services.catalog.jobs.runner import CeleryPublisher
from services.catalog.settings import get_settings
from services.worker.app import app

log = logging.getLogger("fragcat.worker")

_publisher: CeleryPublisher | None = None
#: longest wait between two tries of a task that found the database unreachable: one cheap
#: connection attempt per job every few seconds, so work resumes within seconds of the database
DB_RETRY_CAP_S = 5.0


def publisher() -> CeleryPublisher:
    global _publisher
    if _publisher is None:
        _publisher = CeleryPublisher(get_settings())
    return _publisher


def _database_down(exc: BaseException) -> bool:
    return isinstance(exc, OperationalError | InterfaceError) or (
        isinstance(exc, DBAPIError) and exc.connection_invalidated
    )


# max_retries=None here: Task.retry(max_retries=None) means "the task's default" (3), after which
# Celery re-raises and, with acks_late, acknowledges the message: a database outage longer than
# three tries dropped the job to the reaper's resend threshold (seen: a 60 s stall in the test)
@app.task(name=jobs.TASK_NAME, bind=True, acks_late=True, ignore_result=True, max_retries=None)
def execute(self, job_id: int) -> str:
    """Execute job ``job_id``; returns its outcome's status (for the worker's log only)."""
    try:
        outcome = execute_job(int(job_id))
    except Exception as exc:
        if _database_down(exc):
            countdown = min(DB_RETRY_CAP_S, 0.25 * 2.0 ** min(self.request.retries, 8))
            log.warning(
                "job %s: database unavailable (%s); retry in %.1f s", job_id, type(exc).__name__, countdown
            )
            raise self.retry(exc=exc, countdown=countdown) from None
        log.exception("job %s: unexpected error outside the job's handler; left to the reaper", job_id)
        return "error"
    if outcome.follow_ups:
        publisher().submit(outcome.follow_ups)
    if outcome.retry_in_s is not None:
        publisher().submit([int(job_id)], countdown=outcome.retry_in_s)
    return outcome.status
