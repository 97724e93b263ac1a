"""Issue 9 item 5: a server whose blob store is not the one the catalogue was written to (a
relative FRAGCAT_BLOB_DIR resolved from another directory) says so: /health is 503 naming the
missing blob and the location, and a read answers 503 ``blob_missing`` once-logged, not an opaque 500."""

from __future__ import annotations

import logging

import pytest
from fastapi.testclient import TestClient

from tests.services.meshes import box_stl


@pytest.fixture(scope="module")
def mesh_fragment(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("blob-box.stl", box_stl((0.021, 0.013, 0.008)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "blob-box"},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


@pytest.fixture
def elsewhere(settings, tmp_path):
    """The same catalogue served with another (empty) blob directory."""
    from services.api.app import create_app

    moved = settings.model_copy(update={"blob_dir": str(tmp_path / "elsewhere")})
    app = create_app(moved, start_runner=False)
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c, str((tmp_path / "elsewhere").resolve())


def test_health_checks_that_a_known_blob_is_readable(client, mesh_fragment, elsewhere):
    ok = client.get("/health").json()
    assert ok["blob_store"]["ok"] is True and ok["blob_store"]["known_blobs_checked"] >= 1, ok
    c, location = elsewhere
    r = c.get("/health")
    assert r.status_code == 503, r.text
    b = r.json()["blob_store"]
    assert b["ok"] is False and b["location"] == location, b
    assert "missing from" in b["error"] and "FRAGCAT_BLOB_DIR" in b["error"], b


def test_a_missing_blob_is_a_clear_503_logged_once(mesh_fragment, elsewhere, caplog):
    c, location = elsewhere
    url = f"/fragments/{mesh_fragment['id']}/mesh"
    with caplog.at_level(logging.ERROR, logger="fragcat.api"):
        answers = [c.get(url) for _ in range(3)]
    for r in answers:
        assert r.status_code == 503, r.text
        err = r.json()["error"]
        assert err["code"] == "blob_missing", err
        assert err["details"] == [{"sha256": mesh_fragment["mesh_sha256"], "location": location}], err
        assert location in err["message"] and mesh_fragment["mesh_sha256"] in err["message"]
    logged = [rec for rec in caplog.records if "missing from the blob store" in rec.getMessage()]
    assert len(logged) == 1, [rec.getMessage() for rec in caplog.records]
    assert not any(rec.exc_info for rec in caplog.records), "no traceback for a known server fault"
