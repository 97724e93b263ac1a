"""Issue 9 items 5, 9 and 10 (configuration): what `fragcat` does with the URLs and directories
people actually write. Each command runs as a real subprocess, as a user would run it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.services.conftest import create_database, drop_database

REPO = Path(__file__).resolve().parents[2]
FRAGCAT = [sys.executable, "-m", "services.api.cli"]


def _run(args, env_over: dict, cwd, timeout=120) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_")}
    env.update(env_over)
    env["PYTHONPATH"] = str(REPO)
    return subprocess.run(FRAGCAT + args, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def _one_line_error(p: subprocess.CompletedProcess) -> str:
    assert p.returncode == 2, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr, p.stderr[-2000:]
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, f"one line expected, got {len(lines)}:\n{p.stderr[-2000:]}"
    return lines[0]


def test_postgresql_url_without_driver_suffix_is_psycopg3(pg_server, tmp_path):
    """`postgresql://` (the form most people write) made SQLAlchemy load psycopg2, which is not
    installed: a 38-line traceback from `db upgrade`. It now means psycopg 3."""
    from services.catalog.settings import Settings

    host, port = pg_server
    s = Settings(database_url="postgresql://u:p@h:5432/db", blob_dir="/srv/blobs")
    assert s.database_url_value == "postgresql+psycopg://u:p@h:5432/db"
    assert Settings(database_url="postgres://h/db", blob_dir="/b").database_url_value.startswith(
        "postgresql+psycopg://"
    )
    name = create_database(host, port)
    try:
        env = {
            "FRAGCAT_DATABASE_URL": f"postgresql://postgres@{host}:{port}/{name}",
            "FRAGCAT_BLOB_DIR": str(tmp_path / "blobs"),
        }
        p = _run(["db", "upgrade"], env, tmp_path)
        assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr[-3000:]
        assert "database at revision head" in p.stderr
        p = _run(["apikey", "create", "--name", "url-test"], env, tmp_path)
        assert p.returncode == 0 and len(p.stdout.strip()) > 20, p.stderr[-2000:]
    finally:
        drop_database(host, port, name)


def test_a_driver_that_is_not_installed_is_one_line(tmp_path):
    env = {
        "FRAGCAT_DATABASE_URL": "postgresql+psycopg2://postgres@127.0.0.1:5432/x",
        "FRAGCAT_BLOB_DIR": "/b",
    }
    for cmd in (["db", "upgrade"], ["serve", "--port", "1"]):
        line = _one_line_error(_run(cmd, env, tmp_path))
        assert "psycopg2" in line and "postgresql+psycopg://" in line, line
        assert "Value error" not in line, "pydantic's prefix is noise for a user"


def test_a_relative_blob_dir_is_refused_with_postgresql(tmp_path):
    """Blobs under ./var/fragcat/blobs of whatever directory the server started in: started from
    another directory, every mesh/table/ensemble read was a 500 blob_missing."""
    url = "postgresql+psycopg://postgres@127.0.0.1:5432/whatever"
    for env in ({"FRAGCAT_DATABASE_URL": url}, {"FRAGCAT_DATABASE_URL": url, "FRAGCAT_BLOB_DIR": "blobs"}):
        line = _one_line_error(_run(["serve", "--port", "1"], env, tmp_path))
        assert "FRAGCAT_BLOB_DIR must be an absolute directory" in line, line
        assert "serving on" not in line
    from services.catalog.settings import Settings

    assert Settings(database_url=url, blob_dir="s3://bucket/prefix").blob_location == "s3://bucket/prefix"
    assert Settings().blob_location.endswith("blobs"), "SQLite (embedded) keeps its relative default"


def test_an_unavailable_job_runner_is_refused_before_serving_on(tmp_path):
    """FRAGCAT_JOB_RUNNER=celery printed "serving on ..." and then failed: the runner is now made
    (and refused: the Celery runner needs PostgreSQL, this is the embedded SQLite default)
    before anything is announced."""
    env = {"FRAGCAT_JOB_RUNNER": "celery", "FRAGCAT_DATA_DIR": str(tmp_path / "data")}
    p = _run(["serve", "--port", "1"], env, tmp_path, timeout=60)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "serving on" not in p.stderr, p.stderr[-2000:]
    assert "celery" in p.stderr.lower(), p.stderr[-2000:]


@pytest.mark.parametrize("cmd", [["db", "upgrade"], ["apikey", "list"]])
def test_database_down_is_one_line(tmp_path, cmd):
    env = {
        "FRAGCAT_DATABASE_URL": "postgresql://postgres@127.0.0.1:1/nowhere",
        "FRAGCAT_BLOB_DIR": str(tmp_path),
    }
    line = _one_line_error(_run(cmd, env, tmp_path))
    assert "database unavailable" in line, line
