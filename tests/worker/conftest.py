"""Fixtures of the distributed-execution tests: a REAL Redis server process of their own, a real
PostgreSQL database, real ``fragcat worker`` processes, and the API in Celery mode.

Redis: a private ``redis-server`` on a free loopback port with append-only persistence in a
temporary directory, so a test may kill it (``SIGKILL``) and restart it on the same files; the
machine's shared Redis is never touched. PostgreSQL: the server of ``tests/services/conftest.py``
(shared or private), a fresh database per fleet. Workers: ``fragcat worker`` subprocesses in
their own process group (a test can ``kill -9`` the whole group), configured only through
their environment, as in production.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.services.conftest import (  # noqa: F401  (fixtures re-used here)
    alembic_config,
    create_database,
    drop_database,
    pg_server,
    wait_for,
)

REPO = Path(__file__).resolve().parents[2]
FRAGCAT = str(Path(sys.executable).with_name("fragcat"))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(predicate, timeout_s: float, what: str, interval_s: float = 0.1):
    """Poll ``predicate()`` until it returns a truthy value; fail naming ``what`` after the timeout."""
    t0 = time.monotonic()
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(interval_s)


class RedisServer:
    """A private redis-server with append-only files, killable and restartable on the same port."""

    def __init__(self) -> None:
        binary = shutil.which("redis-server")
        if binary is None:
            if os.environ.get("CI"):
                pytest.fail("redis-server is not installed (CI needs it: apt-get install redis-server)")
            pytest.skip("redis-server is not installed")
        self.binary = binary
        self.dir = Path(tempfile.mkdtemp(prefix="fragcat-redis-"))
        self.port = free_port()
        self.proc: subprocess.Popen | None = None
        self.start()

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        self.proc = subprocess.Popen(
            [
                self.binary,
                "--port",
                str(self.port),
                "--bind",
                "127.0.0.1",
                "--dir",
                str(self.dir),
                "--appendonly",
                "yes",
                "--appendfsync",
                "always",
                "--save",
                "",
                "--maxmemory-policy",
                "noeviction",
                "--logfile",
                str(self.dir / "redis.log"),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        wait_until(self.ping, 15, f"redis-server on port {self.port} to answer")

    def ping(self) -> bool:
        import redis

        try:
            return bool(redis.Redis(port=self.port, socket_timeout=0.5, socket_connect_timeout=0.5).ping())
        except redis.RedisError:
            return False

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(10)
        self.proc = None

    def stop(self) -> None:
        self.kill()
        shutil.rmtree(self.dir, ignore_errors=True)


class WorkerProcess:
    """``fragcat worker`` in its own process group, its output in a log file."""

    def __init__(self, env: dict, log_dir: Path, queues: str = "aero,trajectories", concurrency: int = 1):
        self.log_path = log_dir / f"worker-{uuid.uuid4().hex[:6]}.log"
        self._log = open(self.log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            [FRAGCAT, "worker", "--queues", queues, "--concurrency", str(concurrency)],
            env=env,
            cwd=str(REPO),
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: kill -9 of the group takes its children
        )

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def wait_ready(self, timeout_s: float = 60) -> WorkerProcess:
        def ready():
            if self.proc.poll() is not None:
                raise AssertionError(f"worker exited with {self.proc.returncode}:\n{self.log()[-3000:]}")
            return "ready." in self.log()

        wait_until(ready, timeout_s, f"the worker to be ready (log {self.log_path})")
        return self

    def kill_group(self) -> None:
        """``kill -9`` of the worker's whole process group (main process and pool children)."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10)

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(10)
        self._log.close()


class Fleet:
    """A catalogue in Celery mode: its own database and Redis, an API (TestClient) that only
    enqueues, and worker processes started on demand."""

    def __init__(self, pg, tmp: Path, db_host: str | None = None, db_port: int | None = None, **overrides):
        from alembic import command

        from services.catalog.settings import Settings

        host, port = pg
        self.pg = pg
        self.db_name = create_database(host, port)
        direct_url = f"postgresql+psycopg://postgres@{host}:{port}/{self.db_name}"
        command.upgrade(alembic_config(direct_url), "head")
        self.direct_url = direct_url
        url = f"postgresql+psycopg://postgres@{db_host or host}:{db_port or port}/{self.db_name}"
        self.redis = RedisServer()
        self.tmp = tmp
        blob_dir = tmp / "blobs"
        blob_dir.mkdir()
        values = {
            "database_url": url,
            "blob_dir": str(blob_dir),
            "broker_url": self.redis.url,
            "job_runner": "celery",
            "job_lease_s": 3.0,
            "reaper_interval_s": 0.5,
            "job_retry_base_s": 0.2,
            "job_retry_cap_s": 2.0,
            "job_resend_after_s": 60.0,
            "ensemble_batch_size": 50,
            "aero_chunk_directions": 100,
            "max_ensemble_members": 5000,
            "broker_visibility_timeout_s": 3600.0,
            **overrides,
        }
        self.settings = Settings(**values)
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
        for k, v in values.items():
            if v is not None:  # None: the setting's default (unset in the environment)
                self.env[f"FRAGCAT_{k.upper()}"] = str(v)
        self.env["PYTHONUNBUFFERED"] = "1"
        self.workers: list[WorkerProcess] = []
        self.app = None
        self.client: TestClient | None = None

    def start_api(self) -> TestClient:
        from services.api.app import create_app
        from services.catalog.auth.service import create_key
        from services.catalog.db import session_scope

        with session_scope(self.direct_url) as s:
            key = create_key(session=s, name=f"fleet-{uuid.uuid4().hex[:6]}")
        self.app = create_app(self.settings)
        self.client = TestClient(self.app, raise_server_exceptions=False, headers={"X-API-Key": key})
        self.client.__enter__()
        return self.client

    def worker(self, queues: str = "aero,trajectories", concurrency: int = 1, **env) -> WorkerProcess:
        e = dict(self.env)
        e.update({f"FRAGCAT_{k.upper()}": str(v) for k, v in env.items()})
        w = WorkerProcess(e, self.tmp, queues=queues, concurrency=concurrency)
        self.workers.append(w)
        return w

    def close(self) -> None:
        for w in self.workers:
            w.stop()
        if self.client is not None:
            self.client.__exit__(None, None, None)
        self.redis.stop()
        from services.catalog.db import dispose_engines

        dispose_engines()
        drop_database(*self.pg, self.db_name)


@pytest.fixture
def fleet(pg_server, tmp_path):  # noqa: F811 - the imported fixture
    f = Fleet(pg_server, tmp_path)
    try:
        yield f
    finally:
        f.close()


def pytest_collection_modifyitems(config, items):
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.service)


@pytest.fixture
def openfoam_installed():
    """Skip a flow-solver test with the reason when OpenFOAM or gmsh is missing; fail it under
    CI=true, which installs them."""
    from fragmodel.aero.openfoam import missing_programs

    missing = missing_programs()
    if missing:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but the OpenFOAM backend is not usable: missing {missing}")
        pytest.skip(f"OpenFOAM backend not installed: missing {missing}")
