"""One JSON error body for every failure: ``{"error": {"code", "message", "field"?, "details"?}}``.

Status codes: 400 a JSON body nested too deeply, 401 missing/invalid API key, 404 unknown id,
409 conflict, 413 upload over ``FRAGCAT_MAX_UPLOAD_BYTES`` (JSON over ``FRAGCAT_MAX_JSON_BYTES``),
422 bad input with its reason, 501 a capability the installed science code lacks, 503 database
unavailable or a stored blob missing from the blob store (``blob_missing``). Bad input never
produces a 500.
"""

from __future__ import annotations

import json
import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy.exc import DataError, DBAPIError, InterfaceError, OperationalError
from starlette.exceptions import HTTPException

from services.catalog.blobs.store import BlobNotFound
from services.catalog.errors import (
    CatalogError,
    Conflict,
    Forbidden,
    Invalid,
    NotAvailable,
    NotFound,
    TooLarge,
)

log = logging.getLogger("fragcat.api")

try:  # psycopg's classes for "the server is up but this transaction lost a race"
    from psycopg.errors import DeadlockDetected, LockNotAvailable, SerializationFailure

    _CONCURRENCY_ERRORS: tuple = (DeadlockDetected, LockNotAvailable, SerializationFailure)
except ImportError:  # pragma: no cover - SQLite-only installs
    _CONCURRENCY_ERRORS = ()

STATUS = {NotFound: 404, Conflict: 409, Invalid: 422, TooLarge: 413, NotAvailable: 501, Forbidden: 403}


class ErrorDetail(BaseModel):
    code: str
    message: str
    field: str | None = None
    details: list[dict] | None = None


class ErrorBody(BaseModel):
    """The body of every error response."""

    error: ErrorDetail


def error_response(
    status: int,
    code: str,
    message: str,
    *,
    field: str | None = None,
    details: list | None = None,
    headers: dict | None = None,
) -> JSONResponse:
    body: dict[str, dict[str, Any]] = {"error": {"code": code, "message": message}}
    if field is not None:
        body["error"]["field"] = field
    if details is not None:
        body["error"]["details"] = details
    return JSONResponse(body, status_code=status, headers=headers)


def _jsonable(errors: list) -> list[dict]:
    out = []
    for e in errors:
        item = {
            "loc": [str(x) for x in e.get("loc", ())],
            "msg": str(e.get("msg", "")),
            "type": str(e.get("type", "")),
        }
        out.append(item)
    return json.loads(json.dumps(out, default=str))


def _validation_message(errors: list[dict]) -> str:
    parts = []
    for e in errors[:5]:
        loc = ".".join(x for x in e["loc"] if x not in ("body", "query", "path", "header"))
        parts.append(f"{loc or 'request'}: {e['msg']}")
    more = f" (and {len(errors) - 5} more)" if len(errors) > 5 else ""
    return "; ".join(parts) + more


_reported_blobs: set[tuple[str, str]] = set()
_REPORTED_MAX = 10_000


def blob_missing_response(exc: BlobNotFound) -> JSONResponse:
    """503 ``blob_missing``: the catalogue records a blob the configured store does not have.

    A server fault (the store is the wrong one, e.g. a relative FRAGCAT_BLOB_DIR resolved from
    another directory, or files were lost), said once in the log per blob (not on every request)
    and plainly to the client, with the blob and the location the server looked in.
    """
    key = (exc.location, exc.sha256)
    if key not in _reported_blobs:
        if len(_reported_blobs) < _REPORTED_MAX:
            _reported_blobs.add(key)
        log.error(
            "blob %s is recorded in the catalogue but missing from the blob store %s; check "
            "FRAGCAT_BLOB_DIR (further requests for this blob are not logged again)",
            exc.sha256,
            exc.location,
        )
    return error_response(
        503,
        "blob_missing",
        f"stored data (blob {exc.sha256}) is missing from the server's blob store at {exc.location}: "
        "a server fault (FRAGCAT_BLOB_DIR may point at the wrong directory), reported to the operator",
        details=[{"sha256": exc.sha256, "location": exc.location}],
    )


def install(app: FastAPI) -> None:
    """Register the exception handlers on ``app``."""

    @app.exception_handler(CatalogError)
    async def _catalog_error(_request: Request, exc: CatalogError):
        return error_response(STATUS.get(type(exc), 422), exc.code, exc.message, field=exc.field)

    @app.exception_handler(RequestValidationError)
    async def _validation_error(_request: Request, exc: RequestValidationError):
        details = _jsonable(list(exc.errors()))
        return error_response(422, "invalid", _validation_message(details), details=details)

    @app.exception_handler(HTTPException)
    async def _http_error(_request: Request, exc: HTTPException):
        codes = {
            401: "unauthorized",
            403: "forbidden",
            404: "not_found",
            405: "method_not_allowed",
            409: "conflict",
            413: "too_large",
            415: "unsupported_media_type",
            422: "invalid",
            503: "unavailable",
        }
        return error_response(
            exc.status_code,
            codes.get(exc.status_code, "error"),
            str(exc.detail),
            headers=getattr(exc, "headers", None),
        )

    @app.exception_handler(BlobNotFound)
    async def _blob_missing(_request: Request, exc: BlobNotFound):
        return blob_missing_response(exc)

    from starlette.requests import ClientDisconnect

    @app.exception_handler(ClientDisconnect)
    async def _client_gone(request: Request, _exc: ClientDisconnect):
        # the client hung up while its body streamed in (an interrupted upload): nothing was
        # stored, and it is not a server fault -- no traceback in the log (it used to be one)
        log.info("client disconnected during %s %s", request.method, request.url.path)
        return error_response(
            400, "client_disconnected", "the client disconnected before its request body arrived"
        )

    @app.exception_handler(Exception)
    async def _internal(_request: Request, exc: Exception):
        log.exception("internal error")
        return error_response(500, "internal", "internal error (logged on the server)")

    @app.exception_handler(DataError)
    async def _data_error(_request: Request, exc: DataError):
        # a value the database cannot hold (e.g. an integer out of range): bad input, not a 500
        return error_response(422, "invalid", "a value is out of the range the catalogue can store")

    @app.exception_handler(OperationalError)
    @app.exception_handler(InterfaceError)
    async def _database_down(_request: Request, exc: DBAPIError):
        if isinstance(exc.orig, _CONCURRENCY_ERRORS):  # the database is up; a concurrent change won
            return error_response(
                409,
                "conflict",
                "a concurrent change to the same data won; retry the request",
                headers={"Retry-After": "1"},
            )
        log.error("database unavailable: %s", type(exc.orig).__name__ if exc.orig else exc)
        return error_response(
            503,
            "database_unavailable",
            "the catalogue database is unavailable; try again later",
            headers={"Retry-After": "5"},
        )
