"""The embedded SQLite path under concurrency: the job machinery's read-modify-write transactions
(lock the parent row, read a counter, add to it) must not lose updates there either.

SQLite ignores ``SELECT ... FOR UPDATE`` and Python's sqlite3 module used to run a transaction's
first SELECT outside any transaction, so two workers read the same ``n_done`` and one batch's
increment was lost: an embedded ensemble stuck "running" at 800 of 1000 members with every job
done. These tests run against a SQLite file migrated by Alembic (the embedded default), not
PostgreSQL, because that is the path under test.
"""

from __future__ import annotations

import threading
import time

import pytest
from sqlalchemy import select

from tests.services.conftest import asgi_post_scope

pytestmark = pytest.mark.slow


@pytest.fixture
def sqlite_settings(tmp_path):
    from alembic import command

    from services.api.cli import alembic_config
    from services.catalog.settings import Settings

    settings = Settings(
        data_dir=tmp_path,
        job_executor="thread",
        job_workers=2,
        reaper_interval_s=0.5,
        ensemble_batch_size=2,
        max_ensemble_members=100,
    )
    command.upgrade(alembic_config(settings.database_url_value), "head")
    yield settings
    from services.catalog.db import dispose_engines

    dispose_engines()


def test_locked_counter_increments_are_not_lost(sqlite_settings):
    """Four threads x 10 'lock row, read, sleep, write' transactions: the counter ends at 40."""
    from services.catalog.db import session_factory
    from services.catalog.jobs.models import Job

    sessions = session_factory(sqlite_settings.database_url_value)
    with sessions.begin() as session:
        session.add(Job(kind="ensemble_batch", input_hash="c" * 64, payload={}, status="done", attempts=0))
    errors: list[BaseException] = []

    def bump():
        try:
            for _ in range(10):
                with sessions.begin() as session:
                    job = session.scalar(select(Job).where(Job.input_hash == "c" * 64).with_for_update())
                    seen = job.attempts
                    time.sleep(0.002)  # widen the read-modify-write window
                    job.attempts = seen + 1
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=bump) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors, errors
    with sessions() as session:
        final = session.scalar(select(Job.attempts).where(Job.input_hash == "c" * 64))
    assert final == 40, f"{40 - final} of 40 increments lost: SQLite transactions do not serialise"


def test_embedded_ensemble_of_many_batches_finishes(sqlite_settings):
    """15 batches on 2 concurrent workers: every member counted, the ensemble reaches 'done'."""
    from services.catalog.blobs.store import BlobStore, make_backend
    from services.catalog.db import session_factory
    from services.catalog.ensembles import creation as ensembles
    from services.catalog.ensembles.models import Ensemble, TrajectoryMember
    from services.catalog.fragments import service as fragments
    from services.catalog.jobs.runner import LocalJobRunner

    s = sqlite_settings
    sessions = session_factory(s.database_url_value)
    blobs = BlobStore(make_backend(s.blob_location))
    with sessions.begin() as session:
        frag, _ = fragments.create_from_mass_properties(
            session=session,
            fragment_in=fragments.MassPropertiesInput(
                name="sq",
                mass_kg=0.045,
                inertia_kg_m2=[[4e-6, 0, 0], [0, 3e-6, 0], [0, 0, 2e-6]],
                center_of_mass_m=[0, 0, 0],
            ),
        )
        ens, _, job_ids = ensembles.create_ensemble(
            session=session,
            blobs=blobs,
            fragment_id=frag.id,
            aero_database_id=None,
            tree={
                "n": 30,
                "seed": 4,
                "stop": {"horizontal_speed_m_s": 2000.0},
                "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
                "label": "sq",
            },
            max_members=s.max_ensemble_members,
            batch_size=s.ensemble_batch_size,
        )
        ensemble_id = ens.id
    assert len(job_ids) == 15
    runner = LocalJobRunner(s)
    runner.start()
    try:
        for job_id in job_ids:
            runner.submit(job_id)
        t0 = time.monotonic()
        while True:
            with sessions() as session:
                row = session.get(Ensemble, ensemble_id)
                members = len(
                    session.scalars(
                        select(TrajectoryMember.id).where(TrajectoryMember.ensemble_id == ensemble_id)
                    ).all()
                )
            if row.status in ("done", "failed") or (members == 30 and runner.health()["in_flight"] == 0):
                break
            assert time.monotonic() - t0 < 60, (row.status, row.n_done, members)
            time.sleep(0.1)
    finally:
        runner.shutdown(wait=True)
    assert members == 30
    assert (row.status, row.n_done) == ("done", 30), (
        f"every member stored but the ensemble says {row.status} with n_done={row.n_done}: "
        "a batch's n_done increment was lost"
    )


def test_a_slow_upload_does_not_hold_the_write_lock(sqlite_settings):
    """While a mesh upload streams in, the job workers can still write (every SQLite transaction
    takes the write lock, and the key check's transaction used to stay open across the upload)."""
    import asyncio
    import sqlite3

    from services.api.app import create_app
    from services.catalog.auth.service import create_key
    from services.catalog.db import session_scope
    from tests.services.meshes import box_stl

    url = sqlite_settings.database_url_value
    with session_scope(url) as session:
        key = create_key(session=session, name="slow")
    app = create_app(sqlite_settings, start_runner=False)
    b = b"fragcatboundary"
    body = (
        b"--" + b + b'\r\nContent-Disposition: form-data; name="length_unit"\r\n\r\nm\r\n'
        b"--" + b + b'\r\nContent-Disposition: form-data; name="density_kg_m3"\r\n\r\n7800\r\n'
        b"--" + b + b'\r\nContent-Disposition: form-data; name="mesh"; filename="slow.stl"\r\n'
        b"Content-Type: model/stl\r\n\r\n" + box_stl((0.02, 0.015, 0.01)) + b"\r\n--" + b + b"--\r\n"
    )
    chunks = [body[: len(body) // 2], body[len(body) // 2 :]]
    seen: dict = {}

    def writer_can_lock() -> bool:
        conn = sqlite3.connect(url.removeprefix("sqlite:///"), timeout=0.2, isolation_level=None)
        try:
            conn.execute("BEGIN IMMEDIATE")
            conn.execute("ROLLBACK")
            return True
        except sqlite3.OperationalError:
            return False
        finally:
            conn.close()

    async def receive():
        if not chunks:
            return {"type": "http.disconnect"}
        if len(chunks) == 1:  # half the body is in: the upload is "in flight"
            seen["lock_free_mid_upload"] = writer_can_lock()
        part = chunks.pop(0)
        return {"type": "http.request", "body": part, "more_body": bool(chunks)}

    async def send(message):
        if message["type"] == "http.response.start":
            seen["status"] = message["status"]

    headers = [(b"content-type", b"multipart/form-data; boundary=" + b), (b"x-api-key", key.encode())]
    scope = asgi_post_scope("/fragments", headers)
    asyncio.run(app(scope, receive, send))
    assert seen == {"lock_free_mid_upload": True, "status": 201}, seen


def test_ids_of_deleted_rows_are_not_reused(sqlite_settings):
    """Delete the newest fragment, create another: it gets a new id (SQLite reused the old one,
    so a client holding /fragments/1 silently saw a different fragment)."""
    from services.catalog.db import session_factory
    from services.catalog.fragments import service as fragments

    sessions = session_factory(sqlite_settings.database_url_value)

    def create(mass: float) -> int:
        with sessions.begin() as session:
            row, created = fragments.create_from_mass_properties(
                session=session,
                fragment_in=fragments.MassPropertiesInput(
                    name=f"m{mass}",
                    mass_kg=mass,
                    inertia_kg_m2=[[4e-6, 0, 0], [0, 3e-6, 0], [0, 0, 2e-6]],
                    center_of_mass_m=[0, 0, 0],
                ),
            )
            assert created
            return row.id

    first = create(0.01)
    with sessions.begin() as session:
        fragments.delete_fragment(
            session=session, fragment=fragments.get_fragment(session=session, fragment_id=first)
        )
    assert create(0.02) != first


def test_autoincrement_migration_keeps_rows_and_constraints_up_down_up(tmp_path):
    """Migration 0002 rebuilds the SQLite tables: rows survive, CHECK and ON DELETE CASCADE stay,
    and it downgrades and upgrades again."""
    import sqlite3

    from alembic import command

    from services.api.cli import alembic_config

    path = tmp_path / "m.sqlite3"
    cfg = alembic_config(f"sqlite:///{path}")
    command.upgrade(cfg, "0001")
    with sqlite3.connect(path) as conn:
        conn.execute(
            "INSERT INTO fragments (id, name, source, input_hash, mass_kg, inertia_kg_m2, center_of_mass_m, "
            "repairs, principal_moment_1_kg_m2, principal_moment_2_kg_m2, principal_moment_3_kg_m2) "
            "VALUES (7, 'kept', 'mass_properties', 'h7', 0.05, '[]', '[0,0,0]', '[]', 3e-6, 2e-6, 1e-6)"
        )

    def schema() -> dict:
        with sqlite3.connect(path) as conn:
            return dict(conn.execute("SELECT name, sql FROM sqlite_master WHERE type = 'table'").fetchall())

    command.upgrade(cfg, "head")
    tables = schema()
    for name in ("fragments", "aero_databases", "ensembles", "trajectory_members", "jobs", "api_keys"):
        assert "AUTOINCREMENT" in tables[name], tables[name]
    assert "ON DELETE CASCADE" in tables["aero_databases"] and "CHECK (status IN" in tables["jobs"]
    with sqlite3.connect(path) as conn:
        assert conn.execute("SELECT name FROM fragments WHERE id = 7").fetchall() == [("kept",)]
    command.downgrade(cfg, "0001")
    assert "AUTOINCREMENT" not in schema()["fragments"]
    command.upgrade(cfg, "head")
    assert "AUTOINCREMENT" in schema()["fragments"]


def test_a_client_that_hangs_up_mid_upload_is_not_a_server_error(sqlite_settings, caplog):
    """An interrupted upload (the client disconnects while the multipart body streams in) used to
    escape the app as ClientDisconnect: a traceback in the server log ("Exception in ASGI
    application"), seen when `fragcat submit` was killed mid-upload. Now it is a 400 nobody reads,
    logged in one line, and nothing is stored."""
    import asyncio

    from services.api.app import create_app
    from services.catalog.auth.service import create_key
    from services.catalog.db import session_scope
    from services.catalog.fragments.models import Fragment
    from tests.services.meshes import box_stl

    url = sqlite_settings.database_url_value
    with session_scope(url) as session:
        key = create_key(session=session, name="gone")
    app = create_app(sqlite_settings, start_runner=False)
    b = b"fragcatboundary"
    body = (
        b"--" + b + b'\r\nContent-Disposition: form-data; name="length_unit"\r\n\r\nm\r\n'
        b"--" + b + b'\r\nContent-Disposition: form-data; name="mesh"; filename="gone.stl"\r\n'
        b"Content-Type: model/stl\r\n\r\n" + box_stl((0.02, 0.015, 0.01))
    )
    chunks = [body[: len(body) // 2]]
    seen: dict = {}

    async def receive():
        if not chunks:
            return {"type": "http.disconnect"}
        return {"type": "http.request", "body": chunks.pop(0), "more_body": True}

    async def send(message):
        if message["type"] == "http.response.start":
            seen["status"] = message["status"]

    headers = [(b"content-type", b"multipart/form-data; boundary=" + b), (b"x-api-key", key.encode())]
    asyncio.run(app(asgi_post_scope("/fragments", headers), receive, send))  # raised before the fix
    assert seen == {"status": 400}, seen
    with session_scope(url) as session:
        assert session.query(Fragment).count() == 0, "nothing half-written"
