"""``/metrics`` (Prometheus) and ``/jobs/queues`` (JSON): job counts by state and kind, job
durations, queue depths and progress, read from the database (the system of record) and the
runner at request time, so every API process answers the same numbers. Both are reads: with
``FRAGCAT_REQUIRE_API_KEY_FOR_READS`` they need the key (a Prometheus scrape job sends it as an
``X-API-Key`` header, e.g. ``http_headers`` in its scrape config)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

from fastapi import APIRouter, Request
from fastapi.responses import Response
from prometheus_client import CollectorRegistry, generate_latest
from prometheus_client.core import CounterMetricFamily, GaugeMetricFamily, HistogramMetricFamily
from pydantic import BaseModel, Field
from sqlalchemy import case, func, literal_column, select

from services.api.deps import ReadAccess
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.jobs import service as jobs
from services.catalog.jobs.models import JOB_STATUSES, Job

router = APIRouter(tags=["system"])

#: upper bounds (seconds) of the job-duration histogram
DURATION_BUCKETS_S = (0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0, 900.0, 3600.0)


def _duration_expr(dialect: str):
    if dialect == "postgresql":
        return func.extract("epoch", Job.finished_at - Job.claimed_at)
    return (func.julianday(Job.finished_at) - func.julianday(Job.claimed_at)) * literal_column("86400.0")


class _Collector:
    def __init__(self, session, runner) -> None:
        self.session = session
        self.runner = runner

    def collect(self):
        s = self.session
        counts = GaugeMetricFamily(
            "fragcat_jobs", "Jobs by kind, queue and state", labels=["kind", "queue", "status"]
        )
        for kind, status, n in jobs.counts(session=s):
            counts.add_metric([kind, jobs.queue_for(kind), status], n)
        yield counts
        depth = GaugeMetricFamily(
            "fragcat_queue_depth",
            "Messages waiting in the runner's queue (broker or local pool)",
            labels=["queue"],
        )
        for queue, n in self.runner.queue_depths().items():
            if n is not None:
                depth.add_metric([queue], n)
        yield depth
        dur = _duration_expr(s.get_bind().dialect.name)
        cols = [func.count(), func.coalesce(func.sum(dur), 0.0)] + [
            func.sum(case((dur <= b, 1), else_=0)) for b in DURATION_BUCKETS_S
        ]
        hist = HistogramMetricFamily(
            "fragcat_job_duration_seconds",
            "Wall time of the successful attempt of done jobs",
            labels=["kind"],
        )
        rows = s.execute(
            select(Job.kind, *cols)
            .where(Job.status == "done", Job.claimed_at.is_not(None), Job.finished_at.is_not(None))
            .group_by(Job.kind)
        ).all()
        for kind, n, total, *cum in rows:
            buckets = [(str(b), int(c or 0)) for b, c in zip(DURATION_BUCKETS_S, cum, strict=True)]
            buckets.append(("+Inf", int(n)))
            hist.add_metric([kind], buckets, float(total or 0.0))
        yield hist
        members = CounterMetricFamily("fragcat_members", "Trajectory members stored")
        members.add_metric([], int(s.scalar(select(func.count()).select_from(TrajectoryMember)) or 0))
        yield members
        ens = GaugeMetricFamily("fragcat_ensembles", "Ensembles by state", labels=["status"])
        for status, n in s.execute(select(Ensemble.status, func.count()).group_by(Ensemble.status)):
            ens.add_metric([status], int(n))
        yield ens


@router.get(
    "/metrics",
    operation_id="get_metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain; version=0.0.4": {"schema": {"type": "string"}}}}},
)
def metrics(request: Request, _read: ReadAccess) -> Response:
    """Prometheus metrics: ``fragcat_jobs{kind,queue,status}``, ``fragcat_queue_depth{queue}``,
    ``fragcat_job_duration_seconds{kind}`` (histogram), ``fragcat_members``, ``fragcat_ensembles{status}``."""
    registry = CollectorRegistry(auto_describe=False)
    with request.app.state.sessions() as session:
        registry.register(_Collector(session, request.app.state.runner))
        body = generate_latest(registry)
    return Response(body, media_type="text/plain; version=0.0.4; charset=utf-8")


class QueueStatus(BaseModel):
    queue: str = Field(
        description="aero (coefficient tables, flow solver) or trajectories (ensemble batches)"
    )
    queued: int = Field(description="jobs waiting (in the database)")
    running: int = Field(description="jobs held by a worker's lease")
    done: int
    failed: int
    broker_depth: int | None = Field(description="messages waiting in the broker (null: unknown)")
    oldest_queued_age_s: float | None = Field(description="age of the oldest queued job, seconds")
    done_last_minute: int = Field(description="jobs finished in the last 60 s")
    eta_s: float | None = Field(description="queued+running jobs / the last minute's rate, seconds")


class QueuesPublic(BaseModel):
    runner: str
    data: list[QueueStatus]


@router.get("/jobs/queues", response_model=QueuesPublic, operation_id="get_job_queues")
def job_queues(request: Request, _read: ReadAccess) -> QueuesPublic:
    """Per-queue depth, progress and an ETA from the last minute's completion rate."""
    state = request.app.state
    now = datetime.now(UTC)
    with state.sessions() as session:
        per: dict[str, dict] = {
            q: {s: 0 for s in JOB_STATUSES} | {"oldest": None, "recent": 0} for q in jobs.QUEUE_NAMES
        }
        for kind, status, n in jobs.counts(session=session):
            per[jobs.queue_for(kind)][status] += n
        for kind, oldest in session.execute(
            select(Job.kind, func.min(Job.created_at)).where(Job.status == "queued").group_by(Job.kind)
        ):
            q = per[jobs.queue_for(kind)]
            if oldest is not None:
                if oldest.tzinfo is None:
                    oldest = oldest.replace(tzinfo=UTC)
                q["oldest"] = oldest if q["oldest"] is None else min(q["oldest"], oldest)
        since = jobs._db_now(session)
        for kind, n in session.execute(
            select(Job.kind, func.count())
            .where(Job.status == "done", Job.finished_at >= since - timedelta(seconds=60))
            .group_by(Job.kind)
        ):
            per[jobs.queue_for(kind)]["recent"] += int(n)
    depths = state.runner.queue_depths()
    data = []
    for name, q in per.items():
        left = q["queued"] + q["running"]
        rate = q["recent"] / 60.0
        data.append(
            QueueStatus(
                queue=name,
                queued=q["queued"],
                running=q["running"],
                done=q["done"],
                failed=q["failed"],
                broker_depth=depths.get(name),
                oldest_queued_age_s=(now - q["oldest"]).total_seconds() if q["oldest"] else None,
                done_last_minute=q["recent"],
                eta_s=(left / rate) if rate > 0 and left else (0.0 if not left else None),
            )
        )
    return QueuesPublic(runner=state.runner.name, data=data)
