"""Ownership and the audit log (issue 25, item 10): the security probe found that any key could
rename or force-delete another key's fragments with their tables and ensembles, and that nothing
recorded which key did what.

Now every fragment, table, ensemble and hazard study records the key that created it; renaming or
deleting another key's data answers 403 (nothing changes) unless the key is an admin key; every
write request (refused ones included) is in the audit log with its key, status and the created
resource, and ``fragcat audit`` shows it. Real PostgreSQL, the shared test app.
"""

from __future__ import annotations

import json
import subprocess
import uuid

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import select

from tests.services.conftest import FRAGCAT, REPO, fragcat_env, wait_for

pytestmark = pytest.mark.filterwarnings("ignore::fragmodel.aero.table.MachClampWarning")


def _key(settings, admin: bool = False) -> tuple[str, str]:
    from services.catalog.auth.service import create_key
    from services.catalog.db import session_scope

    name = f"{'admin' if admin else 'user'}-{uuid.uuid4().hex[:8]}"
    with session_scope(settings.database_url_value) as session:
        return name, create_key(session=session, name=name, admin=admin)


@pytest.fixture(scope="module")
def three(app, client, settings):
    """Clients of two ordinary keys (alice, bob) and of an admin key, with their key names.

    Not entered as context managers: leaving one would run the shared app's shutdown (its job
    runner stops for every later test); the session's ``client`` fixture started the app."""
    out = {}
    for who, admin in (("alice", False), ("bob", False), ("admin", True)):
        name, key = _key(settings, admin)
        out[who] = (name, TestClient(app, raise_server_exceptions=False, headers={"X-API-Key": key}))
    return out


def _fragment(client, example_mesh_bytes, name: str) -> dict:
    """A new fragment of this client's key: a density of its own, so that no other test's
    fragment (the same mesh, unit and density) is found instead."""
    density = 7700 + uuid.uuid4().int % 200_000 / 1000
    r = client.post(
        "/fragments",
        files={"mesh": ("f.stl", example_mesh_bytes, "application/octet-stream")},
        data={"length_unit": "mm", "density_kg_m3": repr(density), "name": name},
    )
    assert r.status_code == 201, r.text
    return r.json()


def _audit(settings, **where) -> list:
    from services.catalog.auth.models import AuditEntry
    from services.catalog.db import session_scope

    with session_scope(settings.database_url_value) as session:
        q = select(AuditEntry).order_by(AuditEntry.id)
        for k, v in where.items():
            q = q.where(getattr(AuditEntry, k) == v)
        return [(e.key_name, e.method, e.path, e.status_code, e.location) for e in session.scalars(q)]


def test_another_keys_fragment_table_and_ensemble_are_not_yours(three, settings, example_mesh_bytes):
    alice_name, alice = three["alice"]
    bob_name, bob = three["bob"]
    frag = _fragment(alice, example_mesh_bytes, f"owned-{uuid.uuid4().hex[:6]}")
    fid = frag["id"]
    r = alice.post(f"/fragments/{fid}/aero-databases", json={"mach": [3.0], "step_deg": 30.0})
    assert r.status_code in (200, 202), r.text
    table = wait_for(alice, r.json()["url"])
    assert table["status"] == "ready", table
    r = alice.post("/ensembles", json={"fragment_id": fid, "aero_database_id": table["id"], "n": 2, "seed": 1,
                                       "stop": {"horizontal_speed_m_s": 2000.0}})
    assert r.status_code in (200, 202), r.text
    ens = r.json()

    # bob may read and fly alice's fragment, but not rename or delete her data
    refused = [
        bob.patch(f"/fragments/{fid}", json={"name": "bob was here"}),
        bob.delete(f"/fragments/{fid}?force=true"),
        bob.delete(f"/fragments/{fid}/aero-databases/{table['id']}?force=true"),
        bob.delete(f"/ensembles/{ens['id']}"),
    ]
    for r in refused:
        assert r.status_code == 403, r.text
        err = r.json()["error"]
        assert err["code"] == "forbidden" and alice_name in err["message"] and "admin key" in err["message"]
    assert bob.get(f"/fragments/{fid}").json()["name"] == frag["name"]
    assert bob.get(f"/ensembles/{ens['id']}").status_code == 200
    assert bob.get(f"/fragments/{fid}/aero-databases/{table['id']}").status_code == 200

    # the owner may; so may an admin key
    assert alice.patch(f"/fragments/{fid}", json={"name": frag["name"] + "-renamed"}).status_code == 200
    assert alice.delete(f"/ensembles/{ens['id']}").status_code == 204
    _, admin = three["admin"]
    assert admin.delete(f"/fragments/{fid}?force=true").status_code == 204
    assert bob.get(f"/fragments/{fid}").status_code == 404

    # the audit log has who did what: the creation with its location, bob's refusals, the deletes
    log = _audit(settings, path=f"/fragments/{fid}")
    assert (bob_name, "PATCH", f"/fragments/{fid}", 403, None) in log
    assert (bob_name, "DELETE", f"/fragments/{fid}", 403, None) in log
    assert (three["admin"][0], "DELETE", f"/fragments/{fid}", 204, None) in log
    created = _audit(settings, key_name=alice_name, method="POST", path="/fragments")
    assert created and created[0][3] == 201 and created[0][4] == f"/fragments/{fid}", created


def test_a_hazard_study_is_deleted_by_its_owner_only(three):
    from tests.services.test_hazard_studies import _tree

    _, alice = three["alice"]
    _, bob = three["bob"]
    r = alice.post("/hazard-studies", json=_tree(20, 424242))
    assert r.status_code in (200, 202), r.text
    url = r.json()["url"]
    assert bob.delete(url).status_code == 403
    assert bob.get(url).status_code == 200
    assert alice.delete(url).status_code == 204
    assert bob.get(url).status_code == 404


def test_requests_without_a_valid_key_are_audited_too(anon, settings):
    r = anon.post("/fragments", json={"name": "anonymous"})
    assert r.status_code == 401
    assert (None, "POST", "/fragments", 401, None) in _audit(settings, method="POST", path="/fragments")


def test_data_from_before_ownership_needs_an_admin_key(three, settings, example_mesh_bytes):
    from services.catalog.db import session_scope
    from services.catalog.fragments.models import Fragment

    _, alice = three["alice"]
    frag = _fragment(alice, example_mesh_bytes, f"legacy-{uuid.uuid4().hex[:6]}")
    with session_scope(settings.database_url_value) as session:  # as migration 0007 left old rows
        session.get(Fragment, frag["id"]).owner_key = None
    r = alice.delete(f"/fragments/{frag['id']}")
    assert r.status_code == 403 and "stored before ownership" in r.json()["error"]["message"]
    assert three["admin"][1].delete(f"/fragments/{frag['id']}").status_code == 204


def test_fragcat_audit_and_apikey_admin(three, settings, database_url, tmp_path):
    env = fragcat_env({"FRAGCAT_DATABASE_URL": database_url, "FRAGCAT_BLOB_DIR": str(tmp_path / "blobs")})

    def fragcat(*args):
        return subprocess.run(FRAGCAT + list(args), cwd=REPO, env=env, capture_output=True, text=True,
                              timeout=120)

    bob_name, bob = three["bob"]
    bob.post("/fragments", json={"name": "no mass properties"})  # a 422, audited with bob's name
    r = fragcat("audit", "--key", bob_name, "--json")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert rows and all(row["key"] == bob_name for row in rows)
    assert {"method": "POST", "path": "/fragments", "status": 422} in [
        {k: row[k] for k in ("method", "path", "status")} for row in rows
    ]
    human = fragcat("audit", "--key", bob_name, "--limit", "1")
    assert human.returncode == 0 and bob_name in human.stdout and len(human.stdout.splitlines()) == 1

    assert fragcat("apikey", "admin", "--name", bob_name).returncode == 0
    keys = {k["name"]: k for k in json.loads(fragcat("apikey", "list", "--json").stdout)}
    assert keys[bob_name]["admin"] is True and keys[three["alice"][0]]["admin"] is False
    assert fragcat("apikey", "admin", "--name", bob_name, "--remove").returncode == 0
    keys = {k["name"]: k for k in json.loads(fragcat("apikey", "list", "--json").stdout)}
    assert keys[bob_name]["admin"] is False
    missing = fragcat("apikey", "admin", "--name", "nobody-" + uuid.uuid4().hex)
    assert missing.returncode == 2 and "no API key named" in missing.stderr
