"""Issue 25, items 1, 6 and 10 on ``/fragments``: unit slips refused (422 naming the field and the
likely unit) unless ``allow_implausible``; a face limit checked before any geometry runs (413); no
transaction open while the geometry runs; no blob left by a refused upload; one set of limits for
the JSON and the multipart bodies; the mesh upload's own operation ``POST /fragments:upload``."""

from __future__ import annotations

import uuid
from pathlib import Path

import psycopg
import pytest
import trimesh
from fastapi.testclient import TestClient
from sqlalchemy.engine import make_url

from tests.services.meshes import box_stl

STEEL = 7800.0
INERTIA = [[4e-6, 0, 0], [0, 3e-6, 0], [0, 0, 2e-6]]


def _upload(client, data: bytes, *, unit="mm", density=STEEL, path="/fragments:upload", filename="part.stl",
            **fields):
    form = {"length_unit": unit, "density_kg_m3": str(density), **{k: str(v) for k, v in fields.items()}}
    return client.post(path, files={"mesh": (filename, data, "application/octet-stream")}, data=form)


def _blob_files(settings) -> list[Path]:
    root = Path(settings.blob_location)
    return sorted(p for p in root.rglob("*") if p.is_file()) if root.exists() else []


def _fragment_count(client) -> int:
    return client.get("/fragments", params={"limit": 1}).json()["count"]


def _error(r, status=422) -> dict:
    assert r.status_code == status, r.text
    return r.json()["error"]


# ---------------------------------------------------------------- item 1: unit slips


PATHS = ["/fragments:upload", "/fragments"]  # the upload operation and its former address


@pytest.mark.parametrize("path", PATHS)
def test_a_mm_mesh_sent_as_metres_is_refused_naming_the_unit(client, settings, example_mesh_bytes, path):
    blobs, count = _blob_files(settings), _fragment_count(client)
    err = _error(_upload(client, example_mesh_bytes, unit="m", filename="example_fragment.stl", path=path))
    assert err["field"] == "length_unit", err
    assert "look like mm" in err["message"] and "44 m" in err["message"], err  # L = 44 m
    assert "allow_implausible" in err["message"], err
    assert _blob_files(settings) == blobs, "a refused upload must not leave its blob"
    assert _fragment_count(client) == count


@pytest.mark.parametrize("path", PATHS)
def test_a_density_in_g_cm3_is_refused_before_the_geometry(client, settings, example_mesh_bytes, monkeypatch,
                                                           path):
    import fragmodel.geometry

    def never(*a, **k):
        raise AssertionError("the density slip must be refused before the mesh is loaded")

    monkeypatch.setattr(fragmodel.geometry, "load_mesh_data", never)
    blobs = _blob_files(settings)
    err = _error(_upload(client, example_mesh_bytes, density=7.8, material="steel", path=path))
    assert err["field"] == "density_kg_m3" and "g/cm^3" in err["message"], err
    assert "7800 kg/m^3" in err["message"], err
    assert _blob_files(settings) == blobs


def test_allow_implausible_is_the_explicit_override(client, example_mesh_bytes):
    tag = "implausible" + uuid.uuid4().hex[:8]
    ids = []
    try:
        huge = _upload(client, example_mesh_bytes, unit="m", allow_implausible="true", tags=tag)
        assert huge.status_code == 201, huge.text
        ids.append(huge.json()["id"])
        assert huge.json()["mass_kg"] == pytest.approx(0.045e9, rel=1e-6)  # 45,000 t: what was asked
        light = _upload(client, example_mesh_bytes, density=7.8, allow_implausible="true", tags=tag)
        assert light.status_code == 201, light.text
        ids.append(light.json()["id"])
        assert light.json()["mass_kg"] == pytest.approx(0.045e-3, rel=1e-6)
        # the same input without the override is refused again, not handed the stored row
        again = _error(_upload(client, example_mesh_bytes, unit="m"))
        assert again["field"] == "length_unit", again
        with_override = _upload(client, example_mesh_bytes, unit="m", allow_implausible="true")
        assert with_override.status_code == 200 and with_override.json()["id"] == ids[0]
    finally:
        for fid in ids:
            client.delete(f"/fragments/{fid}")


def test_the_plausible_upload_passes_on_both_addresses(client, example_mesh_bytes):
    new = _upload(client, example_mesh_bytes, material="steel", name="example")
    assert new.status_code in (200, 201), new.text
    assert new.json()["mass_kg"] == pytest.approx(0.045, rel=1e-6)
    old = _upload(client, example_mesh_bytes, path="/fragments", material="steel")
    assert old.status_code == 200 and old.json()["id"] == new.json()["id"], old.text  # old callers work


def test_json_mass_properties_are_checked_too(client):
    base = {"name": "json-slip", "mass_kg": 0.045, "inertia_kg_m2": INERTIA, "characteristic_length_m": 0.044}
    err = _error(client.post("/fragments", json={**base, "density_kg_m3": 7.8, "material": "steel"}))
    assert err["field"] == "density_kg_m3" and "g/cm^3" in err["message"], err
    err = _error(client.post("/fragments", json={**base, "mass_kg": 45_000_000.0}))
    assert err["field"] == "mass_kg", err
    err = _error(client.post("/fragments", json={**base, "characteristic_length_m": 44.0}))
    assert err["field"] == "characteristic_length_m", err
    err = _error(client.post("/fragments", json={**base, "density_kg_m3": STEEL, "material": "aluminium"}))
    assert err["field"] == "density_kg_m3" and "aluminium" in err["message"], err
    ok = client.post("/fragments", json={**base, "mass_kg": 45_000_000.0, "allow_implausible": True})
    assert ok.status_code == 201, ok.text
    client.delete(f"/fragments/{ok.json()['id']}")
    err = _error(client.post("/fragments", json={**base, "allow_implausible": "perhaps"}))
    assert err["field"] == "allow_implausible", err


def test_patch_checks_a_new_material_against_the_density(client):
    r = _upload(client, box_stl((0.0213, 0.0127, 0.0061)), unit="m", material="steel", name="patch-me")
    assert r.status_code == 201, r.text
    fid = r.json()["id"]
    err = _error(client.patch(f"/fragments/{fid}", json={"material": "aluminium"}))
    assert err["field"] == "material" and "aluminium" in err["message"], err
    assert client.get(f"/fragments/{fid}").json()["material"] == "steel", "nothing changed"
    assert client.patch(f"/fragments/{fid}", json={"material": "iron"}).json()["material"] == "iron"
    p = client.patch(f"/fragments/{fid}", json={"material": "aluminium", "allow_implausible": True})
    assert p.status_code == 200 and p.json()["material"] == "aluminium", p.text
    client.delete(f"/fragments/{fid}")


# ---------------------------------------------------------------- item 10: the face limit


def test_the_default_limit_is_far_above_the_bundled_meshes(example_mesh_bytes):
    from services.catalog.fragments.meshcount import count_faces
    from services.catalog.settings import Settings

    limit = Settings.model_fields["max_mesh_faces"].default
    assert limit == 200_000
    repo = Path(__file__).resolve().parents[2]
    meshes = [example_mesh_bytes] + [p.read_bytes() for p in (repo / "examples").rglob("*.stl")]
    assert len(meshes) > 5
    assert max(count_faces(m, "stl") for m in meshes) < limit / 100


def _sphere(fmt: str) -> bytes:
    """An icosphere of 1280 faces, radius 15 mm (plausible steel), in the format ``fmt``."""
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=15.0)
    kind = {"stl-ascii": "stl_ascii", "ply-ascii": "ply"}.get(fmt, fmt)
    kw = {"encoding": "ascii"} if fmt == "ply-ascii" else {}
    data = mesh.export(file_type=kind, **kw)
    return data.encode() if isinstance(data, str) else data


@pytest.mark.parametrize("fmt", ["stl", "stl-ascii", "ply", "ply-ascii", "obj"])
def test_count_faces_agrees_with_the_reader(fmt):
    from fragmodel.geometry import load_mesh_data
    from services.catalog.fragments.meshcount import count_faces

    ext = fmt.split("-")[0]
    data = _sphere(fmt)
    assert count_faces(data, ext) == 1280 == len(load_mesh_data(data, f"s.{ext}", "mm").mesh.faces)


@pytest.fixture
def small_limit(app, settings, api_key):
    """The app with FRAGCAT_MAX_MESH_FACES=1000 (same database and blobs)."""
    from services.api.app import create_app

    limited = settings.model_copy(update={"max_mesh_faces": 1000})
    with TestClient(create_app(limited, start_runner=False), raise_server_exceptions=False,
                    headers={"X-API-Key": api_key}) as c:
        yield c, limited


@pytest.mark.parametrize("fmt", ["stl", "stl-ascii", "ply", "obj"])
def test_a_mesh_over_the_face_limit_is_413_before_any_geometry(small_limit, fmt, monkeypatch):
    import fragmodel.geometry

    c, limited = small_limit

    def never(*a, **k):
        raise AssertionError("the face limit must be checked before the mesh is parsed")

    monkeypatch.setattr(fragmodel.geometry, "load_mesh_data", never)
    blobs, count = _blob_files(limited), _fragment_count(c)
    ext = fmt.split("-")[0]
    for path in ("/fragments:upload", "/fragments"):
        err = _error(_upload(c, _sphere(fmt), filename=f"sphere.{ext}", path=path), 413)
        assert err["code"] == "too_large" and err["field"] == "mesh", err
        assert "1,280 faces" in err["message"] and "1,000" in err["message"], err
        assert "FRAGCAT_MAX_MESH_FACES" in err["message"], err
    assert _blob_files(limited) == blobs and _fragment_count(c) == count


@pytest.mark.parametrize("path", PATHS)
def test_a_failed_geometry_leaves_no_blob(client, settings, path):
    blobs = _blob_files(settings)
    mesh = trimesh.creation.box(extents=(0.02, 0.01, 0.005))
    mesh.update_faces([i for i in range(len(mesh.faces)) if i not in (0, 1)])  # a hole
    err = _error(_upload(client, mesh.export(file_type="stl"), unit="m", filename="holey.stl", path=path))
    assert err["field"] == "mesh", err
    assert _blob_files(settings) == blobs


@pytest.mark.parametrize(("path", "size"), [(PATHS[0], 0.0233), (PATHS[1], 0.0234)])
def test_no_transaction_is_open_while_the_geometry_runs(client, settings, monkeypatch, path, size):
    """The geometry of a large mesh takes seconds to minutes: the request's connection must not sit
    "idle in transaction" (holding a snapshot and a pooled connection) meanwhile."""
    import fragmodel.geometry

    url = make_url(settings.database_url_value)
    real = fragmodel.geometry.mass_properties
    seen: list[list[tuple]] = []

    def watched(*a, **k):
        with psycopg.connect(host=url.host, port=url.port, user=url.username, dbname=url.database) as conn:
            seen.append(conn.execute(
                "SELECT pid, state, left(query, 80) FROM pg_stat_activity WHERE datname = %s "
                "AND state LIKE 'idle in transaction%%' AND query ILIKE '%%fragments%%'",
                (url.database,),
            ).fetchall())
        return real(*a, **k)

    monkeypatch.setattr(fragmodel.geometry, "mass_properties", watched)
    r = _upload(client, box_stl((size, 0.0144, 0.0077)), unit="m", name="no-tx", path=path)
    assert r.status_code == 201, r.text
    assert seen == [[]], f"transactions held open while the geometry ran: {seen}"


# ---------------------------------------------------------------- one set of limits for both bodies

LIMITS = [
    ("name", "n" * 201),
    ("material", "m" * 101),
    ("notes", "x" * 10_001),
    ("tags", [f"t{i}" for i in range(51)]),
    ("tags", ["no spaces"]),
    ("tags", ["t" * 65]),
]


@pytest.mark.parametrize(("field", "value"), LIMITS)
def test_the_json_and_the_multipart_body_have_the_same_limits(client, field, value):
    json_body = {"name": "limits", "mass_kg": 0.045, "inertia_kg_m2": INERTIA, field: value}
    err = _error(client.post("/fragments", json=json_body))
    assert err["field"] == field, err
    form_value = ",".join(value) if isinstance(value, list) else value
    data = box_stl((0.0191, 0.0123, 0.0071))
    for path in ("/fragments:upload", "/fragments"):
        err = _error(_upload(client, data, unit="m", path=path, **{field: form_value}))
        assert err["field"] == field, (path, err)
    ok_value = value[:-1] if field == "tags" and len(value) == 51 else None
    if ok_value is not None:  # 50 tags is the limit, not over it, in both
        r = _upload(client, data, unit="m", tags=",".join(ok_value))
        assert r.status_code == 201, r.text
        client.delete(f"/fragments/{r.json()['id']}")


def test_upload_operation_takes_multipart_only(client):
    r = client.post("/fragments:upload", json={"name": "x", "mass_kg": 0.045, "inertia_kg_m2": INERTIA})
    err = _error(r, 415)
    assert "POST /fragments" in err["message"] and "application/json" in err["message"], err
    err = _error(client.post("/fragments:upload", files={"file": ("x.stl", b"x")}, data={"length_unit": "m"}))
    assert err["field"] == "mesh", err
    err = _error(_upload(client, box_stl(), unit="m", density="abc"))
    assert err["field"] == "density_kg_m3" and "abc" in err["message"], err
    err = _error(client.post("/fragments:upload", files={"mesh": ("x.stl", box_stl())},
                             data={"density_kg_m3": "7800"}))
    assert err["field"] == "length_unit" and "required" in err["message"], err
