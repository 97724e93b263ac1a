"""``/fragments``: create (``POST /fragments`` JSON mass properties, ``POST /fragments:upload``
multipart mesh upload), list, get, mesh, patch, delete."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from pydantic import ValidationError
from sqlalchemy.orm import Session

from services.api.common import Limit, Offset
from services.api.deps import (
    BlobsDep,
    FragmentDep,
    JsonBody,
    ReadAccess,
    SessionDep,
    SettingsDep,
    WriteKey,
    check_owner,
)
from services.api.errors import ErrorBody
from services.api.fragments.schemas import (
    FragmentCreate,
    FragmentPublic,
    FragmentsPublic,
    FragmentUpdate,
    FragmentUpload,
    upload_form_schema,
)
from services.catalog.blobs.store import BlobStore
from services.catalog.errors import Invalid
from services.catalog.fragments import service
from services.catalog.fragments.models import Fragment
from services.catalog.fragments.service import SORTABLE, MassPropertiesInput, MeshUpload
from services.catalog.settings import Settings

router = APIRouter(prefix="/fragments", tags=["fragments"])

#: one request content type per operation (openapi-python-client 0.29 cannot generate an
#: operation with two: its bug #1451)
_JSON_BODY = {
    "requestBody": {
        "required": True,
        # untitled, so that generators name it after the operation (CreateFragmentBody), as the
        # upload's form (UploadFragmentBody)
        "content": {
            "application/json": {
                "schema": {k: v for k, v in FragmentCreate.model_json_schema().items() if k != "title"}
            }
        },
    }
}
_UPLOAD_BODY = {
    "requestBody": {"required": True, "content": {"multipart/form-data": {"schema": upload_form_schema()}}}
}
_CREATE_RESPONSES: dict[int | str, dict] = {
    200: {"model": FragmentPublic, "description": "the same fragment already exists"},
    409: {"model": ErrorBody},
    413: {"model": ErrorBody},
    415: {"model": ErrorBody},
}


def _form_text(form, key: str) -> str | None:
    raw = form.get(key)
    if raw is None:
        return None
    if not isinstance(raw, str):
        raise Invalid(f"{key} must be a text field, not a file", field=key)
    return raw.strip() or None  # an empty field is an absent one


def _upload_fields(form) -> FragmentUpload:
    """The form's text fields validated by :class:`FragmentUpload` (the limits of the JSON body);
    a refusal names the first bad field."""
    values: dict[str, object] = {k: _form_text(form, k) for k in FragmentUpload.model_fields}
    tags = values["tags"]
    if isinstance(tags, str):
        values["tags"] = [t for t in tags.split(",") if t.strip()]
    try:
        return FragmentUpload.model_validate({k: v for k, v in values.items() if v is not None})
    except ValidationError as exc:
        err = exc.errors()[0]
        field = str(err["loc"][0]) if err["loc"] else "body"
        if err["type"] == "missing":
            hint = " (m, cm, mm or in)" if field == "length_unit" else ""
            raise Invalid(f"{field} is required{hint}", field=field) from None
        where = ".".join(map(str, err["loc"]))
        got = str(err.get("input"))[:50]
        raise Invalid(f"{where}: {err['msg']}, got {got!r}", field=field) from None


async def _from_mesh_form(
    request: Request, session: Session, blobs: BlobStore, settings: Settings
) -> tuple[Fragment, bool]:
    form = await request.form(max_files=1, max_fields=20, max_part_size=settings.max_upload_bytes)
    mesh = form.get("mesh")
    if mesh is None or isinstance(mesh, str):
        raise Invalid("the multipart body needs a 'mesh' file field", field="mesh")
    fields = _upload_fields(form)
    upload = MeshUpload(
        data=await mesh.read(),
        filename=mesh.filename or "mesh",
        length_unit=fields.length_unit,
        density_kg_m3=fields.density_kg_m3,
        name=fields.name,
        material=fields.material,
        tags=tuple(fields.tags),
        notes=fields.notes,
        allow_implausible=fields.allow_implausible,
    )
    return await run_in_threadpool(
        service.create_from_mesh,
        session=session,
        blobs=blobs,
        upload=upload,
        max_faces=settings.max_mesh_faces,
    )


async def _from_json(request: Request, session: Session) -> tuple[Fragment, bool]:
    try:
        payload = FragmentCreate.model_validate(json.loads(await request.body() or b"null"))
    except (ValidationError, ValueError) as exc:
        raise Invalid(f"invalid fragment JSON: {_brief(exc)}", field=_first_field(exc)) from None
    fragment_in = MassPropertiesInput(**{**payload.model_dump(), "tags": tuple(payload.tags)})
    return await run_in_threadpool(
        service.create_from_mass_properties, session=session, fragment_in=fragment_in
    )


def _created(response: Response, row: Fragment, created: bool, key: str) -> FragmentPublic:
    if created:
        row.owner_key = key  # committed with the request's session
    else:
        response.status_code = 200
    response.headers["Location"] = f"/fragments/{row.id}"
    return FragmentPublic.of(row)


def _content_type(request: Request) -> str:
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


@router.post(
    "",
    status_code=201,
    response_model=FragmentPublic,
    openapi_extra=_JSON_BODY,
    summary="Create a fragment from its mass properties (JSON)",
    # 400: a malformed multipart body (still accepted here at runtime, see the description)
    responses={**_CREATE_RESPONSES, 400: {"model": ErrorBody}},
)
async def create_fragment(
    request: Request,
    response: Response,
    session: SessionDep,
    blobs: BlobsDep,
    settings: SettingsDep,
    key: WriteKey,
) -> FragmentPublic:
    """Store the given mass properties (SI units). 201 for a new fragment, 200 with the existing
    one for a repeat; 422 naming the field for an implausible fragment (a unit slip) unless
    ``allow_implausible`` is true.

    A mesh upload is ``POST /fragments:upload``. A ``multipart/form-data`` mesh upload sent to
    ``POST /fragments`` is still accepted, exactly as ``POST /fragments:upload`` takes it (this
    operation took both before; the document now gives each operation one content type, so that
    generated clients work)."""
    # End the key check's transaction before the body streams in: a slow 50 MB upload must not
    # hold a transaction open (on SQLite, the database's single write lock) for its duration.
    session.commit()
    ctype = _content_type(request)
    if ctype == "application/json":
        row, created = await _from_json(request, session)
    elif ctype == "multipart/form-data":  # the mesh upload's former address, kept for old callers
        row, created = await _from_mesh_form(request, session, blobs, settings)
    else:
        raise HTTPException(
            415,
            "POST /fragments takes application/json (mass properties); a mesh upload is "
            f"multipart/form-data to POST /fragments:upload; not {ctype or 'no content type'}",
        )
    return _created(response, row, created, key)


@router.post(
    ":upload",
    status_code=201,
    response_model=FragmentPublic,
    openapi_extra=_UPLOAD_BODY,
    summary="Create a fragment from a mesh upload (multipart)",
    responses=_CREATE_RESPONSES,
)
async def upload_fragment(
    request: Request,
    response: Response,
    session: SessionDep,
    blobs: BlobsDep,
    settings: SettingsDep,
    key: WriteKey,
) -> FragmentPublic:
    """Multipart form: the ``mesh`` file (STL, OBJ or PLY; at most ``FRAGCAT_MAX_MESH_FACES``
    faces, 413 above, counted before any geometry runs), ``length_unit``, ``density_kg_m3`` and
    optional ``name``, ``material``, ``tags`` (comma-separated), ``notes``, ``allow_implausible``.
    The server computes the mass properties. 201 for a new fragment, 200 with the existing one for
    a repeat (same bytes, unit and density); 422 naming the field for an implausible fragment (a
    mm mesh sent as m, a density in g/cm^3) unless ``allow_implausible`` is true. A refused upload
    stores nothing."""
    session.commit()  # as in create_fragment: no transaction open while the upload streams in
    ctype = _content_type(request)
    if ctype != "multipart/form-data":
        raise HTTPException(
            415,
            "POST /fragments:upload takes multipart/form-data (a mesh file and its fields); mass "
            f"properties are application/json to POST /fragments; not {ctype or 'no content type'}",
        )
    row, created = await _from_mesh_form(request, session, blobs, settings)
    return _created(response, row, created, key)


def _brief(exc: Exception) -> str:
    if isinstance(exc, ValidationError):
        return "; ".join(f"{'.'.join(map(str, e['loc'])) or 'body'}: {e['msg']}" for e in exc.errors()[:5])
    return str(exc)


def _first_field(exc: Exception) -> str:
    """The top-level field of the first validation error (``body`` for unparsable JSON)."""
    if isinstance(exc, ValidationError) and exc.errors() and exc.errors()[0]["loc"]:
        return str(exc.errors()[0]["loc"][0])
    return "body"


@router.get("", response_model=FragmentsPublic, summary="List fragments with filters, sorting and pagination")
def list_fragments(
    session: SessionDep,
    _read: ReadAccess,
    offset: Offset = 0,
    limit: Limit = 50,
    mass_min_kg: Annotated[float | None, Query(ge=0, allow_inf_nan=False)] = None,
    mass_max_kg: Annotated[float | None, Query(ge=0, allow_inf_nan=False)] = None,
    length_min_m: Annotated[
        float | None, Query(ge=0, allow_inf_nan=False, description="characteristic length, m")
    ] = None,
    length_max_m: Annotated[float | None, Query(ge=0, allow_inf_nan=False)] = None,
    tag: Annotated[str | None, Query(max_length=64)] = None,
    material: Annotated[str | None, Query(max_length=100)] = None,
    name: Annotated[str | None, Query(max_length=200, description="case-insensitive substring")] = None,
    sort: Annotated[
        str,
        Query(pattern="^-?(" + "|".join(SORTABLE) + ")$", description="column, '-' prefix for descending"),
    ] = "id",
) -> FragmentsPublic:
    rows, count = service.list_fragments(
        session=session,
        mass_min_kg=mass_min_kg,
        mass_max_kg=mass_max_kg,
        length_min_m=length_min_m,
        length_max_m=length_max_m,
        tag=tag,
        material=material,
        name=name,
        sort=sort,
        offset=offset,
        limit=limit,
    )
    return FragmentsPublic(data=[FragmentPublic.of(r) for r in rows], count=count, offset=offset, limit=limit)


@router.get("/{fragment_id}", response_model=FragmentPublic, responses={404: {"model": ErrorBody}})
def get_fragment(_read: ReadAccess, fragment: FragmentDep) -> FragmentPublic:
    return FragmentPublic.of(fragment)


@router.get(
    "/{fragment_id}/mesh",
    responses={404: {"model": ErrorBody}, 200: {"content": {"application/octet-stream": {}}}},
    response_class=Response,
    summary="The uploaded mesh file, byte for byte",
)
def get_mesh(session: SessionDep, blobs: BlobsDep, _read: ReadAccess, row: FragmentDep) -> Response:
    from services.catalog.errors import NotFound

    if not row.mesh_sha256:
        raise NotFound(f"fragment {row.id} was given by its mass properties and has no mesh")
    blob = blobs.row(session=session, sha256=row.mesh_sha256)
    media_type = blob.media_type if blob else "application/octet-stream"
    return Response(
        blobs.get(row.mesh_sha256),
        media_type=media_type,
        headers={
            "Content-Disposition": f'attachment; filename="{row.mesh_filename or "mesh"}"',
            "ETag": f'"{row.mesh_sha256}"',
        },
    )


@router.patch(
    "/{fragment_id}",
    response_model=FragmentPublic,
    responses={404: {"model": ErrorBody}, 415: {"model": ErrorBody}},
    dependencies=[JsonBody],
)
def update_fragment(
    fragment_in: FragmentUpdate, session: SessionDep, key: WriteKey, row: FragmentDep
) -> FragmentPublic:
    check_owner(session, row, key, f"fragment {row.id}")
    row = service.update_fragment(session=session, fragment=row, **fragment_in.model_dump(exclude_unset=True))
    return FragmentPublic.of(row)


@router.delete(
    "/{fragment_id}",
    status_code=204,
    response_class=Response,
    responses={404: {"model": ErrorBody}, 409: {"model": ErrorBody}},
)
def delete_fragment(
    session: SessionDep,
    key: WriteKey,
    row: FragmentDep,
    force: Annotated[bool, Query(description="also delete its aero databases and ensembles")] = False,
) -> Response:
    check_owner(session, row, key, f"fragment {row.id}")
    service.delete_fragment(session=session, fragment=row, force=force)
    return Response(status_code=204)
