"""The job-runner interface and its two implementations.

A runner only moves job ids: ``submit(job_ids)`` after the transaction that created the jobs has
committed; the job rows say what to do and record the outcome. Both runners call
:func:`services.catalog.jobs.execute.execute_job` to execute and
:func:`services.catalog.jobs.execute.sweep` periodically to fail exhausted jobs, re-queue
expired leases and publish queued jobs that were never sent (or whose send is old).

* :class:`LocalJobRunner` (the embedded default, ``make demo`` and a laptop ``fragcat serve``):
  a process pool (or thread pool) inside the API process. It owns its pool, so on start it takes
  over at once the jobs whose owner process on this host is gone (a restart after ``kill -9``)
  and publishes every queued job; a graceful stop releases its leases.
* :class:`CeleryJobRunner` (``FRAGCAT_JOB_RUNNER=celery``, production): the API only enqueues;
  messages go to Redis by task name (this package never imports ``services.worker``), one queue
  per job kind's queue (:data:`services.catalog.jobs.service.QUEUES`), and ``fragcat worker``
  processes on any number of machines execute them.
"""

from __future__ import annotations

import functools
import logging
import multiprocessing
import os
import socket
import threading
import time
from collections.abc import Iterable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Protocol

from sqlalchemy import select

from services.catalog.db import configure_engines, session_factory
from services.catalog.jobs import service as jobs
from services.catalog.jobs.models import Job
from services.catalog.settings import Settings

log = logging.getLogger("fragcat.jobs")

#: seconds between a pool process's checks that the API process that started it is still alive
PARENT_CHECK_S = 0.5
#: advisory-lock key of the reaper sweep (PostgreSQL): one sweeper at a time across processes
REAPER_LOCK_KEY = 0x46524147  # "FRAG"


class JobRunner(Protocol):
    """Where job ids go to be executed."""

    name: str

    def start(self) -> None: ...

    def submit(self, job_ids: int | Iterable[int]) -> None:
        """Publish jobs (already committed) for execution and record the send."""

    def health(self) -> dict:
        """``{"runner": name, "ok": bool, "reasons": [...], ...}``"""

    def queue_depths(self) -> dict[str, int | None]:
        """Messages waiting per queue (None where the runner cannot tell)."""

    def shutdown(self, wait: bool = False) -> None: ...


def _ids(job_ids: int | Iterable[int]) -> list[int]:
    return [int(job_ids)] if isinstance(job_ids, int) else [int(i) for i in job_ids]


# ------------------------------------------------------------------------------ local runner

_child_settings: Settings | None = None


def _watch_parent(parent_pid: int) -> None:
    while True:
        time.sleep(PARENT_CHECK_S)
        if os.getppid() != parent_pid:  # re-parented: the API process is gone
            os._exit(0)


def _worker_init(parent_pid: int, settings: Settings) -> None:
    """Initializer of each pool process: its settings (once, not with every job), no inherited
    engines, and exit when the parent dies.

    A ProcessPoolExecutor's workers otherwise outlive an API process that was killed (SIGKILL,
    or SIGTERM, which uvicorn re-raises after its shutdown so no atexit handler runs). The job
    such a worker was running is taken over at once by the restarted server (its owner, this
    process, is gone) or after its lease by anyone else.
    """
    global _child_settings
    from services.catalog.db import dispose_engines

    _child_settings = settings
    dispose_engines()
    configure_engines(_child_settings)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="fragcat-parent").start()


def _run_in_child(job_id: int):
    from services.catalog.jobs.execute import execute_job

    return execute_job(job_id, _child_settings)


def _pool_processes(executor: Executor) -> list:
    for _ in range(3):  # the pool's manager thread may be editing the dict right now
        try:
            return list((getattr(executor, "_processes", None) or {}).values())
        except RuntimeError:
            continue
    return []


class LocalJobRunner:
    """Runs jobs in a pool inside this process (the embedded default and the tests).

    The pool's processes are never retired one by one (CPython 3.11 does not replace a process
    that exits after ``max_tasks_per_child``, gh-115634: the pool stalled for good after ~400
    jobs); instead the whole pool is replaced after ``job_recycle_after`` jobs, and a broken
    pool (a process killed) is replaced at once.
    """

    name = "local"

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self._lock = threading.Lock()
        self._in_flight: set[int] = set()
        self._executor: Executor | None = None
        self._jobs_on_executor = 0
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._reaper: threading.Thread | None = None
        self._retired: list[Executor] = []
        self._timers: list[threading.Timer] = []
        self._last_sweep_error: str | None = None
        self._resend_all = False
        self.sessions = session_factory(settings.database_url_value)

    # ---------------------------------------------------------------- lifecycle
    def _new_executor(self) -> Executor:
        n = self.settings.job_workers
        self._jobs_on_executor = 0
        if self.settings.job_executor == "thread":
            return ThreadPoolExecutor(max_workers=n, thread_name_prefix="fragcat-job")
        # spawn: children start clean (no inherited threads, locks or database connections)
        return ProcessPoolExecutor(
            max_workers=n,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
            initargs=(os.getpid(), self.settings),
        )

    def start(self) -> None:
        configure_engines(self.settings)
        with self._lock:
            if self._executor is None:
                self._executor = self._new_executor()
        if self._reaper is None:
            self._stop.clear()
            self._reaper = threading.Thread(target=self._reap_loop, daemon=True, name="fragcat-reaper")
            self._reaper.start()

    def shutdown(self, wait: bool = False) -> None:
        """Stop the reaper and the pool. ``wait=False`` terminates running pool processes and puts
        their jobs back in the queue at once (a graceful stop releases its leases, so a restart
        resumes them immediately); ``wait=True`` lets running jobs finish."""
        self._stop.set()
        self._wake.set()
        for timer in self._timers:
            timer.cancel()
        with self._lock:
            executor, self._executor = self._executor, None
            if executor is not None:
                self._retired.append(executor)
            retired = list(self._retired)
            self._retired.clear()
        processes = []
        for ex in retired:
            if not wait and isinstance(ex, ProcessPoolExecutor):
                processes += _pool_processes(ex)
            ex.shutdown(wait=wait, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)
        if self._reaper is not None:
            self._reaper.join(timeout=10)
            self._reaper = None
        if not wait:
            self._release_leases()

    def _release_leases(self) -> None:
        """Put this server's running jobs back in the queue (their processes were just ended)."""
        try:
            with self.sessions.begin() as session:
                ids = jobs.take_over_dead(session=session)
                if self.settings.job_executor == "thread":  # threads cannot be ended: fence them out
                    ids += jobs.release(
                        session=session, owners=[jobs.process_owner()], reason="the server is stopping"
                    )
            if ids:
                log.info("released %d job(s) on shutdown: %s", len(ids), ids)
        except Exception as exc:  # the database is gone: the leases expire instead
            log.warning("could not release leases on shutdown: %s", exc)

    # ---------------------------------------------------------------- submission
    def submit(self, job_ids: int | Iterable[int]) -> None:
        ids = _ids(job_ids)
        if not ids:
            return
        try:
            with self.sessions.begin() as session:
                jobs.mark_submitted(session=session, job_ids=ids)
        except Exception as exc:  # not recorded as sent: the reaper sends them anyway
            log.warning("could not record the submission of jobs %s: %s", ids, exc)
        self.publish(ids)

    def publish(self, job_ids: list[int]) -> None:
        for job_id in job_ids:
            self._publish_one(job_id)

    def _publish_one(self, job_id: int) -> None:
        with self._lock:
            if job_id in self._in_flight or self._executor is None:
                return
            if self._jobs_on_executor >= self.settings.job_recycle_after:
                self._retire_executor(f"recycled after {self._jobs_on_executor} jobs")
            self._in_flight.add(job_id)
            try:
                if isinstance(self._executor, ProcessPoolExecutor):
                    future = self._executor.submit(_run_in_child, job_id)
                else:
                    future = self._executor.submit(self._run_in_thread, job_id)
                self._jobs_on_executor += 1
            except (RuntimeError, BrokenProcessPool) as exc:  # shut down or broken: the reaper retries
                self._in_flight.discard(job_id)
                log.warning("could not submit job %s: %s", job_id, exc)
                if isinstance(exc, BrokenProcessPool):
                    self._retire_executor("broken")
                return
        future.add_done_callback(functools.partial(self._done, job_id))

    def _run_in_thread(self, job_id: int):
        from services.catalog.jobs.execute import execute_job

        return execute_job(job_id, self.settings)

    def _retire_executor(self, why: str) -> None:
        """Replace the pool (lock held). The old one finishes what it has, then its processes exit."""
        old = self._executor
        self._executor = self._new_executor()
        if old is not None:
            log.info("job pool replaced (%s)", why)
            old.shutdown(wait=False, cancel_futures=why == "broken")
        if why == "broken":  # its queued jobs were cancelled: the next sweep sends every queued job
            self._resend_all = True
            self._wake.set()
            self._retired = [ex for ex in self._retired if _pool_processes(ex)] + ([old] if old else [])

    def _done(self, job_id: int, future: Future) -> None:
        with self._lock:
            self._in_flight.discard(job_id)
        if future.cancelled() or self._stop.is_set():
            return
        exc = future.exception()
        if exc is not None:
            # The job row still says running, owned by a process that is gone: the next sweep
            # (woken now) takes it over at once.
            log.error("job %s crashed its worker: %r", job_id, exc)
            if isinstance(exc, BrokenProcessPool):
                with self._lock:
                    if self._executor is not None and not self._stop.is_set():
                        self._retire_executor("broken")
            self._wake.set()
            return
        outcome = future.result()
        if outcome.follow_ups:
            self.submit(outcome.follow_ups)
        if outcome.retry_in_s is not None:
            timer = threading.Timer(outcome.retry_in_s, self._retry, args=(job_id,))
            timer.daemon = True
            self._timers = [t for t in self._timers if t.is_alive()] + [timer]
            timer.start()

    def _retry(self, job_id: int) -> None:
        if not self._stop.is_set():
            self.submit([job_id])

    # ---------------------------------------------------------------- reaper
    def reap(self, everything: bool = False):
        """One sweep (see :func:`services.catalog.jobs.execute.sweep`); returns its report."""
        from services.catalog.jobs.execute import sweep

        return sweep(
            sessions=self.sessions,
            publish=self.publish,
            settings=self.settings,
            take_over_host=socket.gethostname(),
            everything=everything,
        )

    def _reap_loop(self) -> None:
        first = True  # at start this runner holds nothing in memory: publish every queued job
        while not self._stop.is_set():
            try:
                # also after a broken pool cancelled what it held (in-flight jobs are skipped)
                everything, self._resend_all = first or self._resend_all, False
                self.reap(everything=everything)
                first = False
                self._last_sweep_error = None
            except Exception as exc:  # database down: try again next round
                self._resend_all = self._resend_all or everything
                self._last_sweep_error = f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
                log.warning("job reaper: %s", self._last_sweep_error)
            self._wake.wait(self.settings.reaper_interval_s)
            self._wake.clear()

    def queue_depths(self) -> dict[str, int | None]:
        with self._lock:
            n = len(self._in_flight)
        return {"local": n}

    def health(self) -> dict:
        with self._lock:
            executor = self._executor
            in_flight = len(self._in_flight)
        reasons = []
        live = None
        if executor is None:
            reasons.append("the job pool is not running")
        elif isinstance(executor, ProcessPoolExecutor):
            processes = _pool_processes(executor)
            live = sum(p.is_alive() for p in processes)
            if in_flight and not live and not self._recent_start(executor):
                reasons.append(f"{in_flight} job(s) in flight but no live pool process")
        if self._reaper is None or not self._reaper.is_alive():
            reasons.append("the job reaper thread is not running")
        return {
            "runner": "local",
            "ok": not reasons,
            "reasons": reasons,
            "executor": self.settings.job_executor,
            "workers": self.settings.job_workers,
            "live_processes": live,
            "in_flight": in_flight,
            "last_sweep_error": self._last_sweep_error,
        }

    @staticmethod
    def _recent_start(executor: Executor) -> bool:
        """A pool whose processes have not been spawned yet (they start on the first submit)."""
        return getattr(executor, "_executor_manager_thread", None) is None


# ------------------------------------------------------------------------------ Celery runner


class CeleryPublisher:
    """Sends job ids to the Celery workers by task name, on the queue of each job's kind.

    Used by the API (:class:`CeleryJobRunner`), by ``fragcat beat`` and by the worker task for
    follow-ups and retries. A publish waits at most a few seconds for the broker, then raises.
    """

    def __init__(self, settings: Settings) -> None:
        from celery import Celery

        if settings.broker_url is None:
            raise ValueError("FRAGCAT_JOB_RUNNER=celery needs FRAGCAT_BROKER_URL (e.g. redis://host:6379/0)")
        self.settings = settings
        self.broker_url = settings.broker_url.get_secret_value()
        self.app = Celery("fragcat-publisher", broker=self.broker_url, set_as_current=False)
        self.app.conf.update(celery_config(settings))
        self.sessions = session_factory(settings.database_url_value)

    def kinds(self, job_ids: list[int]) -> dict[int, str]:
        with self.sessions() as session:
            rows = session.execute(select(Job.id, Job.kind).where(Job.id.in_(job_ids)))
            return {job_id: kind for job_id, kind in rows}

    def publish(self, job_ids: list[int], countdown: float | None = None) -> None:
        kinds = self.kinds(job_ids)
        for job_id in job_ids:
            kind = kinds.get(job_id)
            if kind is None:  # deleted meanwhile (its ensemble or table was deleted)
                continue
            self.app.send_task(
                jobs.TASK_NAME,
                args=[job_id],
                queue=jobs.queue_for(kind),
                countdown=countdown,
                retry=True,
                retry_policy={
                    "max_retries": 2,
                    "interval_start": 0.2,
                    "interval_step": 0.5,
                    "interval_max": 1,
                },
            )

    def submit(self, job_ids: list[int], countdown: float | None = None) -> None:
        """Record the send, then publish; a failed publish is logged, its record reset, and the
        jobs are left to the reaper's next sweep."""
        try:
            with self.sessions.begin() as session:
                jobs.mark_submitted(session=session, job_ids=job_ids)
        except Exception as exc:  # the publish below still goes out; the reaper may resend later
            log.warning("could not record the send of jobs %s: %s", job_ids, exc)
        try:
            self.publish(job_ids, countdown=countdown)
        except Exception as exc:
            log.warning("could not publish jobs %s (left queued for the reaper): %s", job_ids, exc)
            try:
                with self.sessions.begin() as session:
                    jobs.mark_submitted(session=session, job_ids=job_ids, sent=False)
            except Exception as exc2:
                log.warning("could not reset the send record of jobs %s: %s", job_ids, exc2)

    def _redis(self):
        import redis

        return redis.Redis.from_url(self.broker_url, socket_timeout=2, socket_connect_timeout=2)

    def ping(self) -> None:
        self._redis().ping()

    def queue_depths(self) -> dict[str, int | None]:
        """Messages waiting in each queue (the Redis lists kombu uses, all priorities)."""
        r = self._redis()
        out: dict[str, int | None] = {}
        for q in jobs.QUEUE_NAMES:
            keys = [q] + [f"{q}\x06\x16{p}" for p in range(1, 10)]
            out[q] = int(sum(r.llen(k) for k in keys))
        return out


def celery_config(settings: Settings) -> dict:
    """The Celery configuration shared by the publishers and the workers."""
    return {
        "task_serializer": "json",
        "accept_content": ["json"],
        "task_ignore_result": True,
        "result_backend": None,
        "task_acks_late": True,
        "task_reject_on_worker_lost": True,
        "worker_prefetch_multiplier": 1,
        "task_default_queue": "trajectories",
        "task_create_missing_queues": True,
        "broker_connection_retry_on_startup": True,
        "broker_connection_retry": True,
        "broker_connection_max_retries": None,  # workers: retry forever
        "broker_connection_timeout": 3,
        "broker_transport_options": {
            "visibility_timeout": settings.broker_visibility_timeout_s,
            "socket_timeout": 5,
            "socket_connect_timeout": 3,
            "retry_on_timeout": True,
        },
        "task_soft_time_limit": settings.worker_task_soft_time_limit_s,
        "task_time_limit": settings.worker_task_time_limit_s,
        "worker_max_tasks_per_child": 500,
        "worker_send_task_events": False,
        "worker_hijack_root_logger": False,
    }


class CeleryJobRunner:
    """The API side of the Celery runner: enqueue only, plus the reaper sweep (under a PostgreSQL
    advisory lock, so with several API processes and ``fragcat beat`` exactly one sweeps)."""

    name = "celery"

    def __init__(self, settings: Settings) -> None:
        if settings.is_sqlite:
            raise ValueError(
                "FRAGCAT_JOB_RUNNER=celery needs PostgreSQL (FRAGCAT_DATABASE_URL=postgresql://...): "
                "workers on other machines cannot share a SQLite file; the embedded default is "
                "FRAGCAT_JOB_RUNNER=local"
            )
        self.settings = settings
        self.publisher = CeleryPublisher(settings)
        self._stop = threading.Event()
        self._reaper: threading.Thread | None = None
        self._last_sweep_error: str | None = None

    def start(self) -> None:
        configure_engines(self.settings)
        if self._reaper is None:
            self._stop.clear()
            self._reaper = threading.Thread(target=self._reap_loop, daemon=True, name="fragcat-reaper")
            self._reaper.start()

    def shutdown(self, wait: bool = False) -> None:
        self._stop.set()
        if self._reaper is not None:
            self._reaper.join(timeout=10)
            self._reaper = None

    def submit(self, job_ids: int | Iterable[int]) -> None:
        ids = _ids(job_ids)
        if ids:
            self.publisher.submit(ids)

    def reap(self):
        from services.catalog.jobs.execute import sweep

        return sweep(
            sessions=self.publisher.sessions,
            publish=self.publisher.publish,
            settings=self.settings,
            advisory_lock=REAPER_LOCK_KEY,
        )

    def _reap_loop(self) -> None:
        while not self._stop.is_set():
            try:
                self.reap()
                self._last_sweep_error = None
            except Exception as exc:
                self._last_sweep_error = f"{type(exc).__name__}: {str(exc).splitlines()[0][:200]}"
                log.warning("job reaper: %s", self._last_sweep_error)
            self._stop.wait(self.settings.reaper_interval_s)

    def queue_depths(self) -> dict[str, int | None]:
        try:
            return self.publisher.queue_depths()
        except Exception:
            return {q: None for q in jobs.QUEUE_NAMES}

    def health(self) -> dict:
        reasons = []
        try:
            self.publisher.ping()
        except Exception as exc:
            reasons.append(f"broker unreachable: {type(exc).__name__}: {str(exc).splitlines()[0][:200]}")
        if self._reaper is None or not self._reaper.is_alive():
            reasons.append("the job reaper thread is not running")
        return {
            "runner": "celery",
            "ok": not reasons,
            "reasons": reasons,
            "queues": list(jobs.QUEUE_NAMES),
            "last_sweep_error": self._last_sweep_error,
        }


def make_runner(settings: Settings) -> JobRunner:
    """The runner the settings ask for (ValueError with the reason if it cannot run)."""
    if settings.job_runner == "local":
        return LocalJobRunner(settings)
    return CeleryJobRunner(settings)
