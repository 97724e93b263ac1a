"""``/fragments/{id}/aero-databases``: build (202), import a CSV, status, coefficients (JSON or CSV)."""

from __future__ import annotations

import io
from typing import Annotated, Literal

from fastapi import APIRouter, BackgroundTasks, Query, Request, Response
from fastapi.concurrency import run_in_threadpool

from services.api.aero.schemas import (
    AeroDatabaseCreate,
    AeroDatabasePublic,
    AeroDatabasesPublic,
    CoefficientsPublic,
)
from services.api.common import Id, Limit, Offset, queued
from services.api.deps import (
    BlobsDep,
    FragmentDep,
    JsonBody,
    ReadAccess,
    RunnerDep,
    SessionDep,
    SettingsDep,
    WriteKey,
    check_owner,
)
from services.api.errors import ErrorBody
from services.catalog.aero import service
from services.catalog.errors import Invalid

router = APIRouter(prefix="/fragments/{fragment_id}", tags=["aero databases"])

_IMPORT_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["file"],
                    "properties": {
                        "file": {
                            "type": "string",
                            "format": "binary",
                            "description": "coefficient table CSV (as GET .../coefficients?format=csv)",
                        },
                        "mach": {
                            "type": "number",
                            "description": "Mach number, when the file has no mach column",
                        },
                        "reference_area_m2": {
                            "type": "number",
                            "description": "overrides the file's A_r, m^2",
                        },
                        "reference_length_m": {
                            "type": "number",
                            "description": "overrides the file's L_r, m",
                        },
                    },
                }
            }
        },
    }
}


def _optional_positive(form, key: str) -> float | None:
    raw = form.get(key)
    if raw is None or (isinstance(raw, str) and not raw.strip()):
        return None
    try:
        value = float(raw)
    except (TypeError, ValueError):
        raise Invalid(f"{key} must be a number, got {str(raw)[:50]!r}", field=key) from None
    if not (value > 0 and value < float("inf")):
        raise Invalid(f"{key} must be a finite positive number, got {value}", field=key)
    return value


@router.post(
    "/aero-databases",
    status_code=202,
    dependencies=[JsonBody],
    response_model=AeroDatabasePublic,
    summary="Compute a coefficient table (202; poll the returned url for progress)",
    responses={
        200: {"model": AeroDatabasePublic, "description": "the same table was requested before"},
        404: {"model": ErrorBody},
    },
)
def create_aero_database(
    fragment_id: Id,
    body: AeroDatabaseCreate,
    response: Response,
    session: SessionDep,
    blobs: BlobsDep,
    runner: RunnerDep,
    settings: SettingsDep,
    background: BackgroundTasks,
    key: WriteKey,
    fragment: FragmentDep,
) -> AeroDatabasePublic:
    row, created, job_ids = service.create_computed(
        session=session,
        blobs=blobs,
        fragment=fragment,
        method=body.method,
        mach=body.mach,
        step_deg=body.step_deg,
        symmetry=body.symmetry,
        options=body.options,
        reference_area_m2=body.reference_area_m2,
        reference_length_m=body.reference_length_m,
        chunk_directions=settings.aero_chunk_directions,
        max_points=settings.max_table_points,
    )
    if created:
        row.owner_key = key
    return queued(
        AeroDatabasePublic.of,
        row,
        response,
        session=session,
        background=background,
        runner=runner,
        job_ids=job_ids,
        created=created,
    )


@router.post(
    "/aero-databases:import",
    status_code=201,
    response_model=AeroDatabasePublic,
    openapi_extra=_IMPORT_BODY,
    summary="Import a table computed elsewhere (CSV), validated",
    responses={200: {"model": AeroDatabasePublic}, 404: {"model": ErrorBody}, 413: {"model": ErrorBody}},
)
async def import_aero_database(
    fragment_id: Id,
    request: Request,
    response: Response,
    session: SessionDep,
    blobs: BlobsDep,
    settings: SettingsDep,
    key: WriteKey,
    fragment: FragmentDep,
) -> AeroDatabasePublic:
    session.commit()  # no transaction (SQLite: no write lock) held while the upload streams in
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype == "multipart/form-data":
        form = await request.form(max_files=1, max_fields=5, max_part_size=settings.max_upload_bytes)
        upload = form.get("file")
        if upload is None or isinstance(upload, str):
            raise Invalid("the multipart body needs a 'file' field with the CSV table", field="file")
        data, filename = await upload.read(), upload.filename or "table.csv"
        overrides = {
            k: _optional_positive(form, k) for k in ("mach", "reference_area_m2", "reference_length_m")
        }
    elif ctype in ("text/csv", "text/plain"):
        data, filename, overrides = await request.body(), "table.csv", {}
    else:
        raise Invalid(
            f"send the CSV as multipart/form-data (field 'file') or text/csv, not {ctype or 'nothing'}",
            field="file",
        )
    row, created = await run_in_threadpool(
        service.import_csv,
        session=session,
        blobs=blobs,
        fragment=fragment,
        data=data,
        filename=filename,
        **overrides,
    )
    if created:
        row.owner_key = key
    out = AeroDatabasePublic.of(row)
    response.status_code = 201 if created else 200
    response.headers["Location"] = out.url
    return out


@router.get("/aero-databases", response_model=AeroDatabasesPublic)
def list_aero_databases(
    fragment_id: Id,
    session: SessionDep,
    _read: ReadAccess,
    _fragment: FragmentDep,
    offset: Offset = 0,
    limit: Limit = 50,
) -> AeroDatabasesPublic:
    rows, count = service.list_databases(session=session, fragment_id=fragment_id, offset=offset, limit=limit)
    return AeroDatabasesPublic(
        data=[AeroDatabasePublic.of(r) for r in rows], count=count, offset=offset, limit=limit
    )


@router.get(
    "/aero-databases/{aero_database_id}",
    response_model=AeroDatabasePublic,
    responses={404: {"model": ErrorBody}},
)
def get_aero_database(
    fragment_id: Id, aero_database_id: Id, session: SessionDep, _read: ReadAccess
) -> AeroDatabasePublic:
    row = service.get_database(session=session, fragment_id=fragment_id, aero_database_id=aero_database_id)
    return AeroDatabasePublic.of(row)


@router.delete(
    "/aero-databases/{aero_database_id}",
    status_code=204,
    response_class=Response,
    responses={404: {"model": ErrorBody}, 409: {"model": ErrorBody}},
    summary="Delete a table (409 while ensembles use it, unless force=true deletes them too)",
)
def delete_aero_database(
    fragment_id: Id,
    aero_database_id: Id,
    session: SessionDep,
    key: WriteKey,
    force: Annotated[bool, Query(description="also delete the ensembles that use it")] = False,
) -> Response:
    row = service.get_database(session=session, fragment_id=fragment_id, aero_database_id=aero_database_id)
    check_owner(session, row, key, f"coefficient table {row.id}")
    service.delete_database(session=session, row=row, force=force)
    return Response(status_code=204)


@router.get(
    "/aero-databases/{aero_database_id}/coefficients",
    response_model=CoefficientsPublic,
    responses={
        200: {"content": {"text/csv": {}}},
        404: {"model": ErrorBody},
        409: {"model": ErrorBody, "description": "the table is not ready yet"},
    },
)
def get_coefficients(
    fragment_id: Id,
    aero_database_id: Id,
    session: SessionDep,
    blobs: BlobsDep,
    _read: ReadAccess,
    format: Annotated[Literal["json", "csv"], Query(description="json or csv")] = "json",
):
    from fragmodel.aero import COEFFICIENT_NAMES

    row = service.get_database(session=session, fragment_id=fragment_id, aero_database_id=aero_database_id)
    table = service.load_table(blobs=blobs, row=row)
    if format == "csv":
        data = io.BytesIO()  # written in memory (fragmodel.aero.csvio takes file-like objects)
        table.to_csv(data)
        return Response(
            data.getvalue(),
            media_type="text/csv",
            headers={"Content-Disposition": f'attachment; filename="aero-database-{row.id}.csv"'},
        )
    return CoefficientsPublic(
        mach=table.mach.tolist(),
        alpha_deg=table.alpha_deg.tolist(),
        beta_deg=table.beta_deg.tolist(),
        columns=list(COEFFICIENT_NAMES),
        coefficients=table.coefficients.tolist(),
        reference_area_m2=table.reference_area_m2,
        reference_length_m=table.reference_length_m,
        moment_center_m=table.moment_center_m.tolist(),
        flags=table.flags,
    )
