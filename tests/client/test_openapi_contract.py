"""The OpenAPI document as a contract for generated clients (checked in-process, no server):
a PEP 440 version, the API-key security scheme, short unique operation ids, binary bodies
declared as such, and every status an operation can answer declared with the error body."""

from __future__ import annotations

import pytest
from packaging.version import Version

METHODS = ("get", "post", "put", "patch", "delete")
ERROR_REF = "#/components/schemas/ErrorBody"


def _doc(tmp_path, **settings):
    from services.api.app import create_app
    from services.catalog.settings import Settings

    s = Settings(database_url=f"sqlite:///{tmp_path}/c.sqlite3", blob_dir=str(tmp_path / "b"), **settings)
    return create_app(s, start_runner=False).openapi()


@pytest.fixture(scope="module")
def doc(tmp_path_factory):
    return _doc(tmp_path_factory.mktemp("oa"))


def _ops(doc):
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            if method in METHODS:
                yield path, method, op


def test_version_is_pep440_and_model_version_stays_visible(doc):
    from services.catalog.hashing import MODEL_VERSION

    Version(doc["info"]["version"])  # raises InvalidVersion for 'fragmodel-0.1.0+catalog1'
    assert MODEL_VERSION in doc["info"]["description"]
    assert doc["paths"]["/version"]["get"]["responses"]["200"]


def test_api_key_scheme_required_on_writes_optional_on_open_reads(doc, tmp_path):
    scheme = doc["components"]["securitySchemes"]["APIKeyHeader"]
    assert scheme == {**scheme, "type": "apiKey", "in": "header", "name": "X-API-Key"}
    for path, method, op in _ops(doc):
        params = [p["name"].lower() for p in op.get("parameters", [])]
        assert "x-api-key" not in params, f"{method} {path}: the key is a parameter, not the scheme"
        if "security" not in op:  # open operations (/health, /version, /metrics, ...): reads only
            assert method == "get" and "401" not in op["responses"], (method, path)
        elif method == "get":
            assert op["security"] == [{}, {"APIKeyHeader": []}], (method, path, op.get("security"))
        else:
            assert op["security"] == [{"APIKeyHeader": []}], (method, path, op.get("security"))
            assert "401" in op["responses"], (method, path)
    locked = _doc(tmp_path, require_api_key_for_reads=True)
    reads = [op for p, m, op in _ops(locked) if m == "get" and "security" in op]
    assert len(reads) > 10 and all(op["security"] == [{"APIKeyHeader": []}] for op in reads)


def test_operation_ids_short_unique_and_named_after_the_function(doc):
    ids = [op["operationId"] for _, _, op in _ops(doc)]
    assert len(ids) == len(set(ids)), sorted(ids)
    for oid in ids:
        assert oid.isidentifier() and "__" not in oid and len(oid) <= 32, oid
    expected = {
        (
            "get",
            "/fragments/{fragment_id}/aero-databases/{aero_database_id}/coefficients",
        ): "get_coefficients",
        ("post", "/ensembles"): "create_ensemble",
        ("post", "/fragments"): "create_fragment",
        ("post", "/fragments:upload"): "upload_fragment",
        ("get", "/ensembles/{ensemble_id}/figures/{name}.png"): "get_figure",
        ("get", "/catalogue/summary"): "catalogue_summary",
    }
    for (method, path), oid in expected.items():
        assert doc["paths"][path][method]["operationId"] == oid


def test_one_request_content_type_per_operation(doc):
    """openapi-python-client 0.29 emits an operation with two request content types without
    importing ``Unset`` (its bug #1451): each operation documents exactly one. The mesh upload is
    ``POST /fragments:upload`` (multipart), the mass properties ``POST /fragments`` (JSON); the
    latter's description says that a multipart upload is still accepted there."""
    for path, method, op in _ops(doc):
        content = (op.get("requestBody") or {}).get("content", {})
        assert len(content) <= 1, f"{method} {path} documents {sorted(content)}"
    create = doc["paths"]["/fragments"]["post"]
    upload = doc["paths"]["/fragments:upload"]["post"]
    assert list(create["requestBody"]["content"]) == ["application/json"]
    assert list(upload["requestBody"]["content"]) == ["multipart/form-data"]
    assert "multipart/form-data" in create["description"] and "still accepted" in create["description"]
    form = upload["requestBody"]["content"]["multipart/form-data"]["schema"]
    assert form["properties"]["allow_implausible"]["type"] == "boolean"
    assert "allow_implausible" in create["requestBody"]["content"]["application/json"]["schema"]["properties"]


def test_the_upload_form_and_the_json_body_share_their_limits(doc):
    def body(path: str, media: str) -> dict:
        return doc["paths"][path]["post"]["requestBody"]["content"][media]["schema"]

    json_props = body("/fragments", "application/json")["properties"]
    form = body("/fragments:upload", "multipart/form-data")

    def max_length(prop: dict) -> int:
        for alt in [prop, *prop.get("anyOf", [])]:
            if "maxLength" in alt:
                return alt["maxLength"]
        raise AssertionError(prop)

    for field in ("name", "material", "notes"):
        assert max_length(form["properties"][field]) == max_length(json_props[field]), field
    tags = json_props["tags"]
    assert f"at most {tags['maxItems']}" in form["properties"]["tags"]["description"]
    assert f"1-{tags['items']['maxLength']}" in form["properties"]["tags"]["description"]


def test_binary_and_text_bodies_are_declared(doc):
    def content(path, method="get", status="200"):
        return doc["paths"][path][method]["responses"][status]["content"]

    assert content("/ensembles/{ensemble_id}/figures/{name}.png")["image/png"]["schema"] == {
        "type": "string",
        "format": "binary",
    }
    members = content("/ensembles/{ensemble_id}/members")
    assert members["text/csv"]["schema"] == {"type": "string"}
    assert members["application/vnd.apache.parquet"]["schema"]["format"] == "binary"
    assert (
        content("/fragments/{fragment_id}/mesh")["application/octet-stream"]["schema"]["format"] == "binary"
    )
    coeff = content("/fragments/{fragment_id}/aero-databases/{aero_database_id}/coefficients")
    assert coeff["text/csv"]["schema"] == {"type": "string"}


def test_every_answerable_error_is_declared_with_the_error_body(doc):
    for path, method, op in _ops(doc):
        r = op["responses"]
        need = {"422", "503"}
        if "{" in path:
            need.add("404")
        body = (op.get("requestBody") or {}).get("content", {})
        if method in ("post", "patch", "put"):
            need.add("413")
        if "application/json" in body:
            need.add("415")
        if "multipart/form-data" in body:
            need.add("400")
        if method != "get":
            need.add("409")
        missing = need - set(r)
        assert not missing, f"{method} {path} does not declare {sorted(missing)}"
        for status in need:
            schema = r[status]["content"]["application/json"]["schema"]
            want = "#/components/schemas/Health" if (path, status) == ("/health", "503") else ERROR_REF
            assert schema == {"$ref": want}, (method, path, status, schema)  # /health: same body on 503
