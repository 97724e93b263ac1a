"""The Celery application of the catalogue's workers.

Workers read their settings from their own environment (``FRAGCAT_*``: database, blob store,
broker); a message carries a job id only. PostgreSQL is the system of record: Celery only moves
ids, results are ignored (no result backend), and the configuration
(:func:`services.catalog.jobs.runner.celery_config`) keeps work from being lost or duplicated:
late acknowledgement, rejection on a lost worker, prefetch 1, a visibility timeout longer than
the longest task plus any retry countdown, soft and hard time limits below it, broker
connection retried forever. Each prefork child disposes the engines it inherited at fork.

Start with ``fragcat worker [--queues aero,trajectories] [--concurrency N]``.
"""

from __future__ import annotations

import logging

from celery import Celery
from celery.signals import worker_process_init, worker_process_shutdown

from services.catalog.jobs.runner import celery_config
from services.catalog.settings import get_settings

log = logging.getLogger("fragcat.worker")


def make_app() -> Celery:
    settings = get_settings()
    if settings.broker_url is None:
        raise ValueError("fragcat worker needs FRAGCAT_BROKER_URL (e.g. redis://host:6379/0)")
    if settings.is_sqlite:
        raise ValueError(
            "fragcat worker needs PostgreSQL (FRAGCAT_DATABASE_URL=postgresql://...): workers on other "
            "machines cannot share a SQLite file"
        )
    app = Celery("fragcat", broker=settings.broker_url.get_secret_value(), include=["services.worker.tasks"])
    app.conf.update(celery_config(settings))
    return app


app = make_app()


@worker_process_init.connect
def _after_fork(**_kwargs) -> None:
    """A prefork child must not use connections inherited from its parent."""
    from services.catalog.db import configure_engines, dispose_engines

    dispose_engines()
    configure_engines(get_settings())


@worker_process_shutdown.connect
def _on_child_exit(**_kwargs) -> None:
    from services.catalog.db import dispose_engines

    dispose_engines()
