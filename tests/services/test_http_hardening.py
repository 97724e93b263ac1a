"""HTTP hardening (issue 25, item 10): security headers on every answer (page, API, errors, the
/docs page with its own policy) and the read rule (``FRAGCAT_REQUIRE_API_KEY_FOR_READS``) on the
operational endpoints: /metrics, /jobs/queues, /docs, /openapi.json need the key; /health answers
a caller without one with its status only (no blob directory)."""

from __future__ import annotations

import base64
import hashlib
import re

import pytest
from fastapi.testclient import TestClient

from services.api.app import create_app

HEADERS = {
    "x-content-type-options": "nosniff",
    "x-frame-options": "DENY",
    "referrer-policy": "no-referrer",
}


def _check_headers(r, what: str) -> str:
    for name, value in HEADERS.items():
        assert r.headers.get(name) == value, (what, r.status_code, name, dict(r.headers))
    csp = r.headers.get("content-security-policy", "")
    assert "frame-ancestors 'none'" in csp and "default-src 'none'" in csp, (what, csp)
    return csp


@pytest.fixture(scope="module")
def raising(settings):
    """A client of an app with one route that raises (the 500 path)."""
    app = create_app(settings, start_runner=False)

    @app.get("/boom-for-tests", include_in_schema=False)
    def boom():
        raise RuntimeError("boom")

    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


def test_security_headers_on_page_api_static_and_errors(anon, client, raising):
    answers = {
        "page": anon.get("/ui"),
        "fragment page 404": anon.get("/ui/fragments/999999"),
        "api": anon.get("/fragments"),
        "api 404": anon.get("/fragments/999999"),
        "api 401": anon.post("/fragments", json={"name": "x"}),
        "api 422": client.get("/fragments?limit=-1"),
        "static": anon.get("/ui/static/app.js"),
        "health": anon.get("/health"),
        "metrics": anon.get("/metrics"),
        "openapi": anon.get("/openapi.json"),
        "500": raising.get("/boom-for-tests"),
        "413": client.post(
            "/fragments", content=b"x" * (3 * 1024 * 1024), headers={"content-type": "application/json"}
        ),
    }
    expected = {"fragment page 404": 404, "api 404": 404, "api 401": 401, "api 422": 422, "500": 500,
                "413": 413}
    for what, r in answers.items():
        assert r.status_code == expected.get(what, 200), (what, r.status_code, r.text[:300])
        csp = _check_headers(r, what)
        if what in ("page", "fragment page 404"):
            assert "script-src 'self';" in csp and "'unsafe-inline'" not in csp, csp


def test_the_page_has_no_inline_script_or_style(anon):
    """The page's policy forbids inline script and style: the templates must not need them."""
    html = anon.get("/ui").text
    assert not re.search(r"<script(?![^>]*\bsrc=)[^>]*>", html), "inline <script> on /ui"
    assert "<style" not in html and " style=" not in html, "inline style on /ui"
    assert re.search(r" on[a-z]+=", html) is None, "inline event handler on /ui"


def test_docs_page_has_its_own_policy_with_the_inline_script_hash(anon):
    r = anon.get("/docs")
    assert r.status_code == 200, r.text
    csp = _check_headers(r, "/docs")
    scripts = re.findall(r"<script>(.*?)</script>", r.text, re.DOTALL)
    assert scripts, "the Swagger UI page has its start script inline"
    for body in scripts:
        digest = base64.b64encode(hashlib.sha256(body.encode()).digest()).decode()
        assert f"'sha256-{digest}'" in csp, csp
    assert "'unsafe-inline'" not in csp.split("script-src", 1)[1].split(";", 1)[0], csp
    assert "validator.swagger.io" not in r.text


@pytest.fixture(scope="module")
def keyed(settings):
    app = create_app(settings.model_copy(update={"require_api_key_for_reads": True}), start_runner=False)
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


@pytest.mark.parametrize("url", ["/metrics", "/jobs/queues", "/docs", "/openapi.json"])
def test_operational_reads_need_the_key_when_reads_do(keyed, api_key, anon, url):
    r = keyed.get(url)
    assert r.status_code == 401, (url, r.status_code, r.text[:200])
    assert r.json()["error"]["code"], r.text
    _check_headers(r, url)
    assert keyed.get(url, headers={"X-API-Key": "fc_wrong_" + "x" * 30}).status_code == 401
    assert keyed.get(url, headers={"X-API-Key": api_key}).status_code == 200, url
    assert anon.get(url).status_code == 200, f"{url} stays open when reads are open"


def test_health_without_a_key_is_status_only_when_reads_need_one(keyed, api_key, blob_dir):
    # (this app's runner is not started: the status is "degraded", 503, which is also the point)
    r = keyed.get("/health")
    assert r.status_code in (200, 503), r.text
    assert list(r.json()) == ["status"], r.json()
    assert str(blob_dir) not in r.text and "location" not in r.text
    wrong = keyed.get("/health", headers={"X-API-Key": "fc_wrong_" + "x" * 30})
    assert list(wrong.json()) == ["status"], wrong.json()
    full = keyed.get("/health", headers={"X-API-Key": api_key})
    assert full.status_code == r.status_code
    body = full.json()
    assert body["database"]["ok"] and body["blob_store"]["location"] == str(blob_dir.resolve()), body


def test_health_status_only_answer_keeps_the_503(tmp_path):
    """A load balancer still sees a degraded service: 503 with the status only."""
    from services.catalog.settings import Settings

    down = Settings(
        require_api_key_for_reads=True,
        database_url="postgresql+psycopg://postgres@127.0.0.1:1/nowhere",
        blob_dir=str(tmp_path / "blobs"),
        job_executor="thread",
        reaper_interval_s=3600,
    )
    app = create_app(down, start_runner=False)
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/health")
    assert r.status_code == 503 and r.json() == {"status": "degraded"}, r.text
    assert str(tmp_path) not in r.text


# mesh.png: drawn once, kept under a derived blob key, decimated, titles as plain text


def _mesh_fragment(client, name: str, extents=(0.02, 0.01, 0.005)) -> dict:
    from tests.services.meshes import box_stl

    r = client.post(
        "/fragments",
        files={"mesh": (f"{abs(hash(name))}.stl", box_stl(extents), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": name},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


def test_mesh_png_is_drawn_once_and_cached_by_a_derived_key(client, blob_dir, monkeypatch):
    from services.api.web import render

    calls = []
    draw = render.mesh_png

    def counting(*args, **kwargs):
        calls.append(args[2] if len(args) > 2 else kwargs.get("title"))
        return draw(*args, **kwargs)

    monkeypatch.setattr(render, "mesh_png", counting)
    f = _mesh_fragment(client, "cached-mesh-box", (0.021, 0.0111, 0.0051))
    url = f"/ui/fragments/{f['id']}/mesh.png"
    first = client.get(url)
    assert first.status_code == 200 and first.headers["content-type"] == "image/png", first.text[:200]
    second = client.get(url)
    assert second.content == first.content
    assert len(calls) == 1, f"the second request drew the mesh again: {calls}"
    key = first.headers["etag"].strip('"')
    assert key == render.mesh_cache_key(
        mesh_sha256=f["mesh_sha256"], title="cached-mesh-box", length_unit="m", filename=f["mesh_filename"]
    )
    assert (blob_dir / key[:2] / key[2:]).read_bytes() == first.content, "the cached image is a blob"
    assert client.get(url, headers={"If-None-Match": f'"{key}"'}).status_code == 304
    # a new name is a new image (the title shows it): drawn again, under another key
    r = client.patch(f"/fragments/{f['id']}", json={"name": "renamed-mesh-box"})
    assert r.status_code == 200, r.text
    third = client.get(url)
    assert len(calls) == 2 and "renamed-mesh-box" in calls[-1], calls
    assert third.headers["etag"] != first.headers["etag"]


def test_a_big_mesh_is_drawn_with_a_bounded_number_of_faces(monkeypatch):
    """327,680 faces (the mesh that took 22 s and 1.3 GB): at most MAX_DRAWN_FACES are drawn,
    the same ones every time, and the outline is kept (the drawn mesh spans the same box)."""
    import numpy as np
    import trimesh
    from mpl_toolkits.mplot3d import art3d

    from services.api.web import render

    sphere = trimesh.creation.icosphere(subdivisions=7)
    assert len(sphere.faces) == 327_680
    v, f = render.decimate_for_drawing(sphere.vertices, sphere.faces)
    assert 1000 < len(f) <= render.MAX_DRAWN_FACES, len(f)
    v2, f2 = render.decimate_for_drawing(sphere.vertices, sphere.faces)
    assert np.array_equal(f, f2) and np.array_equal(v, v2), "decimation must be deterministic"
    np.testing.assert_allclose(v.min(axis=0), -1.0, atol=0.05)
    np.testing.assert_allclose(v.max(axis=0), 1.0, atol=0.05)
    # every kept face keeps its orientation: outward normals on a sphere
    tri = v[f]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.mean(np.einsum("ij,ij->i", normals, tri.mean(axis=1)) > 0) > 0.99
    drawn = []
    real = art3d.Poly3DCollection

    class Counting(real):
        def __init__(self, verts, *args, **kwargs):
            drawn.append(len(verts))
            assert len(verts) <= render.MAX_DRAWN_FACES, f"{len(verts)} faces handed to matplotlib"
            super().__init__(verts, *args, **kwargs)

    monkeypatch.setattr(art3d, "Poly3DCollection", Counting)
    png = render.mesh_png(sphere.vertices * 0.01, sphere.faces, "big sphere")
    assert png[:4] == b"\x89PNG" and drawn and max(drawn) <= render.MAX_DRAWN_FACES, drawn


MATH_NAMES = ("$x^$", "$\\frac{$", "$$", "a_$^{", "\\$ $\\sqrt$")


@pytest.fixture(scope="module")
def math_named(client):
    """Fragments whose names are broken matplotlib mathtext, one with a table and an ensemble."""
    from tests.services.conftest import wait_for

    made = [_mesh_fragment(client, n, (0.0231 + 0.001 * i, 0.0112, 0.0052)) for i, n in enumerate(MATH_NAMES)]
    fid = made[0]["id"]
    r = client.post(f"/fragments/{fid}/aero-databases",
                    json={"method": "newtonian", "mach": [3.0], "step_deg": 30.0, "symmetry": "none"})
    assert r.status_code in (200, 202), r.text
    assert wait_for(client, r.json()["url"])["status"] == "ready"
    r = client.post("/ensembles", json={
        "fragment_id": fid, "aero": {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 2.5e-4},
        "n": 4, "seed": 5, "stop": {"horizontal_speed_m_s": 1000.0},
        "output": {"drift_stations_m": [5.0], "history_every": 20},
    })
    assert r.status_code in (200, 202), r.text
    assert wait_for(client, r.json()["url"])["status"] == "done"
    return made


def test_math_markup_in_names_draws_every_png_of_the_page(client, math_named):
    """A name with matplotlib math markup made mesh.png answer 500 (the fuzz campaign's only
    500): every image the fragment pages link to is a PNG, for every such name."""
    seen = 0
    for f in math_named:
        page = client.get(f"/ui/fragments/{f['id']}")
        assert page.status_code == 200, page.text[:300]
        srcs = re.findall(r'<img src="([^"]+\.png[^"]*)"', page.text)
        assert any(s.endswith("/mesh.png") for s in srcs), srcs
        for src in srcs:
            r = client.get(src.replace("&amp;", "&"))
            assert r.status_code == 200 and r.content[:4] == b"\x89PNG", (f["name"], src, r.status_code)
            seen += 1
    assert seen >= len(MATH_NAMES) + 3, "the mesh of each, the maps and the ensemble figures"
