"""One settings object for the catalogue service (API, local job runner, later the Celery worker).

Every field is read from an environment variable with the prefix ``FRAGCAT_`` (for example
``FRAGCAT_DATABASE_URL``); nested groups are not needed at this size. With no configuration the
service runs embedded: a SQLite file and a blob directory under ``./var/fragcat`` and a local job
pool. ``FRAGCAT_PRODUCTION=true`` refuses those development defaults.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_DATA_DIR = Path("var") / "fragcat"


class Settings(BaseSettings):
    """Configuration of the catalogue service (environment variables ``FRAGCAT_*``).

    Attributes
    ----------
    data_dir : directory for the embedded defaults (SQLite file, blobs)
    database_url : SQLAlchemy URL; ``postgresql+psycopg://user@host:5432/db`` for PostgreSQL
        (``postgresql://`` is read as psycopg 3 too),
        default ``sqlite:///<data_dir>/catalog.sqlite3`` (embedded)
    blob_dir : local directory of content-addressed blobs, or an ``s3://bucket/prefix`` URL
        (must be absolute with a non-SQLite database: refused otherwise)
        (needs boto3; endpoint from ``s3_endpoint_url``); default ``<data_dir>/blobs``
    broker_url : message broker of the Celery runner, ``redis://host:6379/0``; unused by the local
        runner
    job_runner : ``local`` (in-process pool, the embedded default) or ``celery`` (the API only
        enqueues; ``fragcat worker`` processes execute; needs PostgreSQL and ``broker_url``)
    job_executor : ``process`` (default, CPU-bound work in child processes) or ``thread``
    job_workers : size of the local pool
    job_lease_s : seconds a claimed job stays owned without a heartbeat before it may be re-claimed;
        heartbeats come every third of it (default 30 s: a dead remote worker's job is picked up
        one lease after its last heartbeat)
    job_max_attempts : claims after which a job is marked failed instead of retried
    job_retry_base_s, job_retry_cap_s : exponential backoff of a transient failure, seconds
        (``base * 2**(attempt-1)``, at most ``cap``, times a jitter in [0.5, 1.5))
    job_resend_after_s : a queued job whose last publish is older than this is published again
        by the reaper (a lost message); never-sent jobs are published at the next sweep
    job_recycle_after : the local process pool is replaced (not its workers one by one) after this
        many jobs, so leaky native code cannot accumulate
    reaper_interval_s : seconds between sweeps of the job table (expired leases, unsent jobs)
    db_pool_size, db_max_overflow : SQLAlchemy pool per process (a prefork worker child holds one)
    db_lock_timeout_ms, db_statement_timeout_ms : PostgreSQL lock and statement timeouts
    worker_task_soft_time_limit_s, worker_task_time_limit_s : Celery soft/hard limits of one job
    broker_visibility_timeout_s : Redis redelivers an unacknowledged message after this (longer
        than the longest task plus any retry countdown)
    require_api_key_for_reads : if true, GET endpoints need ``X-API-Key`` too (writes always do)
    max_upload_bytes : largest accepted request body (mesh or CSV upload), bytes; default 50 MB
    max_json_bytes : largest accepted JSON request body, bytes; default 1 MiB (JSON bodies are
        also refused above 64 levels of nesting, before they are parsed)
    max_mesh_faces : most faces of an uploaded fragment mesh (default 200,000); counted from the
        file before any geometry runs (binary STL header, ASCII STL facets, PLY header, OBJ face
        lines) and refused with 413 naming the limit: the validation, mass properties and
        minimum-volume box cost ~0.3 ms of one core per face (a 200,000-face convex surface ~1 min)
    max_ensemble_members : largest ``n`` (and ``n + additional``) of one ensemble
    min_dt_s, max_member_steps, max_ensemble_steps, max_drift_stations, max_history_samples : bounds
        of one ensemble request (smallest RK4 step, largest ``integrator.max_steps``, estimated
        member-steps, drift stations, history samples per member; docs/service.md "Limits")
    history_page_samples : most history samples in one response of the history endpoint
    http_keep_alive_timeout_s, http_request_timeout_s : ``fragcat serve`` closes a connection idle
        this long between requests, or one whose request has not fully arrived after this long
    ensemble_batch_size : members per ensemble job; unset (the default), each ensemble's jobs are
        sized from the measured cost of its first (probe) job to ``ensemble_job_target_s``
    ensemble_job_target_s : seconds of computation per ensemble job when sized from cost
        (default 2: the job's fixed cost is ~1 % of it, and progress shows every few seconds)
    ensemble_job_max_members : largest ensemble job when sized from cost
    max_hazard_members : largest simulated-fragment count (and count after ``extend``) of one
        hazard study (default 1,000,000)
    hazard_batch_size : members per hazard-study batch job (default 1000: ~10 s of flights on one
        core for the example cylinder, whose members average ~10 ms of one core)
    aero_chunk_directions : flow directions per aero-table job (one Mach number per job)
    max_table_points : largest computed table, in grid directions x Mach numbers (a 1-degree grid
        is 65,160 directions; the default 2,000,000 is ~30 Mach numbers at 1 degree, ~100 MB of
        coefficients); a finer request is refused with 422 before anything is allocated
    production : refuse development defaults (SQLite, local blob dir under ./var, thread pool)
    """

    model_config = SettingsConfigDict(env_prefix="FRAGCAT_", extra="ignore")

    data_dir: Path = DEFAULT_DATA_DIR
    database_url: SecretStr | None = None
    blob_dir: str | None = None
    s3_endpoint_url: str | None = None
    broker_url: SecretStr | None = None
    job_runner: Literal["local", "celery"] = "local"
    job_executor: Literal["process", "thread"] = "process"
    job_workers: int = Field(default=2, ge=1, le=256)
    job_lease_s: float = Field(default=30.0, gt=0)
    job_max_attempts: int = Field(default=3, ge=1)
    job_retry_base_s: float = Field(default=2.0, ge=0)
    job_retry_cap_s: float = Field(default=300.0, ge=0)
    job_resend_after_s: float = Field(default=900.0, gt=0)
    job_recycle_after: int = Field(default=1000, ge=1)
    reaper_interval_s: float = Field(default=5.0, gt=0)
    db_pool_size: int = Field(default=5, ge=1)
    db_max_overflow: int = Field(default=5, ge=0)
    db_lock_timeout_ms: int = Field(default=30_000, ge=0)
    db_statement_timeout_ms: int = Field(default=120_000, ge=0)
    worker_task_soft_time_limit_s: float = Field(default=3000.0, gt=0)
    worker_task_time_limit_s: float = Field(default=3300.0, gt=0)
    broker_visibility_timeout_s: float = Field(default=7200.0, gt=0)
    require_api_key_for_reads: bool = False
    max_upload_bytes: int = Field(default=50 * 1024 * 1024, gt=0)
    max_json_bytes: int = Field(default=1024 * 1024, gt=0)
    max_mesh_faces: int = Field(default=200_000, ge=4)
    max_ensemble_members: int = Field(default=100_000, ge=1)
    # bounds of one ensemble request (services/catalog/ensembles/limits.py; docs/service.md "Limits")
    min_dt_s: float = Field(default=1e-7, gt=0)
    max_member_steps: int = Field(default=100_000_000, ge=1)
    max_ensemble_steps: int = Field(default=500_000_000_000, ge=1)
    max_drift_stations: int = Field(default=200, ge=0)
    max_history_samples: int = Field(default=5_000_000, ge=2)
    history_page_samples: int = Field(default=50_000, ge=1)
    # idle / slow HTTP connections of `fragcat serve` (docs/service.md "Limits")
    http_keep_alive_timeout_s: float = Field(default=5.0, gt=0)
    http_request_timeout_s: float = Field(default=30.0, gt=0)
    ensemble_batch_size: int | None = Field(default=None, ge=1)
    ensemble_job_target_s: float = Field(default=2.0, gt=0)
    ensemble_job_max_members: int = Field(default=20_000, ge=1)
    max_hazard_members: int = Field(default=1_000_000, ge=1)
    hazard_batch_size: int = Field(default=1000, ge=1)
    aero_chunk_directions: int = Field(default=2048, ge=1)
    max_table_points: int = Field(default=2_000_000, ge=1)
    production: bool = False

    @model_validator(mode="after")
    def _refuse_development_defaults(self) -> Settings:
        if not self.production:
            return self
        problems = []
        if self.database_url is None or self.database_url.get_secret_value().startswith("sqlite"):
            problems.append("FRAGCAT_DATABASE_URL must name a PostgreSQL database (not the SQLite default)")
        if self.blob_dir is None:
            problems.append("FRAGCAT_BLOB_DIR must be set explicitly (a shared directory or s3:// URL)")
        if problems:
            raise ValueError("production mode refuses development defaults: " + "; ".join(problems))
        return self

    @model_validator(mode="after")
    def _check_database_and_blobs(self) -> Settings:
        url = self.database_url_value
        scheme = url.split(":", 1)[0].lower()
        driver = scheme.partition("+")[2]
        if scheme.startswith("postgresql") and driver and driver != "psycopg":
            import importlib.util

            if importlib.util.find_spec(driver) is None:
                raise ValueError(
                    f"FRAGCAT_DATABASE_URL names the driver {driver!r}, which is not installed; write "
                    "postgresql://... or postgresql+psycopg://... (psycopg 3, installed with the service)"
                )
        location = self.blob_location
        if not self.is_sqlite and "://" not in location and not Path(location).is_absolute():
            raise ValueError(
                f"FRAGCAT_BLOB_DIR must be an absolute directory (or an s3:// URL) with a "
                f"non-SQLite database, so that every API and worker process finds the same blobs "
                f"whatever directory it starts in; got {location!r}"
                + ("" if self.blob_dir else " (the default under FRAGCAT_DATA_DIR)")
            )
        return self

    @model_validator(mode="after")
    def _check_job_limits(self) -> Settings:
        if not (
            self.worker_task_soft_time_limit_s
            < self.worker_task_time_limit_s
            < self.broker_visibility_timeout_s - self.job_retry_cap_s
        ):
            raise ValueError(
                "job time limits must satisfy FRAGCAT_WORKER_TASK_SOFT_TIME_LIMIT_S < "
                "FRAGCAT_WORKER_TASK_TIME_LIMIT_S < FRAGCAT_BROKER_VISIBILITY_TIMEOUT_S - "
                "FRAGCAT_JOB_RETRY_CAP_S (a task must end, and any retry countdown pass, before Redis "
                f"redelivers its message); got {self.worker_task_soft_time_limit_s}, "
                f"{self.worker_task_time_limit_s}, "
                f"{self.broker_visibility_timeout_s} - {self.job_retry_cap_s}"
            )
        return self

    # ---------------------------------------------------------------- derived values
    @property
    def database_url_value(self) -> str:
        """The database URL as a plain string (the default SQLite file when unset)."""
        if self.database_url is not None:
            return normalize_database_url(self.database_url.get_secret_value())
        return f"sqlite:///{(self.data_dir / 'catalog.sqlite3').as_posix()}"

    @property
    def is_sqlite(self) -> bool:
        return self.database_url_value.startswith("sqlite")

    @property
    def blob_location(self) -> str:
        """Blob directory or object-store URL (default ``<data_dir>/blobs``)."""
        return self.blob_dir if self.blob_dir else str(self.data_dir / "blobs")


def normalize_database_url(url: str) -> str:
    """``postgresql://`` and ``postgres://`` (the spellings most people write, which SQLAlchemy
    maps to psycopg2, not installed) become ``postgresql+psycopg://`` (psycopg 3)."""
    for prefix in ("postgresql://", "postgres://"):
        if url.startswith(prefix):
            return "postgresql+psycopg://" + url[len(prefix) :]
    return url


@functools.lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process's settings, read once from the environment."""
    return Settings()
