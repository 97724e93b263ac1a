"""``/hazard-studies``: create (202), status, summary (hazard.json), map (hazard.nc), members
(Parquet / CSV), figures, every file of ``fragmodel hazard``, extend, delete."""

from __future__ import annotations

import io
from typing import Annotated, Any, Literal

from fastapi import APIRouter, BackgroundTasks, Depends, Query, Response

from fragmodel.hazard.criteria import HAZARDOUS_ENERGY_J
from fragmodel.textsafe import csv_cell
from services.api.common import Id, Limit, Offset, queued
from services.api.deps import (
    BlobsDep,
    JsonBody,
    ReadAccess,
    RunnerDep,
    SessionDep,
    SettingsDep,
    WriteKey,
    check_owner,
)
from services.api.errors import ErrorBody
from services.api.hazard.schemas import (
    HazardRankingPublic,
    HazardRankingRow,
    HazardStudiesPublic,
    HazardStudyCreate,
    HazardStudyExtend,
    HazardStudyPublic,
    HazardSummary,
)
from services.catalog.errors import Invalid
from services.catalog.hazard import ranking, service
from services.catalog.hazard.models import HazardStudy

router = APIRouter(tags=["hazard"])

_404: dict[int | str, dict[str, Any]] = {404: {"model": ErrorBody}}
_FILE = {**_404, 409: {"model": ErrorBody, "description": "the study is not assembled yet"}}


def get_study_dep(study_id: Id, session: SessionDep) -> HazardStudy:
    """The hazard study of the path's ``study_id`` (404 if unknown)."""
    return service.get_study(session=session, study_id=study_id)


StudyDep = Annotated[HazardStudy, Depends(get_study_dep)]


@router.post(
    "/hazard-studies",
    status_code=202,
    dependencies=[JsonBody],
    response_model=HazardStudyPublic,
    summary="Run a hazard study of a detonation (202; poll the returned url)",
    responses={
        200: {"model": HazardStudyPublic, "description": "the same study was submitted before"},
        404: {"model": ErrorBody, "description": "a catalogue shape's fragment or table is unknown"},
        409: {"model": ErrorBody, "description": "a catalogue shape's table is not ready"},
    },
)
def create_hazard_study(
    body: HazardStudyCreate,
    response: Response,
    session: SessionDep,
    runner: RunnerDep,
    settings: SettingsDep,
    background: BackgroundTasks,
    key: WriteKey,
) -> HazardStudyPublic:
    row, created, job_ids = service.create_study(
        session=session, tree=body.tree(), max_members=settings.max_hazard_members
    )
    if created:
        row.owner_key = key
    return queued(
        HazardStudyPublic.of,
        row,
        response,
        session=session,
        background=background,
        runner=runner,
        job_ids=job_ids,
        created=created,
    )


@router.get("/hazard-studies", response_model=HazardStudiesPublic)
def list_hazard_studies(
    session: SessionDep,
    _read: ReadAccess,
    offset: Offset = 0,
    limit: Limit = 50,
    status: Literal["queued", "running", "done", "failed"] | None = None,
) -> HazardStudiesPublic:
    rows, count = service.list_studies(session=session, status=status, offset=offset, limit=limit)
    return HazardStudiesPublic(
        data=[HazardStudyPublic.of(r) for r in rows], count=count, offset=offset, limit=limit
    )


@router.get("/hazard-studies/{study_id}", response_model=HazardStudyPublic, responses=_404)
def get_hazard_study(_read: ReadAccess, study: StudyDep) -> HazardStudyPublic:
    return HazardStudyPublic.of(study)


@router.delete(
    "/hazard-studies/{study_id}",
    status_code=204,
    response_class=Response,
    responses=_404,
    summary="Delete a hazard study with its members and files (running batches stop)",
)
def delete_hazard_study(session: SessionDep, key: WriteKey, study: StudyDep) -> Response:
    check_owner(session, study, key, f"hazard study {study.id}")
    service.delete_study(session=session, study=study)
    return Response(status_code=204)


@router.post(
    "/hazard-studies/{study_id}/extend",
    status_code=202,
    dependencies=[JsonBody],
    response_model=HazardStudyPublic,
    responses={**_404, 409: {"model": ErrorBody}},
    summary="Fly more members: the ones flown are kept; the result is the larger study's",
)
def extend_hazard_study(
    body: HazardStudyExtend,
    response: Response,
    session: SessionDep,
    runner: RunnerDep,
    settings: SettingsDep,
    background: BackgroundTasks,
    _key: WriteKey,
    study: StudyDep,
) -> HazardStudyPublic:
    job_ids = service.extend_study(
        session=session,
        study=study,
        additional=body.additional,
        max_members=settings.max_hazard_members,
        batch=settings.hazard_batch_size,
    )
    session.refresh(study)
    return queued(
        HazardStudyPublic.of,
        study,
        response,
        session=session,
        background=background,
        runner=runner,
        job_ids=job_ids,
    )


@router.get(
    "/hazard-studies/{study_id}/summary",
    response_model=HazardSummary,
    responses=_FILE,
    summary="hazard.json: the distances with their intervals, the baselines, the warnings",
)
def get_hazard_summary(_read: ReadAccess, study: StudyDep) -> Any:
    service.require_assembled(study)
    return study.summary


def _file(blobs, study: HazardStudy, name: str, media_type: str) -> Response:
    data = service.output(blobs=blobs, study=study, name=name)
    return Response(
        data,
        media_type=media_type,
        headers={"Content-Disposition": f'attachment; filename="hazard-study-{study.id}-{name}"'},
    )


@router.get(
    "/hazard-studies/{study_id}/map.nc",
    response_class=Response,
    responses={**_FILE, 200: {"content": {"application/x-netcdf": {}}}},
    summary="hazard.nc: the maps over (range_m, azimuth_deg), CF units and cell areas",
)
def get_hazard_map(blobs: BlobsDep, _read: ReadAccess, study: StudyDep) -> Response:
    return _file(blobs, study, "hazard.nc", "application/x-netcdf")


@router.get(
    "/hazard-studies/{study_id}/members",
    response_class=Response,
    responses={
        **_FILE,
        200: {"content": {"application/vnd.apache.parquet": {}, "text/csv": {}}},
    },
    summary="The simulated fragments: members.parquet (crossings as list columns) or CSV (one row "
    "per member, without the crossings: crossings.parquet has them)",
)
def get_hazard_members(
    blobs: BlobsDep,
    _read: ReadAccess,
    study: StudyDep,
    format: Literal["parquet", "csv"] = "parquet",
) -> Response:
    if format == "parquet":
        return _file(blobs, study, "members.parquet", "application/vnd.apache.parquet")
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    table = pq.read_table(io.BytesIO(service.output(blobs=blobs, study=study, name="members.parquet")))
    flat = [
        name
        for name, typ in zip(table.column_names, table.schema.types, strict=True)
        if not pa.types.is_list(typ) and not pa.types.is_large_list(typ)
    ]
    table = table.select(flat)
    for i, typ in enumerate(table.schema.types):  # shape names are the user's text (CSV injection)
        if pa.types.is_string(typ) or pa.types.is_large_string(typ):
            safe = [None if v is None else csv_cell(v) for v in table.column(i).to_pylist()]
            table = table.set_column(i, table.schema.field(i), pa.array(safe, type=typ))
    out = io.BytesIO()
    pacsv.write_csv(table, out)
    return Response(
        out.getvalue(),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="hazard-study-{study.id}-members.csv"'},
    )


@router.get(
    "/hazard-studies/{study_id}/figures/{name}.png",
    response_class=Response,
    responses={**_FILE, 200: {"content": {"image/png": {}}}},
    summary="A figure of the study (the fig_*.png of `fragmodel hazard`; names in the study's figures)",
)
def get_hazard_figure(name: str, blobs: BlobsDep, _read: ReadAccess, study: StudyDep) -> Response:
    return _file(blobs, study, f"{name}.png", "image/png")


@router.get(
    "/hazard-studies/{study_id}/files/{name}",
    response_class=Response,
    responses={**_FILE, 200: {"content": {"application/octet-stream": {}}}},
    summary="Any file of `fragmodel hazard` for the study (names in the study's files)",
)
def get_hazard_file(name: str, blobs: BlobsDep, _read: ReadAccess, study: StudyDep) -> Response:
    if "/" in name or name.startswith("."):
        raise Invalid(f"file name {name!r}: a plain file name, one of the study's files", field="name")
    media_type = service.OUTPUT_MEDIA_TYPES.get("." + name.rsplit(".", 1)[-1], "application/octet-stream")
    return _file(blobs, study, name, media_type)


@router.get(
    "/catalogue/hazard",
    response_model=HazardRankingPublic,
    tags=["catalogue"],
    summary="Per fragment and table: terminal speed and energy, and the range at which it falls below "
    "the hazardous energy (from its latest ensemble), sortable",
)
def catalogue_hazard(
    session: SessionDep,
    _read: ReadAccess,
    energy_j: Annotated[
        float, Query(gt=0, allow_inf_nan=False, description="criterion, J (58 ft lbf = 78.637 J)")
    ] = HAZARDOUS_ENERGY_J,
    sort: Annotated[str, Query(max_length=40, description="a column, '-' in front for descending")] = (
        "-terminal_energy_j"
    ),
    offset: Offset = 0,
    limit: Limit = 50,
) -> HazardRankingPublic:
    rows, count = ranking.hazard_ranking(
        session=session, energy_j=energy_j, sort=sort, offset=offset, limit=limit
    )
    return HazardRankingPublic(
        data=[HazardRankingRow.model_validate(r) for r in rows], count=count, offset=offset, limit=limit
    )
