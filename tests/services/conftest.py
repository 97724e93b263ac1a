"""Fixtures of the service tests: a REAL PostgreSQL database, migrated by Alembic, and the app.

PostgreSQL: the server at 127.0.0.1:5432 (user postgres, trust) when it answers, otherwise a
throw-away server started from the installed binaries in a temporary directory on a free port
(as the ``postgres`` user when running as root, since the server refuses to run as root).
The binaries are looked for in ``$FRAGCAT_TEST_PG_BINDIR``, ``pg_config --bindir``, the
directory of ``initdb`` on ``PATH`` and ``/usr/lib/postgresql/*/bin`` (newest first).
``FRAGCAT_TEST_OWN_PG=1`` forces the private server. Each test session gets a fresh, uniquely
named database that is dropped at the end; the schema comes from ``alembic upgrade head``.

Without PostgreSQL the service tests skip on a workstation, but FAIL when ``CI`` is set to a
true value (CI sets ``CI=true``) or when ``FRAGCAT_TEST_OWN_PG=1`` asked for a server: a missing
real part must not turn into a green run.

Jobs run on the production executor (``job_executor="process"``: spawned worker processes), as
``fragcat serve`` runs them; ``thread_settings`` is the in-process variant for the few tests
that need to reach into a running job.

Also here, for tests that start real servers: :func:`free_port`, :func:`wait_until`,
:func:`serve_fragcat` (a ``fragcat serve`` subprocess that retries another port if its port was
taken in the meantime and fails with the server's output if it never answers).
"""

from __future__ import annotations

import contextlib
import glob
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

import psycopg
import pytest
from fastapi.testclient import TestClient

REPO = Path(__file__).resolve().parents[2]
TRUE = ("1", "true", "yes", "on")


def _flag(name: str) -> bool:
    return os.environ.get(name, "").strip().lower() in TRUE


def on_ci() -> bool:
    """True when ``CI`` is set to a true value (GitHub Actions, GitLab CI and others set CI=true)."""
    return _flag("CI")


def missing_real_part(reason: str, *, must: bool = False):
    """Skip the test because ``reason`` (a real server or binary is missing), or fail it on CI
    (or when ``must``: the user asked for that part explicitly)."""
    if must or on_ci():
        why = "CI is set" if on_ci() else "it was asked for explicitly"
        pytest.fail(f"{reason} (not skipped because {why}: a missing real part fails the run)", pytrace=False)
    pytest.skip(reason)


def free_port() -> int:
    """A TCP port that was free a moment ago (bind to 0). Another process may take it before the
    caller binds it: callers that start servers retry with a new port (see :func:`serve_fragcat`)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


_free_port = free_port  # the old private name


def wait_until(predicate, timeout_s: float, what: str, interval_s: float = 0.1, details=None):
    """Call ``predicate()`` until it returns a true value (returned); after ``timeout_s`` fail
    with ``what`` and, if given, ``details()`` (e.g. the tail of a server log)."""
    t0 = time.monotonic()
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() - t0 > timeout_s:
            extra = f"\n{details()}" if details is not None else ""
            raise AssertionError(f"{what}: not after {timeout_s:g} s{extra}")
        time.sleep(interval_s)


def _reachable(host: str, port: int) -> bool:
    try:
        with psycopg.connect(host=host, port=port, user="postgres", dbname="postgres", connect_timeout=2):
            return True
    except psycopg.Error:
        return False


def _has_server_binaries(d: Path) -> bool:
    return (d / "initdb").is_file() and (d / "pg_ctl").is_file()


def pg_bindir_candidates() -> list[Path]:
    """Directories that may hold ``initdb`` and ``pg_ctl``, in the order they are tried."""
    out: list[Path] = []
    if os.environ.get("FRAGCAT_TEST_PG_BINDIR"):
        out.append(Path(os.environ["FRAGCAT_TEST_PG_BINDIR"]))
    pg_config = shutil.which("pg_config")
    if pg_config:
        try:
            r = subprocess.run([pg_config, "--bindir"], capture_output=True, text=True, timeout=10)
            if r.returncode == 0 and r.stdout.strip():
                out.append(Path(r.stdout.strip()))
        except (OSError, subprocess.SubprocessError):
            pass
    initdb = shutil.which("initdb")
    if initdb:
        out.append(Path(initdb).parent)
        out.append(Path(initdb).resolve().parent)  # a symlink into the versioned directory
    def version(p: str) -> tuple:
        part = Path(p).parent.name
        return tuple(int(x) for x in part.split(".") if x.isdigit())

    out += [Path(p).parent for p in sorted(glob.glob("/usr/lib/postgresql/*/bin/initdb"), key=version,
                                           reverse=True)]
    seen: list[Path] = []
    for p in out:
        if p not in seen:
            seen.append(p)
    return seen


def find_pg_bindir() -> Path | None:
    """The first candidate directory holding both ``initdb`` and ``pg_ctl``, else None."""
    for d in pg_bindir_candidates():
        if _has_server_binaries(d):
            return d
    return None


class OwnServer:
    """A temporary PostgreSQL cluster started from the installed binaries (trust, 127.0.0.1).

    ``start()`` retries on a new port when the chosen one was taken meanwhile; every failure
    raises ``RuntimeError`` with the server's own output."""

    def __init__(self, bindir: Path) -> None:
        self.bindir = bindir
        self.dir = Path(tempfile.mkdtemp(prefix="fragcat-pg-"))
        self.data = self.dir / "data"
        self.log = self.dir / "log"
        self.port = 0
        self.prefix: list[str] = []
        if os.geteuid() == 0:  # the server refuses to run as root
            runuser = shutil.which("runuser")
            if runuser is None:
                raise RuntimeError("running as root needs runuser to start PostgreSQL as user postgres")
            try:
                shutil.chown(self.dir, "postgres")
            except LookupError as exc:
                raise RuntimeError("running as root needs a 'postgres' user to own the test cluster") from exc
            self.prefix = [runuser, "-u", "postgres", "--"]

    def _run(self, args: list[str], what: str) -> None:
        r = subprocess.run(self.prefix + args, capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            log = self.log.read_text(errors="replace")[-2000:] if self.log.exists() else ""
            raise RuntimeError(f"{what} failed ({r.returncode}): {r.stderr.strip()[-2000:]}\n{log}")

    def start(self, attempts: int = 3) -> None:
        self._run([str(self.bindir / "initdb"), "-D", str(self.data), "-U", "postgres", "-A", "trust",
                   "--no-sync"], "initdb")
        for attempt in range(attempts):
            self.port = free_port()
            try:
                self._run([str(self.bindir / "pg_ctl"), "-D", str(self.data), "-w", "-t", "60",
                           "-l", str(self.log), "-o",
                           f"-p {self.port} -h 127.0.0.1 -k {self.dir} -c fsync=off", "start"],
                          f"pg_ctl start on port {self.port}")
                break
            except RuntimeError:
                if attempt + 1 == attempts:
                    raise
        wait_until(lambda: _reachable("127.0.0.1", self.port), 30.0,
                   f"the test PostgreSQL on port {self.port} does not answer",
                   details=lambda: self.log.read_text(errors="replace")[-2000:])

    def stop(self) -> None:
        if self.data.exists():
            subprocess.run(self.prefix + [str(self.bindir / "pg_ctl"), "-D", str(self.data), "-m", "fast",
                                          "stop"], capture_output=True, timeout=120)
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture(scope="session")
def pg_server():
    """``(host, port)`` of a running PostgreSQL server (``FRAGCAT_TEST_OWN_PG=1`` forces a private one)."""
    own = _flag("FRAGCAT_TEST_OWN_PG")
    if not own and _reachable("127.0.0.1", 5432):
        yield "127.0.0.1", 5432
        return
    bindir = find_pg_bindir()
    if bindir is None:
        tried = ", ".join(str(p) for p in pg_bindir_candidates()) or "none found"
        missing_real_part(
            ("FRAGCAT_TEST_OWN_PG=1 but" if own else "no PostgreSQL server at 127.0.0.1:5432 and")
            + f" no initdb/pg_ctl (tried $FRAGCAT_TEST_PG_BINDIR, pg_config --bindir, PATH, "
            f"/usr/lib/postgresql/*/bin: {tried})",
            must=own,
        )
    server = None
    try:
        try:
            server = OwnServer(bindir)
            server.start()
        except (RuntimeError, AssertionError, OSError, subprocess.SubprocessError) as exc:
            missing_real_part(f"could not start a test PostgreSQL from {bindir}: {exc}", must=own)
        yield "127.0.0.1", server.port
    finally:
        if server is not None:
            server.stop()


def create_database(host: str, port: int) -> str:
    name = f"fragcat_test_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(host=host, port=port, user="postgres", dbname="postgres", autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    return name


def drop_database(host: str, port: int, name: str) -> None:
    with psycopg.connect(host=host, port=port, user="postgres", dbname="postgres", autocommit=True) as conn:
        conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def alembic_config(url: str):
    from alembic.config import Config

    cfg = Config(str(REPO / "alembic.ini"))
    cfg.set_main_option("sqlalchemy.url", url)
    cfg.attributes["configure_logger"] = False
    return cfg


@pytest.fixture(scope="session")
def database_url(pg_server):
    """URL of a fresh database migrated to head (dropped after the session)."""
    from alembic import command

    host, port = pg_server
    name = create_database(host, port)
    url = f"postgresql+psycopg://postgres@{host}:{port}/{name}"
    try:
        command.upgrade(alembic_config(url), "head")
        yield url
    finally:
        from services.catalog.db import dispose_engines

        dispose_engines()
        drop_database(host, port, name)


@pytest.fixture(scope="session")
def blob_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("blobs")


SETTINGS_FOR_TESTS = dict(
    job_executor="process",  # what `fragcat serve` runs: spawned worker processes
    job_workers=2,
    job_lease_s=20.0,
    reaper_interval_s=0.5,
    max_upload_bytes=2 * 1024 * 1024,
    max_ensemble_members=500,
    ensemble_batch_size=10,
    hazard_batch_size=25,
    aero_chunk_directions=100,
)


@pytest.fixture(scope="session")
def settings(database_url, blob_dir):
    """Settings of the shared test app: the session database, production (process) executor."""
    from services.catalog.settings import Settings

    return Settings(database_url=database_url, blob_dir=str(blob_dir), **SETTINGS_FOR_TESTS)


@pytest.fixture(scope="session")
def thread_settings(settings):
    """The same settings with jobs on in-process threads (for tests that must reach into a job)."""
    return settings.model_copy(update={"job_executor": "thread"})


@pytest.fixture(scope="session")
def app(settings):
    from services.api.app import create_app

    app = create_app(settings)
    yield app
    app.state.runner.shutdown(wait=True)  # no job may outlive the test database


@pytest.fixture(scope="session")
def api_key(settings):
    from services.catalog.auth.service import create_key
    from services.catalog.db import session_scope

    with session_scope(settings.database_url_value) as session:
        return create_key(session=session, name=f"tests-{uuid.uuid4().hex[:6]}")


@pytest.fixture(scope="session")
def anon(app):
    """Client without an API key (reads only)."""
    with TestClient(app, raise_server_exceptions=False) as client:
        yield client


@pytest.fixture(scope="session")
def client(app, api_key):
    """Client sending a valid X-API-Key."""
    with TestClient(app, raise_server_exceptions=False, headers={"X-API-Key": api_key}) as client:
        yield client


@pytest.fixture(scope="session")
def example_mesh_bytes() -> bytes:
    from fragmodel.geometry import example_fragment_path

    return Path(example_fragment_path()).read_bytes()


def wait_for(client, url: str, done=("ready", "done", "failed"), timeout_s: float = 120.0) -> dict:
    """Poll ``url`` until its ``status`` is final; returns the last body."""
    t0 = time.monotonic()
    while True:
        body = client.get(url).json()
        if body.get("status") in done:
            return body
        if time.monotonic() - t0 > timeout_s:
            raise AssertionError(f"{url} still {body.get('status')} after {timeout_s} s: {body}")
        time.sleep(0.2)


def fragcat_env(extra: dict | None = None) -> dict:
    """The environment of a ``fragcat`` subprocess: this one without any FRAGCAT_* setting, the
    checkout on PYTHONPATH, plus ``extra``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
    env["PYTHONPATH"] = str(REPO)
    env.update(extra or {})
    return env


FRAGCAT = [sys.executable, "-m", "services.api.cli"]


class Served:
    """A running ``fragcat serve``: ``base`` URL, ``proc``, its output file ``log``."""

    def __init__(self, base: str, proc: subprocess.Popen, log: Path) -> None:
        self.base, self.proc, self.log = base, proc, log

    def output(self) -> str:
        return self.log.read_text(errors="replace")


@contextlib.contextmanager
def serve_fragcat(workdir: Path, env: dict, args: list[str] = (), ready_timeout_s: float = 60.0,
                  attempts: int = 3):
    """Run ``fragcat serve --port P *args`` in ``workdir`` until the block ends (SIGINT, then kill).

    Ready when ``/health`` answers at all (200 or 503). A server that exits first because its port
    was taken meanwhile is restarted on a new port; any other early exit or no answer within
    ``ready_timeout_s`` fails with the server's output (stdout and stderr go to one file)."""
    import httpx

    workdir = Path(workdir)
    for attempt in range(attempts):
        port = free_port()
        log = workdir / f"fragcat-serve-{port}.log"
        fh = open(log, "w")  # noqa: SIM115 (closed below)
        proc = subprocess.Popen(FRAGCAT + ["serve", "--port", str(port), *args], cwd=workdir, env=env,
                                stdout=fh, stderr=subprocess.STDOUT)
        served = Served(f"http://127.0.0.1:{port}", proc, log)

        def answered(served=served):
            if served.proc.poll() is not None:
                return "exited"
            try:
                httpx.get(served.base + "/health", timeout=2)
                return "ready"
            except httpx.HTTPError:
                return None

        try:
            state = wait_until(answered, ready_timeout_s, f"fragcat serve on port {port} never answered "
                               "/health", interval_s=0.2, details=served.output)
        except BaseException:
            _stop(proc)
            fh.close()
            raise
        if state == "exited":
            fh.close()
            out = served.output()
            if "address already in use" in out.lower() and attempt + 1 < attempts:
                continue
            raise AssertionError(f"fragcat serve exited with {proc.returncode} before answering:\n"
                                 f"{out[-3000:]}")
        try:
            yield served
        finally:
            _stop(proc)
            fh.close()
        return


def _stop(proc: subprocess.Popen, timeout_s: float = 20.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def pytest_collection_modifyitems(config, items):
    """Every test in this directory needs PostgreSQL: mark it ``service`` (``-m "not service"``)."""
    here = Path(__file__).parent
    for item in items:
        if here in Path(str(item.fspath)).parents:
            item.add_marker(pytest.mark.service)


def asgi_post_scope(path: str, headers: list[tuple[bytes, bytes]]) -> dict:
    """The ASGI scope of a POST to ``path``, for tests that drive the app at the protocol level
    (to observe what happens while the body streams in or when the status line goes out)."""
    return {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": headers,
        "client": ("127.0.0.1", 1),
        "server": ("testserver", 80),
    }
