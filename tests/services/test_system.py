"""Health, version, migrations up/down/up, 503 with the database down, auth configuration, 409s."""

from __future__ import annotations

import time

import pytest
from alembic import command
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, inspect

from services.api.app import create_app
from services.catalog.models import Base
from services.catalog.settings import Settings
from tests.services.conftest import (
    alembic_config,
    asgi_post_scope,
    create_database,
    drop_database,
    fragcat_env,
    serve_fragcat,
    wait_for,
)
from tests.services.meshes import box_stl


def test_health_and_version(anon):
    h = anon.get("/health")
    assert h.status_code == 200, h.text
    body = h.json()
    assert body["status"] == "ok" and body["database"]["ok"] and body["job_runner"]["ok"]
    v = anon.get("/version").json()
    assert v["database_dialect"] == "postgresql" and v["model_version"].startswith("fragmodel-")
    assert anon.get("/docs").status_code == 200
    assert "/ensembles/{ensemble_id}/extend" in anon.get("/openapi.json").json()["paths"]


def test_migrations_up_down_up_on_postgresql(pg_server):
    host, port = pg_server
    name = create_database(host, port)
    url = f"postgresql+psycopg://postgres@{host}:{port}/{name}"
    engine = create_engine(url)
    try:
        cfg = alembic_config(url)
        command.upgrade(cfg, "head")
        tables = set(inspect(engine).get_table_names())
        assert set(Base.metadata.tables) <= tables
        command.check(cfg)  # the models and the migrations agree (no pending autogenerate ops)
        command.downgrade(cfg, "base")
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
        command.upgrade(cfg, "head")
        assert set(Base.metadata.tables) <= set(inspect(engine).get_table_names())
    finally:
        engine.dispose()
        drop_database(host, port, name)


def test_database_down_is_503_not_500(tmp_path):
    settings = Settings(
        database_url="postgresql+psycopg://postgres@127.0.0.1:1/nowhere",
        blob_dir=str(tmp_path),
        job_executor="thread",
        reaper_interval_s=3600,
    )
    app = create_app(settings)
    with TestClient(app, raise_server_exceptions=False) as c:
        for method, url, kw in (
            ("get", "/fragments", {}),
            ("get", "/fragments/1", {}),
            ("get", "/ensembles/1/members", {}),
            ("get", "/catalogue/summary", {}),
            ("post", "/fragments", {"json": {"name": "x"}, "headers": {"X-API-Key": "k"}}),
        ):
            r = getattr(c, method)(url, **kw)
            assert r.status_code == 503, (url, r.status_code, r.text)
            assert r.json()["error"]["code"] == "database_unavailable"
        h = c.get("/health")
        assert h.status_code == 503 and h.json()["database"]["ok"] is False


def test_reads_can_require_a_key(settings, api_key):
    keyed = settings.model_copy(update={"require_api_key_for_reads": True})
    app = create_app(keyed, start_runner=False)
    with TestClient(app, raise_server_exceptions=False) as c:
        assert c.get("/fragments").status_code == 401
        assert c.get("/fragments", headers={"X-API-Key": api_key}).status_code == 200
        assert c.get("/health").status_code in (200, 503), "health stays open for probes"


def test_api_key_never_reaches_the_logs(database_url, api_key, tmp_path):
    """A real `fragcat serve` (uvicorn, access log on at --log-level debug) on the test database:
    requests with the valid key and a wrong key in X-API-Key; nothing the server wrote (access
    log, application log, stderr) may contain either key. The access lines must be there (else
    the check proves nothing)."""
    import httpx

    wrong = "fc_not_a_real_key_" + "x" * 30
    env = fragcat_env({
        "FRAGCAT_DATABASE_URL": database_url,
        "FRAGCAT_BLOB_DIR": str(tmp_path / "blobs"),
        "FRAGCAT_JOB_EXECUTOR": "thread",
        "FRAGCAT_JOB_WORKERS": "1",
    })
    with serve_fragcat(tmp_path, env, ["--log-level", "debug"]) as srv:
        good, bad = {"X-API-Key": api_key}, {"X-API-Key": wrong}
        assert httpx.get(srv.base + "/fragments", headers=good).status_code == 200
        r = httpx.post(srv.base + "/fragments", headers=good, json={"name": "x"})
        assert r.status_code == 422, r.text
        assert httpx.post(srv.base + "/fragments", headers=bad, json={"name": "x"}).status_code == 401
        assert httpx.get(srv.base + "/fragments/999999", headers=good).status_code == 404
        time.sleep(0.5)  # let the access log flush
        text = srv.output()
    assert text.count("/fragments") >= 4 and '"GET /fragments HTTP/1.1" 200' in text, (
        "the access log was not written, so this test could not see a leak:\n" + text[-2000:])
    for secret, what in ((api_key, "the valid key"), (wrong, "a wrong key")):
        assert secret not in text, f"{what} reached the server output"
        assert secret[10:30] not in text, f"part of {what} beyond its listed prefix reached the output"


def test_delete_referenced_fragment_is_409_unless_forced(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("ref.stl", box_stl((0.021, 0.017, 0.013)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800"},
    )
    fid = r.json()["id"]
    client.post(
        "/ensembles", json={"fragment_id": fid, "n": 2, "stop": {"time_s": 0.001}, "aero": {"kind": "none"}}
    )
    d = client.delete(f"/fragments/{fid}")
    assert d.status_code == 409 and "force" in d.json()["error"]["message"]
    assert client.delete(f"/fragments/{fid}", params={"force": "true"}).status_code == 204
    assert client.get(f"/fragments/{fid}").status_code == 404


def test_ensemble_on_a_table_that_is_not_ready_is_409(client, settings):
    from services.catalog.aero.models import AeroDatabase
    from services.catalog.db import session_scope

    r = client.post(
        "/fragments",
        files={"mesh": ("nr.stl", box_stl((0.023, 0.019, 0.011)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800"},
    )
    fid = r.json()["id"]
    with session_scope(settings.database_url_value) as s:  # a table still being computed
        row = AeroDatabase(
            fragment_id=fid,
            method="newtonian",
            parameters={},
            mach_list=[3.0],
            status="running",
            chunks_total=4,
            chunks_done=1,
            input_hash="not-ready-" + str(fid),
        )
        s.add(row)
        s.flush()
        aid = row.id
    r = client.post(
        "/ensembles",
        json={"fragment_id": fid, "aero_database_id": aid, "n": 3, "stop": {"horizontal_speed_m_s": 1000.0}},
    )
    assert r.status_code == 409 and "not ready" in r.json()["error"]["message"], r.text
    c = client.get(f"/fragments/{fid}/aero-databases/{aid}/coefficients")
    assert c.status_code == 409
    p = client.get(f"/fragments/{fid}/aero-databases/{aid}").json()
    assert p["progress"] == pytest.approx(0.25)


def test_unknown_routes_and_methods_use_the_error_body(anon):
    r = anon.get("/no/such/route")
    assert r.status_code == 404 and r.json()["error"]["code"] == "not_found"
    r = anon.put("/fragments")
    assert r.status_code == 405 and r.json()["error"]["code"] == "method_not_allowed"
    r = anon.get("/fragments/0")
    assert r.status_code == 422 and "fragment_id" in r.json()["error"]["message"]


def test_api_keys_are_stored_hashed(settings, api_key):
    import hashlib

    from sqlalchemy import select

    from services.catalog.auth.models import ApiKey
    from services.catalog.db import session_scope

    with session_scope(settings.database_url_value) as s:
        rows = s.scalars(select(ApiKey)).all()
    assert any(r.key_sha256 == hashlib.sha256(api_key.encode()).hexdigest() for r in rows)
    for r in rows:
        assert api_key not in (r.name, r.key_sha256, r.prefix), "the key itself is never stored"


@pytest.mark.parametrize(
    "method, path",
    [
        ("POST", "/fragments/1/aero-databases"),
        ("POST", "/ensembles"),
        ("POST", "/ensembles/1/extend"),
        ("PATCH", "/fragments/1"),
    ],
)
@pytest.mark.parametrize(
    "ctype, content",
    [
        (
            "multipart/form-data; boundary=x",
            b'--x\r\nContent-Disposition: form-data; name="n"\r\n\r\n5\r\n--x--\r\n',
        ),
        ("application/x-www-form-urlencoded", b"n=5"),  # curl -d without -H 'content-type: ...'
        ("text/plain", b'{"n": 5}'),
    ],
)
def test_json_endpoints_refuse_other_content_types_with_415(client, method, path, ctype, content):
    """A form or text body on a JSON endpoint is 415 naming the expected type (it was a 422
    'Input should be a valid dictionary', whatever the ids)."""
    r = client.request(method, path, content=content, headers={"content-type": ctype})
    assert r.status_code == 415, r.text
    err = r.json()["error"]
    assert err["code"] == "unsupported_media_type" and "application/json" in err["message"], err


def test_delete_table_and_ensemble_so_a_fragment_can_be_deleted_without_force(client, anon, settings):
    """The 409 says 'delete those first': both can be deleted, a used table only with force."""
    from sqlalchemy import func, select

    from services.catalog.db import session_scope
    from services.catalog.jobs.models import Job

    r = client.post(
        "/fragments",
        files={"mesh": ("del.stl", box_stl((0.025, 0.015, 0.012)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800"},
    )
    fid = r.json()["id"]
    aero = client.post(f"/fragments/{fid}/aero-databases", json={"mach": [3.0], "step_deg": 30.0}).json()
    assert wait_for(client, aero["url"])["status"] == "ready"
    body = {"fragment_id": fid, "aero_database_id": aero["id"], "n": 2, "stop": {"time_s": 0.001}}
    on_table = client.post("/ensembles", json=body).json()
    analytic = client.post(
        "/ensembles", json={"fragment_id": fid, "n": 2, "stop": {"time_s": 0.001}, "aero": {"kind": "none"}}
    ).json()
    for e in (on_table, analytic):
        assert wait_for(client, e["url"])["status"] == "done"
    assert anon.delete(f"/ensembles/{analytic['id']}").status_code == 401
    assert client.delete(f"/ensembles/{analytic['id']}").status_code == 204
    assert client.get(analytic["url"]).status_code == 404
    assert client.get(analytic["members_url"]).status_code == 404
    assert client.delete(f"/ensembles/{analytic['id']}").status_code == 404
    used = client.delete(aero["url"])
    assert used.status_code == 409 and f"({on_table['id']})" in used.json()["error"]["message"], used.text
    assert client.delete(f"/fragments/{fid + 10_000}/aero-databases/{aero['id']}").status_code == 404
    assert client.delete(aero["url"], params={"force": "true"}).status_code == 204
    assert client.get(aero["url"]).status_code == 404 and client.get(on_table["url"]).status_code == 404
    with session_scope(settings.database_url_value) as s:
        left = s.scalar(
            select(func.count())
            .select_from(Job)
            .where(
                Job.ensemble_id.in_([on_table["id"], analytic["id"]]) | (Job.aero_database_id == aero["id"])
            )
        )
    assert left == 0, f"{left} jobs of deleted resources remain"
    assert client.delete(f"/fragments/{fid}").status_code == 204  # nothing uses it any more


def test_a_write_is_committed_before_its_response_is_sent(app, api_key, settings):
    """At the moment the status line goes out, another connection already sees the new row
    (the session used to commit after the response, so a 201 could precede the commit)."""
    import asyncio
    import json
    import uuid

    from sqlalchemy import func, select

    from services.catalog.db import session_scope
    from services.catalog.fragments.models import Fragment

    name = f"commit-{uuid.uuid4().hex[:8]}"
    body = json.dumps(
        {"name": name, "mass_kg": 0.01, "inertia_kg_m2": [[2e-7, 0, 0], [0, 2e-7, 0], [0, 0, 1e-7]]}
    )
    seen: dict = {}

    def committed_rows() -> int:
        with session_scope(settings.database_url_value) as s:
            return s.scalar(select(func.count()).select_from(Fragment).where(Fragment.name == name))

    async def receive():
        return {"type": "http.request", "body": body.encode(), "more_body": False}

    async def send(message):
        if message["type"] == "http.response.start":
            seen["status"], seen["rows"] = message["status"], committed_rows()

    headers = [(b"content-type", b"application/json"), (b"x-api-key", api_key.encode())]
    scope = asgi_post_scope("/fragments", headers)
    asyncio.run(app(scope, receive, send))
    assert seen == {"status": 201, "rows": 1}, f"response sent before the commit: {seen}"
