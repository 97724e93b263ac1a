"""``fragcat db upgrade`` from a non-editable install, the layout of the Docker image.

The image runs ``pip install .`` in ``/app``: the code lands in site-packages (no alembic.ini
next to it) and ``/app``, the working directory, holds alembic.ini and migrations/. The compose
``migrate`` service runs ``fragcat db upgrade`` there, against PostgreSQL in production mode; it
used to fail with "alembic.ini not found", so the API never started.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.services.conftest import alembic_config, create_database, drop_database

REPO = Path(__file__).resolve().parents[2]


def test_db_upgrade_from_installed_code_uses_the_working_directory(tmp_path, pg_server):
    """As the compose ``migrate`` service does it: production mode, PostgreSQL, an absolute blob
    directory; the schema must reach Alembic's head on a fresh PostgreSQL database."""
    from alembic.script import ScriptDirectory
    from sqlalchemy import create_engine, inspect
    from sqlalchemy import text as sql

    from services.catalog.models import Base

    site, app = tmp_path / "site", tmp_path / "app"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for pkg in ("services", "fragmodel"):
        shutil.copytree(REPO / pkg, site / pkg, ignore=ignore)
    app.mkdir()
    shutil.copy(REPO / "alembic.ini", app / "alembic.ini")
    shutil.copytree(REPO / "migrations", app / "migrations", ignore=ignore)
    host, port = pg_server
    name = create_database(host, port)
    url = f"postgresql+psycopg://postgres@{host}:{port}/{name}"
    env = {k: v for k, v in os.environ.items() if not k.startswith("FRAGCAT_") and k != "PYTHONPATH"}
    env |= {"FRAGCAT_PRODUCTION": "true", "FRAGCAT_DATABASE_URL": url,
            "FRAGCAT_BLOB_DIR": str(tmp_path / "blobs")}
    runner = tmp_path / "fragcat_installed.py"  # what the console script does, from site-packages
    runner.write_text(
        "import sys\n"
        f"sys.path[0] = {str(site)!r}\n"
        "import services.api.cli as cli\n"
        f"assert cli.__file__.startswith({str(site)!r}), cli.__file__\n"
        "sys.exit(cli.main(sys.argv[1:]))\n"
    )
    cmd = [sys.executable, str(runner), "db", "upgrade"]
    engine = create_engine(url)
    try:
        r = subprocess.run(cmd, cwd=app, env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        head = ScriptDirectory.from_config(alembic_config(url)).get_current_head()
        with engine.connect() as c:
            assert c.execute(sql("SELECT version_num FROM alembic_version")).scalar_one() == head
        assert set(Base.metadata.tables) <= set(inspect(engine).get_table_names())
        elsewhere = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
        assert elsewhere.returncode == 2 and "alembic.ini" in elsewhere.stderr, elsewhere.stderr
        assert len(elsewhere.stderr.strip().splitlines()) == 1 and "Traceback" not in elsewhere.stderr
    finally:
        engine.dispose()
        drop_database(host, port, name)


def test_compose_file_keeps_the_broker_and_the_order_right():
    """docker-compose.yml (not runnable here: no Docker daemon) read as data: Redis persists and
    never evicts, every long-lived service has a healthcheck, the API starts after a successful
    migration, production mode with an explicit blob volume."""
    yaml = pytest.importorskip("yaml")  # PyYAML comes with schemathesis (dev extra)

    services = yaml.safe_load((REPO / "docker-compose.yml").read_text())["services"]
    redis = " ".join(services["redis"]["command"])
    assert "--appendonly yes" in redis and "--maxmemory-policy noeviction" in redis, redis
    for name in ("postgres", "redis", "api"):
        assert "healthcheck" in services[name], f"{name} has no healthcheck"
    assert services["migrate"]["command"] == ["fragcat", "db", "upgrade"]
    deps = services["api"]["depends_on"]
    assert deps["migrate"]["condition"] == "service_completed_successfully"
    assert deps["postgres"]["condition"] == "service_healthy"
    env = services["api"]["environment"]
    assert env["FRAGCAT_PRODUCTION"] == "true" and env["FRAGCAT_DATABASE_URL"].startswith(
        "postgresql+psycopg://"
    )
    assert any(v.endswith(":" + env["FRAGCAT_BLOB_DIR"]) for v in services["api"]["volumes"])
    assert services["migrate"]["environment"] == env


def test_compose_file_runs_the_celery_topology():
    """The fleet in docker-compose.yml (read as data): the API only enqueues, one worker service
    per queue (so trajectories scale apart from the long aero jobs), a reaper, shared settings and
    blob volume, long grace periods for warm shutdowns, and workers after a successful migration."""
    yaml = pytest.importorskip("yaml")

    services = yaml.safe_load((REPO / "docker-compose.yml").read_text())["services"]
    env = services["api"]["environment"]
    assert env["FRAGCAT_JOB_RUNNER"] == "celery" and env["FRAGCAT_BROKER_URL"].startswith("redis://redis:")
    for name, queue in (("worker-trajectories", "trajectories"), ("worker-aero", "aero")):
        w = services[name]
        assert w["command"] == ["fragcat", "worker", "--queues", queue], w["command"]
        assert w["environment"] == env, f"{name} must read the same settings"
        assert "blobs:/data/blobs" in w["volumes"], f"{name} must see the blobs the API writes"
        assert w["depends_on"]["migrate"]["condition"] == "service_completed_successfully"
        assert w["depends_on"]["redis"]["condition"] == "service_healthy"
        assert "stop_grace_period" in w
    assert services["beat"]["command"] == ["fragcat", "beat"]
    assert services["beat"]["environment"] == env
    assert "ports" not in services["worker-trajectories"], "workers serve nothing"
