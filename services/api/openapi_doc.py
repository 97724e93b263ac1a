"""The OpenAPI document as a contract for generated clients.

``create_app`` uses :func:`operation_id` (the route function's name: ``get_coefficients``,
``create_ensemble``, ...) and :func:`install` (declare every status an operation can answer
with the error body, mark the API-key requirement optional on reads when the server leaves
them open, check that operation ids are unique). The rules below follow from the code that
answers each status, not from a list kept by hand:

* 404 on every path with an id (the ``FragmentDep``/``EnsembleDep`` lookups, unknown members);
* 413 on every request with a body (:class:`services.api.limits.BodySizeLimit` runs before
  routing);
* 415 on every operation that takes JSON: the ``JsonBody`` dependency
  (:func:`services.api.deps.require_json`) or the upload's own content-type check answers it;
* 400 on multipart bodies (Starlette answers a malformed multipart body with 400);
* 409 on writes (a concurrent change that won a lock race: retry; and the documented conflicts);
* PNG figures, mesh downloads, CSV and Parquet exports: a declared media type without a schema
  gets ``{"type": "string", "format": "binary"}`` (``{"type": "string"}`` for ``text/*``), so
  generators return bytes instead of dropping the response;
* 422 and 503 everywhere (bad input; database unavailable), 401 where a key is checked;
* an object default of a property that may hold a model (the ensemble tree's ``scale``,
  ``integrator.atol``) is given as ``x-default`` (generators refuse such defaults).

``tests/client/test_generated_client.py`` generates a client with openapi-python-client from a
running server's ``/openapi.json``, installs it and runs a workflow with it.
"""

from __future__ import annotations

from importlib import metadata

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute

ERROR_REF = {"$ref": "#/components/schemas/ErrorBody"}
SCHEME = "APIKeyHeader"
_WRITES = ("post", "put", "patch", "delete")
_DESCRIPTIONS = {
    400: "malformed request body (e.g. a broken multipart encoding)",
    401: "missing or invalid API key",
    404: "unknown id",
    409: "conflict (the resource is referenced or not ready, or a concurrent change won: retry)",
    413: "request body over FRAGCAT_MAX_UPLOAD_BYTES",
    415: "unsupported content type",
    422: "bad input, with the reason",
    503: "database unavailable; retry later",
}


def document_version() -> str:
    """The PEP 440 version of the API document: the installed package's version.

    (The model version that goes into input hashes, ``fragmodel-X+catalog1``, is not PEP 440 and
    stays in ``GET /version`` as ``model_version``.)
    """
    try:
        return metadata.version("fragment-catalogue")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from an uninstalled tree
        return "0.0.0"


def operation_id(route: APIRoute) -> str:
    """Short stable operation id: the route function's name (``get_coefficients``)."""
    return route.name


def _media_schema(media: str) -> dict:
    """The schema of a non-JSON body: text for ``text/*``, binary (bytes) otherwise."""
    if media.startswith("text/"):
        return {"type": "string"}
    return {"type": "string", "format": "binary"}


def _error(status: int) -> dict:
    return {"description": _DESCRIPTIONS[status], "content": {"application/json": {"schema": ERROR_REF}}}


def build(app: FastAPI, reads_need_key: bool) -> dict:
    """The application's OpenAPI document with the statuses, media types and security fixed up."""
    doc = get_openapi(
        title=app.title,
        version=app.version,
        description=app.description,
        routes=app.routes,
        tags=app.openapi_tags,
        servers=app.servers,
    )
    seen: dict[str, str] = {}
    for path, ops in doc.get("paths", {}).items():
        for method, op in ops.items():
            if method not in ("get", "head", "post", "put", "patch", "delete"):
                continue
            oid = op.get("operationId", "")
            if oid in seen:
                raise RuntimeError(f"duplicate OpenAPI operation id {oid!r}: {seen[oid]} and {path}")
            seen[oid] = f"{method.upper()} {path}"
            statuses = {422, 503}
            if "{" in path:
                statuses.add(404)
            content = (op.get("requestBody") or {}).get("content", {})
            if method in _WRITES:
                statuses.add(409)
            if content or method in ("post", "put", "patch"):
                statuses.add(413)
            if "application/json" in content:  # the JsonBody guard (deps.require_json) answers 415
                statuses.add(415)
            if "multipart/form-data" in content:
                statuses.add(400)
            security = op.get("security")
            if security:
                statuses.add(401)
                if method in ("get", "head") and not reads_need_key:
                    op["security"] = [{}, *security]  # optional: reads are open on this server
            responses = op.setdefault("responses", {})
            for status, response in responses.items():
                if status.startswith("2"):
                    for media, body in response.get("content", {}).items():
                        if not body.get("schema") and media != "application/json":
                            body["schema"] = _media_schema(media)
            for status in sorted(statuses):
                existing = responses.get(str(status))
                if existing is None:
                    responses[str(status)] = _error(status)
                elif "content" not in existing:
                    existing["content"] = {"application/json": {"schema": ERROR_REF}}
            if not security:
                responses.pop("401", None)
    schemas = doc.setdefault("components", {}).setdefault("schemas", {})
    _object_defaults_as_extension(schemas)
    return doc


def _refers_to_a_model(schema) -> bool:
    return "$ref" in str(schema)


def _object_defaults_as_extension(schemas: dict) -> None:
    """A property that may hold a model (``scale``: a number or a distribution table;
    ``integrator.atol``: a number or one per state group) and has an object default: the default
    goes to ``x-default`` (its description says it too). JSON Schema allows any default, but
    openapi-python-client drops the whole model ("ModelProperty cannot have a default value"),
    and with it ``POST /ensembles``."""
    for schema in schemas.values():
        for prop in (schema.get("properties") or {}).values():
            if isinstance(prop.get("default"), dict) and _refers_to_a_model(prop):
                prop["x-default"] = prop.pop("default")


def install(app: FastAPI, reads_need_key: bool) -> None:
    """Replace ``app.openapi`` with :func:`build` (computed once, then cached), and serve
    ``/openapi.json`` under the read rule: with ``FRAGCAT_REQUIRE_API_KEY_FOR_READS`` the document
    needs the key like every other read (FastAPI's own route is always open)."""
    from fastapi import Depends
    from fastapi.responses import JSONResponse

    from services.api.deps import read_access

    def openapi() -> dict:
        if app.openapi_schema is None:
            app.openapi_schema = build(app, reads_need_key)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]  # FastAPI's documented way to customise the document
    url = app.openapi_url
    if not url:
        return
    app.router.routes[:] = [r for r in app.router.routes if getattr(r, "path", None) != url]

    @app.get(url, include_in_schema=False, dependencies=[Depends(read_access)])
    def openapi_json() -> JSONResponse:
        return JSONResponse(app.openapi())
