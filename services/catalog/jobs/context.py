"""What a job handler is handed (``JobContext``) and the error it raises when fenced out."""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy.orm import Session, sessionmaker

from services.catalog.blobs.store import BlobStore
from services.catalog.jobs import service as jobs
from services.catalog.settings import Settings


class LeaseLost(Exception):
    """This worker no longer owns the job (its lease expired and another worker claimed it)."""


class JobCancelled(Exception):
    """The job's row is gone: its ensemble (or table, or study) was deleted while it ran. The
    handler stops at once and writes nothing; the runner records nothing (there is no row)."""


@dataclass
class JobContext:
    """The job's row values, its attempt (the fencing token) and the stores a handler uses.

    A handler computes outside any transaction, then writes its results and calls
    :meth:`finish` in ONE transaction: if another worker re-claimed the job meanwhile, ``finish``
    raises :class:`LeaseLost` and the transaction (with the results) rolls back.
    """

    job_id: int
    kind: str
    payload: dict
    attempt: int
    aero_database_id: int | None
    ensemble_id: int | None
    sessions: sessionmaker[Session]
    blobs: BlobStore
    settings: Settings
    hazard_study_id: int | None = None

    @property
    def study(self) -> int:
        """The hazard study this job works for (a hazard job always has one)."""
        if self.hazard_study_id is None:
            raise ValueError(f"job {self.job_id} ({self.kind}) names no hazard study")
        return self.hazard_study_id

    @property
    def database(self) -> int:
        """The aero database this job works for (an aero job always has one)."""
        if self.aero_database_id is None:
            raise ValueError(f"job {self.job_id} ({self.kind}) names no aero database")
        return self.aero_database_id

    @property
    def ensemble(self) -> int:
        """The ensemble this job works for (a trajectory batch always has one)."""
        if self.ensemble_id is None:
            raise ValueError(f"job {self.job_id} ({self.kind}) names no ensemble")
        return self.ensemble_id

    def check_still_owned(self) -> None:
        """Between two pieces of a long computation: raise :class:`JobCancelled` when the job's
        row is gone (its parent was deleted), :class:`LeaseLost` when another worker holds it;
        else return (one indexed primary-key read)."""
        with self.sessions() as session:
            row = jobs.ownership(session=session, job_id=self.job_id)
        if row is None:
            raise JobCancelled(f"job {self.job_id} ({self.kind}) was deleted with its parent; stopped")
        status, attempts = row
        if status != "running" or attempts != self.attempt:
            raise LeaseLost(f"job {self.job_id} attempt {self.attempt} lost its lease ({status}, "
                            f"attempt {attempts})")

    def finish(self, session: Session, result_sha256: str | None = None) -> None:
        """Mark the job done inside the handler's result transaction, or raise LeaseLost."""
        if not jobs.finish(
            session=session, job_id=self.job_id, attempt=self.attempt, result_sha256=result_sha256
        ):
            raise LeaseLost(f"job {self.job_id} attempt {self.attempt} lost its lease")
