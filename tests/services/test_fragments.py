"""``/fragments`` through HTTP against the real app and PostgreSQL."""

from __future__ import annotations

import uuid

import numpy as np
import pytest

from tests.services.meshes import box_stl, open_box_stl

STEEL = 7800.0
#: STL stores float32 coordinates: relative rounding ~6e-8 per coordinate, so volume-based
#: quantities of an exact box agree to ~1e-6, not to machine precision.
F32 = 1e-6


def _upload(
    client, data: bytes, *, unit="m", density=STEEL, name=None, tags="", filename="part.stl", **extra
):
    form = {"length_unit": unit, "density_kg_m3": str(density), "tags": tags, **extra}
    if name:
        form["name"] = name
    return client.post("/fragments", files={"mesh": (filename, data, "model/stl")}, data=form)


def test_mesh_upload_gives_exact_box_mass_properties(client):
    a, b, c = 0.02, 0.01, 0.005
    r = _upload(client, box_stl((a, b, c)), name="box", tags="box,test")
    assert r.status_code == 201, r.text
    body = r.json()
    m = STEEL * a * b * c
    assert body["mass_kg"] == pytest.approx(m, rel=F32), (
        "box mass rho*a*b*c (exact up to STL float32 rounding)"
    )
    expected = sorted(
        [m * (b * b + c * c) / 12, m * (a * a + c * c) / 12, m * (a * a + b * b) / 12], reverse=True
    )
    assert np.allclose(body["principal_moments_kg_m2"], expected, rtol=F32), (
        "box principal moments m(b^2+c^2)/12 ... (exact up to STL float32 rounding)"
    )
    assert body["characteristic_length_m"] == pytest.approx(a, rel=F32)
    assert body["aspect_ratio_length_width"] == pytest.approx(2.0, rel=F32)
    assert body["aspect_ratio_length_thickness"] == pytest.approx(4.0, rel=F32)
    assert body["tags"] == ["box", "test"]
    assert r.headers["location"] == f"/fragments/{body['id']}"
    got = client.get(f"/fragments/{body['id']}")
    assert got.status_code == 200 and got.json()["mass_kg"] == body["mass_kg"]
    mesh = client.get(f"/fragments/{body['id']}/mesh")
    assert mesh.status_code == 200 and mesh.content == box_stl((a, b, c))


def test_length_unit_scales_the_mesh(client):
    r = _upload(client, box_stl((20.0, 10.0, 5.0)), unit="mm", name="box-mm")
    assert r.status_code in (200, 201), r.text
    assert r.json()["mass_kg"] == pytest.approx(STEEL * 0.02 * 0.01 * 0.005, rel=F32)


def test_same_upload_twice_returns_the_existing_fragment(client):
    data = box_stl((0.0311, 0.0211, 0.0111))  # dimensions no other test uses
    first = _upload(client, data, name="dup")
    second = _upload(client, data, name="dup again")
    assert first.status_code == 201 and second.status_code == 200
    assert first.json()["id"] == second.json()["id"]
    other_density = _upload(client, data, density=2700.0)
    assert other_density.status_code == 201 and other_density.json()["id"] != first.json()["id"]


def test_mass_properties_json(client):
    body = {
        "name": "table-5-1-like",
        "mass_kg": 0.045,
        "inertia_kg_m2": [[4e-6, 0, 0], [0, 3e-6, 0], [0, 0, 2e-6]],
        "characteristic_length_m": 0.044,
        "tags": ["json"],
        "material": "steel",
    }
    r = client.post("/fragments", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["source"] == "mass_properties" and r.json()["mesh_url"] is None
    assert client.post("/fragments", json=body).status_code == 200
    assert client.get(f"/fragments/{r.json()['id']}/mesh").status_code == 404


@pytest.mark.parametrize("density", ["-7800", "0", "nan", "abc"])
def test_bad_density_is_422(client, density):
    r = _upload(client, box_stl(), density=density)
    assert r.status_code == 422, r.text
    assert r.json()["error"]["field"] == "density_kg_m3"


def test_bad_meshes_are_422_with_the_geometry_message(client):
    r = _upload(client, open_box_stl(), filename="holey.stl")
    assert r.status_code == 422
    msg = r.json()["error"]["message"]
    assert msg.startswith("holey.stl"), msg
    assert "fragcat-mesh" not in msg, "the temporary path must not leak into the message"
    assert _upload(client, b"this is not a mesh at all", filename="junk.stl").status_code == 422
    assert _upload(client, box_stl(), filename="part.step").status_code == 422
    r = _upload(client, box_stl(), unit="furlong")
    assert r.status_code == 422 and "furlong" in r.json()["error"]["message"]
    assert r.json()["error"]["field"] == "length_unit", r.json()  # the form field to fix, not "mesh"


def test_bad_json_bodies_are_422(client):
    base = {"name": "x", "mass_kg": 1.0, "inertia_kg_m2": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}
    for bad in (
        {**base, "mass_kg": -1},
        {**base, "inertia_kg_m2": [[1, 0], [0, 1]]},
        {**base, "inertia_kg_m2": [[1, 0, 0], [0, 1, 0], [0, 0, 5]]},  # triangle inequality
        {**base, "density_kg_m3": -3},
        {**base, "unknown": 1},
    ):
        r = client.post("/fragments", json=bad)
        assert r.status_code == 422, (bad, r.text)
        assert r.json()["error"]["message"]
    r = client.post("/fragments", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert client.post("/fragments", content=b"x", headers={"content-type": "text/plain"}).status_code == 415


def test_upload_over_the_limit_is_413(client, settings):
    big = b"0" * (settings.max_upload_bytes + 10)
    r = _upload(client, big)
    assert r.status_code == 413
    assert r.json()["error"]["code"] == "too_large"

    def chunks():  # no Content-Length: the body is counted as it streams
        for _ in range(settings.max_upload_bytes // 65536 + 2):
            yield b"0" * 65536

    r = client.post("/fragments", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.json()["error"]["code"] == "too_large"


def test_writes_need_a_key_reads_do_not(anon, client):
    assert anon.post("/fragments", json={"name": "x"}).status_code == 401
    r = anon.post("/fragments", json={"name": "x"}, headers={"X-API-Key": "fc_wrong"})
    assert r.status_code == 401 and r.json()["error"]["code"] == "unauthorized"
    assert anon.get("/fragments").status_code == 200


def test_unknown_ids_are_404(client):
    for url in ("/fragments/999999", "/fragments/999999/mesh"):
        r = client.get(url)
        assert r.status_code == 404 and r.json()["error"]["code"] == "not_found"
    assert client.delete("/fragments/999999").status_code == 404
    assert client.patch("/fragments/999999", json={"name": "y"}).status_code == 404


def test_list_filters_sorting_and_pagination(client):
    tag = "page" + uuid.uuid4().hex[:8]
    sizes = [0.010, 0.012, 0.014, 0.016, 0.018]
    ids = []
    for i, s in enumerate(sizes):
        r = _upload(
            client,
            box_stl((s, s / 2, s / 4)),
            name=f"{tag}-n{i}",
            tags=tag,
            material="steel" if i % 2 == 0 else "iron",  # both ~7800 kg/m^3: plausible at 7800
        )
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    page1 = client.get("/fragments", params={"tag": tag, "limit": 2, "sort": "-mass_kg"}).json()
    page2 = client.get("/fragments", params={"tag": tag, "limit": 2, "offset": 2, "sort": "-mass_kg"}).json()
    page3 = client.get("/fragments", params={"tag": tag, "limit": 2, "offset": 4, "sort": "-mass_kg"}).json()
    assert page1["count"] == page2["count"] == 5
    got = [f["id"] for f in page1["data"] + page2["data"] + page3["data"]]
    assert got == ids[::-1], "descending mass = descending size"
    m = [STEEL * s * (s / 2) * (s / 4) for s in sizes]
    r = client.get(
        "/fragments", params={"tag": tag, "mass_min_kg": m[1] * 0.999, "mass_max_kg": m[3] * 1.001}
    )
    assert [f["id"] for f in r.json()["data"]] == ids[1:4]
    r = client.get("/fragments", params={"tag": tag, "length_min_m": 0.0135})
    assert [f["id"] for f in r.json()["data"]] == ids[2:]
    r = client.get("/fragments", params={"tag": tag, "material": "IRON"})
    assert [f["id"] for f in r.json()["data"]] == [ids[1], ids[3]]
    r = client.get("/fragments", params={"name": f"{tag}-N3"})
    assert [f["id"] for f in r.json()["data"]] == [ids[3]]
    assert client.get("/fragments", params={"sort": "password"}).status_code == 422
    assert client.get("/fragments", params={"limit": 0}).status_code == 422


def test_patch_and_delete(client):
    r = _upload(client, box_stl((0.05, 0.04, 0.03)), name="to-delete")
    fid = r.json()["id"]
    p = client.patch(f"/fragments/{fid}", json={"name": "renamed", "tags": ["b", "a"]})
    assert p.status_code == 200 and p.json()["name"] == "renamed" and p.json()["tags"] == ["a", "b"]
    assert client.patch(f"/fragments/{fid}", json={"mass_kg": 3}).status_code == 422
    assert client.delete(f"/fragments/{fid}").status_code == 204
    assert client.get(f"/fragments/{fid}").status_code == 404
