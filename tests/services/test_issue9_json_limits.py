"""Issue 9 item 6: JSON bodies are bounded in depth and size before they are parsed.

A 100,000-deep array to POST /fragments raised RecursionError inside ``json.loads`` (a 500 with a
traceback in the log); every JSON endpoint must answer with the error body instead.
"""

from __future__ import annotations

import pytest

DEEP = b"[" * 100_000 + b"]" * 100_000


def test_depth_scanner_counts_brackets_outside_strings_only():
    from services.api.limits import json_depth

    assert json_depth(b"") == 0
    assert json_depth(b'{"a": [1, 2, {"b": []}]}') == 4
    assert json_depth(b'{"a": "[[[[[[[[{{{{"}') == 1, "brackets inside a string are text"
    assert json_depth(b'{"a": "\\"[[[[", "b": [[]]}') == 3, "an escaped quote does not end the string"
    assert json_depth(DEEP) == 100_000


@pytest.mark.parametrize(
    "method,path",
    [
        ("post", "/fragments"),
        ("post", "/ensembles"),
        ("post", "/fragments/1/aero-databases"),
        ("patch", "/fragments/1"),
        ("post", "/ensembles/1/extend"),
    ],
)
def test_a_deep_json_body_is_400_with_the_error_body(client, method, path):
    r = getattr(client, method)(path, content=DEEP, headers={"content-type": "application/json"})
    assert r.status_code == 400, (path, r.status_code, r.text[:300])
    err = r.json()["error"]
    assert err["code"] == "json_too_deep" and "limit is 64" in err["message"], err


def test_a_deep_body_without_content_type_is_refused_too(client):
    """FastAPI parses a body without a content type as JSON, so it is scanned as well."""
    r = client.post("/ensembles", content=DEEP)
    assert r.status_code == 400 and r.json()["error"]["code"] == "json_too_deep", r.text[:300]


def test_a_json_body_over_the_json_limit_is_413(client, settings):
    big = b'{"name": "' + b"x" * (settings.max_json_bytes + 10) + b'"}'
    r = client.post("/fragments", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.json()["error"]["code"] == "too_large", r.text[:300]
    assert "FRAGCAT_MAX_JSON_BYTES" in r.json()["error"]["message"]


def test_ordinary_json_still_works_after_the_scan(client):
    body = {
        "name": "json-limits",
        "mass_kg": 0.01,
        "inertia_kg_m2": [[1e-6, 0, 0], [0, 2e-6, 0], [0, 0, 2.5e-6]],
        "characteristic_length_m": 0.02,
    }
    r = client.post("/fragments", json=body)
    assert r.status_code in (200, 201), r.text
    assert r.json()["mass_kg"] == 0.01
