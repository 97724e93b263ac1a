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
