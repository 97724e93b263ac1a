"""FastAPI dependencies as ``Annotated`` aliases: settings, session, blob store, job runner, auth.

Tests override ``get_session`` and friends with ``app.dependency_overrides``; routes only see
the aliases (``SessionDep``, ``BlobsDep``, ``RunnerDep``, ``WriteKey``, ``ReadAccess``, and
``FragmentDep`` / ``EnsembleDep`` that load the path's resource or answer 404).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request, Security
from fastapi.security import APIKeyHeader
from sqlalchemy.orm import Session

from services.api.common import Id
from services.catalog.auth import service as auth
from services.catalog.blobs.store import BlobStore
from services.catalog.db import committing
from services.catalog.ensembles import creation as ensembles
from services.catalog.ensembles.models import Ensemble
from services.catalog.fragments import service as fragments
from services.catalog.fragments.models import Fragment
from services.catalog.jobs.runner import JobRunner
from services.catalog.settings import Settings


def get_settings_dep(request: Request) -> Settings:
    return request.app.state.settings


def get_session(request: Request) -> Iterator[Session]:
    """A session per request: committed when the route returns, rolled back on error.

    Used with ``scope="function"``: the commit happens BEFORE the response is sent. FastAPI's
    default scope ends a yield dependency after the response, so a client got 201 (or 204) for a
    write not yet committed: a GET right after could answer 404, and a failed commit was
    invisible to the client.
    """
    with committing(request.app.state.sessions()) as session:
        yield session


def get_blobs(request: Request) -> BlobStore:
    return request.app.state.blobs


def get_runner(request: Request) -> JobRunner:
    return request.app.state.runner


SettingsDep = Annotated[Settings, Depends(get_settings_dep)]
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
BlobsDep = Annotated[BlobStore, Depends(get_blobs)]
RunnerDep = Annotated[JobRunner, Depends(get_runner)]

#: The API-key security scheme of the OpenAPI document (Swagger's Authorize button; generated
#: clients send the header). ``auto_error=False``: a missing key is answered by ``_check_key``
#: with the catalogue's 401 body, and reads stay open unless the settings require a key.
API_KEY_HEADER = APIKeyHeader(
    name="X-API-Key",
    scheme_name="APIKeyHeader",
    description="API key from `fragcat apikey create` (writes; reads if FRAGCAT_REQUIRE_API_KEY_FOR_READS)",
    auto_error=False,
)
_KEY_HEADER = Security(API_KEY_HEADER)


def _check_key(session: Session, key: str | None) -> str:
    if not key:
        raise HTTPException(
            401,
            "this request needs an API key in the X-API-Key header",
            headers={"WWW-Authenticate": "X-API-Key"},
        )
    name = auth.verify_key(session=session, key=key)
    if name is None:
        raise HTTPException(
            401, "the API key is not valid (unknown or revoked)", headers={"WWW-Authenticate": "X-API-Key"}
        )
    return name


def require_write_key(
    request: Request, session: SessionDep, x_api_key: Annotated[str | None, _KEY_HEADER]
) -> str:
    """Writes always need a valid key; returns the key's name (also ``request.state.api_key_name``,
    which the audit log records)."""
    name = _check_key(session, x_api_key)
    request.state.api_key_name = name
    return name


def read_access(
    request: Request,
    settings: SettingsDep,
    session: SessionDep,
    x_api_key: Annotated[str | None, _KEY_HEADER],
) -> str | None:
    """Reads are open unless ``FRAGCAT_REQUIRE_API_KEY_FOR_READS`` is set."""
    if settings.require_api_key_for_reads:
        name = _check_key(session, x_api_key)
        request.state.api_key_name = name
        return name
    return None


def check_owner(session: Session, row, key_name: str, what: str) -> None:
    """403 unless ``key_name`` created ``row`` (its ``owner_key``) or is an admin key."""
    auth.check_owner(session=session, owner_key=getattr(row, "owner_key", None), key_name=key_name, what=what)


WriteKey = Annotated[str, Depends(require_write_key)]
ReadAccess = Annotated[str | None, Depends(read_access)]


def require_json(request: Request) -> None:
    """415 unless the request says its body is JSON (``application/json`` or ``*/*+json``).

    Without this a form or text body reached the JSON model and came back as a puzzling 422
    ("Input should be a valid dictionary"); a request with no content type is parsed as JSON.
    """
    ctype = request.headers.get("content-type")
    if ctype is None:
        return
    main = ctype.split(";", 1)[0].strip().lower()
    if main != "application/json" and not (main.startswith("application/") and main.endswith("+json")):
        raise HTTPException(
            415, f"{request.method} {request.url.path} takes application/json, not {main or 'an empty type'}"
        )


JsonBody = Depends(require_json)


def get_fragment_dep(fragment_id: Id, session: SessionDep) -> Fragment:
    """The fragment of the path's ``fragment_id`` (404 if unknown)."""
    return fragments.get_fragment(session=session, fragment_id=fragment_id)


def get_ensemble_dep(ensemble_id: Id, session: SessionDep) -> Ensemble:
    """The ensemble of the path's ``ensemble_id`` (404 if unknown)."""
    return ensembles.get_ensemble(session=session, ensemble_id=ensemble_id)


FragmentDep = Annotated[Fragment, Depends(get_fragment_dep)]
EnsembleDep = Annotated[Ensemble, Depends(get_ensemble_dep)]
