"""`fragcat apikey create/list/revoke` and `fragcat db upgrade/downgrade` as an operator runs
them (subprocesses on a real PostgreSQL database), and what a revoked key gets from the API."""

from __future__ import annotations

import json
import subprocess
import uuid

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, inspect
from sqlalchemy import text as sql

from services.catalog.models import Base
from tests.services.conftest import FRAGCAT, REPO, create_database, drop_database, fragcat_env


def _fragcat(args, database_url, tmp_path):
    env = fragcat_env({"FRAGCAT_DATABASE_URL": database_url, "FRAGCAT_BLOB_DIR": str(tmp_path / "blobs")})
    return subprocess.run(FRAGCAT + args, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)


def _listed(database_url, tmp_path) -> dict:
    r = _fragcat(["apikey", "list", "--json"], database_url, tmp_path)
    assert r.returncode == 0, r.stderr
    return {k["name"]: k for k in json.loads(r.stdout)}, r.stdout


def test_apikey_create_list_revoke_and_a_revoked_key_is_401(app, database_url, tmp_path):
    name = f"ops-{uuid.uuid4().hex[:8]}"
    made = _fragcat(["apikey", "create", "--name", name, "--json"], database_url, tmp_path)
    assert made.returncode == 0, made.stderr
    key = json.loads(made.stdout)["key"]
    keys, raw = _listed(database_url, tmp_path)
    assert keys[name]["prefix"] == key[:10] and keys[name]["revoked"] is False, keys[name]
    assert key not in raw, "list shows names and prefixes, never a key"
    again = _fragcat(["apikey", "create", "--name", name], database_url, tmp_path)
    assert again.returncode == 2 and "already exists" in again.stderr, again.stderr

    write = {"name": "no mass properties"}  # authenticated: 422 (bad body); unauthenticated: 401
    with TestClient(app, raise_server_exceptions=False) as c:
        assert c.post("/fragments", json=write, headers={"X-API-Key": key}).status_code == 422
        revoked = _fragcat(["apikey", "revoke", "--name", name], database_url, tmp_path)
        assert revoked.returncode == 0, revoked.stderr
        r = c.post("/fragments", json=write, headers={"X-API-Key": key})
        assert r.status_code == 401, r.text
        assert "revoked" in r.json()["error"]["message"] and r.headers["www-authenticate"] == "X-API-Key"
    keys, _ = _listed(database_url, tmp_path)
    assert keys[name]["revoked"] is True
    unknown = _fragcat(["apikey", "revoke", "--name", name + "-nobody"], database_url, tmp_path)
    assert unknown.returncode == 2 and "no API key named" in unknown.stderr, unknown.stderr
    assert len(unknown.stderr.strip().splitlines()) == 1 and "Traceback" not in unknown.stderr


@pytest.mark.slow
def test_db_downgrade_to_base_and_upgrade_again(pg_server, tmp_path):
    host, port = pg_server
    name = create_database(host, port)
    url = f"postgresql+psycopg://postgres@{host}:{port}/{name}"
    engine = create_engine(url)
    try:
        assert _fragcat(["db", "upgrade"], url, tmp_path).returncode == 0
        with engine.connect() as c:
            head = c.execute(sql("SELECT version_num FROM alembic_version")).scalar_one()
        assert set(Base.metadata.tables) <= set(inspect(engine).get_table_names())
        step = _fragcat(["db", "downgrade", "--revision", "-1"], url, tmp_path)
        assert step.returncode == 0, step.stderr
        with engine.connect() as c:
            assert c.execute(sql("SELECT version_num FROM alembic_version")).scalar_one() != head
        down = _fragcat(["db", "downgrade", "--revision", "base"], url, tmp_path)
        assert down.returncode == 0, down.stderr
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}, "base has no catalogue table"
        no_schema = _fragcat(["apikey", "list"], url, tmp_path)
        assert no_schema.returncode == 2 and "fragcat db upgrade" in no_schema.stderr, no_schema.stderr
        up = _fragcat(["db", "upgrade"], url, tmp_path)
        assert up.returncode == 0, up.stderr
        with engine.connect() as c:
            assert c.execute(sql("SELECT version_num FROM alembic_version")).scalar_one() == head
        assert set(Base.metadata.tables) <= set(inspect(engine).get_table_names())
        assert _fragcat(["apikey", "create", "--name", "after-upgrade"], url, tmp_path).returncode == 0
    finally:
        engine.dispose()
        drop_database(host, port, name)
