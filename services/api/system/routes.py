"""``/health`` (database, blob store and job runner reachable) and ``/version``.

With ``FRAGCAT_REQUIRE_API_KEY_FOR_READS`` a caller without a valid key gets only the status
(``{"status": "ok"}``, 200 or 503 as before: enough for a load balancer or the compose
healthcheck); the checks' details, the blob directory among them, need the key.
"""

from __future__ import annotations

import platform

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from pydantic import BaseModel
from sqlalchemy import text

from services.catalog.auth import service as auth
from services.catalog.blobs.store import BlobNotFound
from services.catalog.hashing import MODEL_VERSION

router = APIRouter(tags=["system"])


class Health(BaseModel):
    status: str
    database: dict | None = None  # the details: absent for a caller without a key when reads need one
    blob_store: dict | None = None
    job_runner: dict | None = None


class Version(BaseModel):
    model_version: str
    api_version: str
    python: str
    database_dialect: str
    aero_methods: list[str]


def _key_is_valid(state, key: str | None) -> bool:
    if not key:
        return False
    try:
        with state.sessions() as session:
            return auth.verify_key(session=session, key=key) is not None
    except Exception:  # no database, no verified key: the caller gets the status only
        return False


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(request: Request):
    """200 when the database, the blob store and the job runner all answer; 503 (same body) if not.

    The blob store must also hold the newest and oldest blob the catalogue records (a store
    started from the wrong directory is empty: it answers, but every read would fail). When
    reads need a key, a caller without one gets ``{"status": ...}`` only."""
    state = request.app.state
    db: dict[str, bool | str] = {"ok": True}
    try:
        with state.sessions() as session:
            session.execute(text("SELECT 1"))
    except Exception as exc:  # any failure means "not reachable" here
        db = {"ok": False, "error": type(exc).__name__}
    blob = {"ok": True, "location": getattr(state.blobs.backend, "location", None)}
    try:
        state.blobs.backend.check()
        if db["ok"]:  # is this the store the catalogue was written to? (a known blob is readable)
            with state.sessions() as session:
                blob.update(state.blobs.check_known(session=session))
    except BlobNotFound as exc:
        blob = {
            "ok": False,
            "location": exc.location,
            "error": f"blob {exc.sha256} recorded in the catalogue is missing from {exc.location} "
            "(FRAGCAT_BLOB_DIR points at the wrong directory?)",
        }
    except Exception as exc:
        blob = {"ok": False, "location": blob["location"], "error": str(exc)[:200]}
    runner = state.runner.health()
    ok = db["ok"] and blob["ok"] and runner.get("ok", False)
    status = "ok" if ok else "degraded"
    code = 200 if ok else 503
    key = request.headers.get("x-api-key")  # read here, not declared: /health never answers 401
    if state.settings.require_api_key_for_reads and not _key_is_valid(state, key):
        return JSONResponse({"status": status}, status_code=code)
    body = Health(status=status, database=db, blob_store=blob, job_runner=runner)
    return JSONResponse(body.model_dump(), status_code=code)


@router.get("/version", response_model=Version)
def version(request: Request) -> Version:
    from services.catalog.aero.service import available_methods

    url = request.app.state.settings.database_url_value
    return Version(
        aero_methods=available_methods(),
        model_version=MODEL_VERSION,
        api_version="1",
        python=platform.python_version(),
        database_dialect=url.split(":", 1)[0].split("+", 1)[0],
    )
