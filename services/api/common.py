"""Small shared pieces of the API layer: pagination parameters and response helpers (the
"202 + submit after commit + Location" tail of the routes that queue jobs)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Protocol, TypeVar

from fastapi import BackgroundTasks, Path, Query, Response
from pydantic import BaseModel
from sqlalchemy.orm import Session

from services.catalog.jobs.runner import JobRunner

Offset = Annotated[int, Query(ge=0, le=10_000_000, description="rows to skip")]
Limit = Annotated[int, Query(ge=1, le=1000, description="page size (1-1000)")]


class Page(BaseModel):
    offset: int
    limit: int


#: Database ids are 32-bit integers: larger values are refused with 422 before any query.
MAX_ID = 2**31 - 1
Id = Annotated[int, Path(ge=1, le=MAX_ID, description="id (1 to 2^31-1)")]
MemberIndex = Annotated[int, Path(ge=0, le=MAX_ID, description="member index (0-based)")]


class _Located(Protocol):
    url: str


P = TypeVar("P", bound=_Located)


def queued(
    public: Callable[[object], P],
    row: object,
    response: Response,
    *,
    session: Session,
    background: BackgroundTasks,
    runner: JobRunner,
    job_ids: list[int],
    created: bool = True,
) -> P:
    """The tail of a route that queues jobs: commit, then hand the jobs to the runner after the
    response (never enqueue work the database may not keep; one publish for the whole batch),
    and answer ``public(row)`` with 202 and ``Location: <its url>`` (200 when the same request
    found its earlier row, ``created=False``)."""
    session.commit()
    if job_ids:
        background.add_task(runner.submit, list(job_ids))
    out = public(row)
    response.status_code = 202 if created else 200
    response.headers["Location"] = out.url
    return out
