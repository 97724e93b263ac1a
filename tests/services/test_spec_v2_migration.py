"""Migration 0004 (stored ensemble specs -> the v2 tree, input hashes recomputed) on real PostgreSQL
(and on the embedded server's SQLite).

The v1 rows are the ones the pre-issue-11 service stored (``data/spec_v1_rows.json``, made by
``data/make_spec_v1_rows.py`` at 091282e): they are rebuilt in a database at revision 0003, with
the same fragment and coefficient table (same uploads, same hashes), then the database is
upgraded and the same requests are POSTed again, in the v1 and in the v2 body shape: both must
find the existing ensemble (200, same id, no new row, no new job). An extension after the
upgrade queues only the new members' range and re-runs no finished batch. Downgrade restores
the v1 specs and hashes exactly, and turns an ensemble created after the upgrade into v1 too.
"""

from __future__ import annotations

import base64
import copy
import json
import tempfile
import uuid
from pathlib import Path

import pytest
from alembic import command
from fastapi.testclient import TestClient
from sqlalchemy import func, select

from tests.services.conftest import (
    SETTINGS_FOR_TESTS,
    alembic_config,
    create_database,
    drop_database,
    wait_for,
)

DATA = json.loads((Path(__file__).parent / "data" / "spec_v1_rows.json").read_text())
PREVIOUS = DATA["alembic_revision"]


def _v2_body(row: dict, fragment_id: int, table_id: int | None) -> dict:
    """The v2 body of a fixture request, written out by hand (not by the codec's upgrade)."""
    b = copy.deepcopy(row["body"])
    sampling, options = b.pop("sampling", {}), b.pop("options", {})
    out = {"fragment_id": fragment_id, **{k: b[k] for k in ("n", "seed", "stop", "label") if k in b}}
    initial = dict(sampling.pop("initial", {}))
    if "omega_body_rad_s" in initial:
        initial["angular_velocity_body_rad_s"] = initial.pop("omega_body_rad_s")
    if initial:
        out["initial"] = initial
    out.update(sampling)
    for section in ("environment", "integrator"):
        if section in options:
            out[section] = options[section]
    output = {k: options[k] for k in ("drift_stations_m", "history_every") if k in options}
    if output:
        out["output"] = output
    aero = dict(b.get("aero") or {"kind": "table"})
    if "rate_damping" in options:
        aero["rate_damping"] = options["rate_damping"]
    if table_id is not None:
        out["aero_database_id"] = table_id
        if aero != {"kind": "table"}:
            out["aero"] = aero
    else:
        out["aero"] = aero
    return out


#: what today's app maps that revisions after 0003 add: jobs.hazard_study_id (0006), api_keys.is_admin
#: and the owner_key columns (0007); and 0007's audit_log table
TODAYS_COLUMNS = (
    ("jobs", "hazard_study_id", "INTEGER"),
    ("api_keys", "is_admin", "BOOLEAN NOT NULL DEFAULT false"),
    ("fragments", "owner_key", "VARCHAR(100)"),
    ("aero_databases", "owner_key", "VARCHAR(100)"),
    ("ensembles", "owner_key", "VARCHAR(100)"),
)


def _todays_columns(url: str, add: bool) -> None:
    """Add (or drop again) what today's app maps beyond revision 0003, so that it can write the
    fixture's rows on the old schema; dropped before the upgrade, which adds them for real."""
    from sqlalchemy import create_engine, text

    from services.catalog.models import Base

    engine = create_engine(url)
    audit = Base.metadata.tables["audit_log"]
    with engine.begin() as conn:
        for table, column, kind in TODAYS_COLUMNS:
            change = f"ADD COLUMN {column} {kind}" if add else f"DROP COLUMN {column}"
            conn.execute(text(f"ALTER TABLE {table} {change}"))
        (audit.create if add else audit.drop)(conn)
    engine.dispose()


@pytest.fixture(scope="module", params=["postgresql", "sqlite"])
def migrated(request, tmp_path_factory):
    """A database at revision 0003 holding the fixture's v1 rows (PostgreSQL, and the embedded
    server's SQLite), upgraded to head; yields a helper namespace."""
    from services.api.app import create_app
    from services.catalog.auth.service import create_key
    from services.catalog.db import dispose_engines, session_scope
    from services.catalog.ensembles.models import Ensemble
    from services.catalog.jobs.models import Job
    from services.catalog.settings import Settings

    if request.param == "postgresql":
        host, port = request.getfixturevalue("pg_server")
        name = create_database(host, port)
        url = f"postgresql+psycopg://postgres@{host}:{port}/{name}"
    else:
        name = None
        url = f"sqlite:///{tmp_path_factory.mktemp('spec-v2') / 'catalogue.sqlite3'}"
    cfg = alembic_config(url)
    app = None
    try:
        command.upgrade(cfg, PREVIOUS)
        # Today's app makes the fixture's fragment and table on the old schema: its rows map
        # columns of migrations 0006 and 0007, so they are there for these requests and dropped
        # again before the upgrade, which adds them for real (a reaper sweep in between logs a
        # warning and sweeps again).
        _todays_columns(url, add=True)
        with session_scope(url) as s:
            key = create_key(session=s, name=f"migration-{uuid.uuid4().hex[:6]}")
        settings = Settings(database_url=url, blob_dir=tempfile.mkdtemp(prefix="fragcat-blobs-"),
                            **{**SETTINGS_FOR_TESTS, "job_executor": "thread"})
        app = create_app(settings)
        client = TestClient(app, raise_server_exceptions=False, headers={"X-API-Key": key})
        client.__enter__()
        frag_data = DATA["fragment"]
        r = client.post("/fragments", data=frag_data["form"],
                        files={"mesh": ("v1-box.stl", base64.b64decode(frag_data["mesh_stl_base64"]),
                                        "model/stl")})
        assert r.status_code in (200, 201), r.text
        fragment = r.json()
        assert fragment["input_hash"] == frag_data["input_hash"], (
            "the fixture's fragment no longer hashes the same (model version or mesh hashing changed): "
            "the fixture rows cannot be found by any request; remake them with the old code"
        )
        r = client.post(f"/fragments/{fragment['id']}/aero-databases", json=DATA["table_request"])
        assert r.status_code == 202, r.text
        table = wait_for(client, r.json()["url"])
        assert table["status"] == "ready" and table["input_hash"] == DATA["table_input_hash"], table
        ids = {}
        with session_scope(url) as s:
            for row in DATA["rows"]:
                table_id = table["id"] if row["uses_table"] else None
                e = Ensemble(fragment_id=fragment["id"], aero_database_id=table_id,
                             spec=row["spec"], root_seed=row["root_seed"], n_requested=row["n_requested"],
                             n_done=row["n_requested"], status="done", input_hash=row["input_hash"],
                             compute_time_s=1.0)
                s.add(e)
                s.flush()
                ids[row["case"]] = e.id
                for j in row["batch_jobs"]:
                    s.add(Job(kind="ensemble_batch", input_hash=j["input_hash"], payload=j["payload"],
                              status="done", attempts=1, ensemble_id=e.id))
        _todays_columns(url, add=False)
        command.upgrade(cfg, "head")

        class M:
            pass

        m = M()
        m.url, m.cfg, m.client, m.app = url, cfg, client, app
        m.fragment, m.table, m.ids = fragment, table, ids

        def counts():
            with session_scope(url) as s:
                return (s.scalar(select(func.count()).select_from(Ensemble)),
                        s.scalar(select(func.count()).select_from(Job).where(Job.kind == "ensemble_batch")))

        def rows():
            with session_scope(url) as s:
                # the columns, not the model: after the downgrade the table lacks 0007's owner_key
                q = select(Ensemble.id, Ensemble.spec, Ensemble.input_hash)
                return {i: (copy.deepcopy(spec), digest) for i, spec, digest in s.execute(q)}

        def jobs(ensemble_id):
            with session_scope(url) as s:
                q = select(Job).where(Job.ensemble_id == ensemble_id).order_by(Job.id)
                return [(j.payload["start"], j.payload["stop"], j.input_hash, j.status, j.attempts)
                        for j in s.scalars(q)]

        m.counts, m.rows, m.jobs = counts, rows, jobs
        yield m
        client.__exit__(None, None, None)
    finally:
        if app is not None:
            app.state.runner.shutdown(wait=True)
        dispose_engines()
        if name is not None:
            drop_database(host, port, name)


def _hash(spec, fragment_hash, aero_hash):
    from services.catalog.hashing import ensemble_input_hash

    return ensemble_input_hash(fragment_hash=fragment_hash, aero_hash=aero_hash, tree=spec)


def test_the_fixture_hashes_reproduce_with_the_service_function():
    """The v1 rows were hashed by today's ensemble_input_hash on their v1 spec: so the migration
    can tell a reproducible hash and recompute it."""
    for row in DATA["rows"]:
        aero_hash = DATA["table_input_hash"] if row["uses_table"] else None
        assert _hash(row["spec"], DATA["fragment"]["input_hash"], aero_hash) == row["input_hash"], row["case"]


def test_upgrade_rewrites_specs_to_the_v2_tree_and_their_hashes(migrated):
    from fragmodel import schema

    stored = migrated.rows()
    for row in DATA["rows"]:
        spec, digest = stored[migrated.ids[row["case"]]]
        assert spec["version"] == 2 and "config" not in spec, (row["case"], spec)
        assert spec == schema.decode_ensemble(schema.upgrade(row["spec"])), row["case"]
        assert spec["initial"]["angular_velocity_body_rad_s"] == row["spec"]["initial"]["omega_body_rad_s"]
        assert spec["output"]["drift_stations_m"] == row["spec"]["config"]["drift_stations_m"]
        assert spec["aero"]["rate_damping"] == row["spec"]["config"]["rate_damping"]
        aero_hash = DATA["table_input_hash"] if row["uses_table"] else None
        assert digest != row["input_hash"], "the v2 tree hashes differently from the v1 spec"
        assert digest == _hash(spec, DATA["fragment"]["input_hash"], aero_hash), row["case"]
        # the batch jobs keep their identities (they ran; see the migration's docstring)
        assert [j[2] for j in migrated.jobs(migrated.ids[row["case"]])] == [
            j["input_hash"] for j in row["batch_jobs"]
        ]


@pytest.mark.parametrize("shape", ["v1", "v2"])
def test_resubmitting_the_old_request_finds_the_migrated_ensemble(migrated, shape):
    before = migrated.counts()
    for row in DATA["rows"]:
        table_id = migrated.table["id"] if row["uses_table"] else None
        if shape == "v1":
            body = {"fragment_id": migrated.fragment["id"], **row["body"]}
            if table_id is not None:
                body["aero_database_id"] = table_id
        else:
            body = _v2_body(row, migrated.fragment["id"], table_id)
        r = migrated.client.post("/ensembles", json=body)
        assert r.status_code == 200, (row["case"], shape, r.text)
        assert r.json()["id"] == migrated.ids[row["case"]], (row["case"], shape)
        if shape == "v1" and ("sampling" in body or "options" in body):
            assert r.headers.get("deprecation") == "true", (row["case"], r.headers)
        else:
            assert "deprecation" not in r.headers, (row["case"], r.headers)
    assert migrated.counts() == before, "no new ensemble and no new batch job"


def test_resubmitting_the_stored_spec_finds_the_ensemble(migrated):
    """The stored v2 tree (GET .../spec) is itself a valid body that finds its ensemble."""
    before = migrated.counts()
    for row in DATA["rows"]:
        got = migrated.client.get(f"/ensembles/{migrated.ids[row['case']]}").json()
        body = {k: v for k, v in got["spec"].items() if k != "version"}
        body["fragment_id"] = got["fragment_id"]
        if got["aero_database_id"] is not None:
            body["aero_database_id"] = got["aero_database_id"]
        r = migrated.client.post("/ensembles", json=body)
        assert r.status_code == 200 and r.json()["id"] == got["id"], (row["case"], r.text)
    assert migrated.counts() == before


def test_extension_after_the_upgrade_runs_only_the_new_members(migrated):
    eid = migrated.ids["none_defaults"]
    old_jobs = migrated.jobs(eid)
    r = migrated.client.post(f"/ensembles/{eid}/extend", json={"additional": 2})
    assert r.status_code == 202, r.text
    done = wait_for(migrated.client, r.json()["url"])
    assert done["status"] == "done" and done["n_requested"] == 5 and done["n_done"] == 5, done
    jobs = migrated.jobs(eid)
    assert jobs[: len(old_jobs)] == old_jobs, "the finished batches are untouched (not re-run)"
    new = jobs[len(old_jobs):]
    assert [(s, e) for s, e, *_ in new] == [(3, 5)], new
    members = migrated.client.get(f"/ensembles/{eid}/members").json()
    assert [m["member_index"] for m in members["data"]] == [3, 4], "only the new members were flown"
    from services.catalog.hashing import input_hash

    assert new[0][2] == input_hash("ensemble/batch", {"ensemble": done["input_hash"], "start": 3, "stop": 5})


def test_downgrade_restores_v1_and_upgrade_again(migrated):
    from services.catalog.db import dispose_engines

    r = migrated.client.post("/ensembles", json={
        "fragment_id": migrated.fragment["id"], "n": 2, "seed": 99, "stop": {"time_s": 0.005},
        "aero": {"kind": "constant_drag", "cd": 1.1, "reference_area_m2": 2e-4},
        "initial": {"angular_velocity_body_rad_s": [1.0, 2.0, 3.0]}, "output": {"history_every": 5},
    })
    assert r.status_code == 202, r.text
    born_v2 = wait_for(migrated.client, r.json()["url"])
    migrated.app.state.runner.shutdown(wait=True)
    dispose_engines()
    v2_rows = migrated.rows()
    command.downgrade(migrated.cfg, PREVIOUS)
    stored = migrated.rows()
    for row in DATA["rows"]:
        spec, digest = stored[migrated.ids[row["case"]]]
        assert spec == row["spec"], row["case"]  # n: of the creation (an extension changes n_requested)
        assert digest == row["input_hash"], row["case"]
    spec, digest = stored[born_v2["id"]]
    assert spec["version"] == 1 and spec["initial"]["omega_body_rad_s"] == [1.0, 2.0, 3.0]
    assert spec["config"]["history_every"] == 5 and spec["config"]["stops"]["time_s"] == 0.005
    assert digest == _hash(spec, migrated.fragment["input_hash"], None)
    command.upgrade(migrated.cfg, "head")
    assert migrated.rows() == v2_rows, "up-down-up gives back the same v2 rows"


def _migration_module():
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "migrations" / "versions" / "2026_12_20_spec_v2.py"
    spec = importlib.util.spec_from_file_location("spec_v2_migration", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_to_v1_inverts_the_upgrade_and_a_sparse_v1_spec_comes_back_with_defaults():
    m = _migration_module()
    for row in DATA["rows"]:
        assert m.to_v1(m.to_v2(row["spec"])) == row["spec"], row["case"]
    sparse = copy.deepcopy(DATA["rows"][1]["spec"])  # as stored before label and control existed
    del sparse["label"]
    del sparse["config"]["integrator"]["control"]
    back = m.to_v1(m.to_v2(sparse))
    assert back != sparse and back["label"] == "ensemble"
    full = DATA["rows"][1]["spec"]
    assert back["config"]["integrator"]["control"] == full["config"]["integrator"]["control"]
    del back["label"]
    del back["config"]["integrator"]["control"]
    assert back == sparse, "nothing else changes"
