"""``/ensembles``: create (202), status, members (JSON/CSV/Parquet), history, extend, figures;
``/catalogue/summary``."""

from __future__ import annotations

import io
import logging
from typing import Annotated, Any, Literal

from fastapi import APIRouter, BackgroundTasks, Query, Response

from services.api.common import MAX_ID, Id, Limit, MemberIndex, Offset, queued
from services.api.deps import (
    BlobsDep,
    EnsembleDep,
    JsonBody,
    ReadAccess,
    RunnerDep,
    SessionDep,
    SettingsDep,
    WriteKey,
    check_owner,
)
from services.api.ensembles.schemas import (
    CataloguePublic,
    CatalogueRow,
    EnsembleCreate,
    EnsembleExtend,
    EnsemblePublic,
    EnsemblesPublic,
    HistoryPublic,
    MemberPublic,
    MembersPublic,
)
from services.api.errors import ErrorBody
from services.api.fragments.schemas import FragmentPublic
from services.catalog.ensembles import creation, figures, members, summaries
from services.catalog.ensembles.figures import FIGURES
from services.catalog.ensembles.limits import EnsembleLimits
from services.catalog.ensembles.members import MEMBER_SORTABLE

router = APIRouter(tags=["ensembles"])
log = logging.getLogger("fragcat.api")

_404: dict[int | str, dict[str, Any]] = {404: {"model": ErrorBody}}


_v1_logged = False


def _deprecated_v1_body(response: Response) -> None:
    """A v1 body (``sampling`` / ``options``) was translated: say so in the response
    (``Deprecation: true``) and, once per process, in the log."""
    global _v1_logged
    response.headers["Deprecation"] = "true"
    if not _v1_logged:
        _v1_logged = True
        log.warning(
            "POST /ensembles got a v1 body (stop/sampling/options): translated by "
            "fragmodel.schema.upgrade; send the ensemble tree (initial, stop, environment, integrator, "
            "output, aero) instead (logged once per process)"
        )


@router.post(
    "/ensembles",
    status_code=202,
    dependencies=[JsonBody],
    response_model=EnsemblePublic,
    summary="Run a Monte Carlo ensemble (202; poll the returned url)",
    responses={
        200: {"model": EnsemblePublic, "description": "the same ensemble was submitted before"},
        404: {"model": ErrorBody},
        409: {"model": ErrorBody, "description": "table not ready"},
    },
)
def create_ensemble(
    body: EnsembleCreate,
    response: Response,
    session: SessionDep,
    blobs: BlobsDep,
    runner: RunnerDep,
    settings: SettingsDep,
    background: BackgroundTasks,
    key: WriteKey,
) -> EnsemblePublic:
    row, created, job_ids = creation.create_ensemble(
        session=session,
        blobs=blobs,
        fragment_id=body.fragment_id,
        aero_database_id=body.aero_database_id,
        tree=body.tree(),
        max_members=settings.max_ensemble_members,
        batch_size=settings.ensemble_batch_size,
        limits=EnsembleLimits.of(settings),
    )
    if created:
        row.owner_key = key
    if body.was_v1_body:
        _deprecated_v1_body(response)
    return queued(
        EnsemblePublic.of,
        row,
        response,
        session=session,
        background=background,
        runner=runner,
        job_ids=job_ids,
        created=created,
    )


@router.get("/ensembles", response_model=EnsemblesPublic)
def list_ensembles(
    session: SessionDep,
    _read: ReadAccess,
    offset: Offset = 0,
    limit: Limit = 50,
    fragment_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None,
    status: Literal["queued", "running", "done", "failed"] | None = None,
) -> EnsemblesPublic:
    rows, count = creation.list_ensembles(
        session=session, fragment_id=fragment_id, status=status, offset=offset, limit=limit
    )
    return EnsemblesPublic(data=[EnsemblePublic.of(r) for r in rows], count=count, offset=offset, limit=limit)


@router.get("/ensembles/{ensemble_id}", response_model=EnsemblePublic, responses=_404)
def get_ensemble(_read: ReadAccess, ensemble: EnsembleDep) -> EnsemblePublic:
    return EnsemblePublic.of(ensemble)


@router.delete(
    "/ensembles/{ensemble_id}",
    status_code=204,
    response_class=Response,
    responses=_404,
    summary="Delete an ensemble with its members (running batches stop)",
)
def delete_ensemble(session: SessionDep, key: WriteKey, row: EnsembleDep) -> Response:
    check_owner(session, row, key, f"ensemble {row.id}")
    creation.delete_ensemble(session=session, ensemble=row)
    return Response(status_code=204)


@router.post(
    "/ensembles/{ensemble_id}/extend",
    status_code=202,
    dependencies=[JsonBody],
    response_model=EnsemblePublic,
    responses={**_404, 409: {"model": ErrorBody}},
)
def extend_ensemble(
    body: EnsembleExtend,
    response: Response,
    session: SessionDep,
    runner: RunnerDep,
    settings: SettingsDep,
    background: BackgroundTasks,
    _key: WriteKey,
    row: EnsembleDep,
) -> EnsemblePublic:
    job_ids = creation.extend_ensemble(
        session=session,
        ensemble=row,
        additional=body.additional,
        max_members=settings.max_ensemble_members,
        batch_size=settings.ensemble_batch_size,
        limits=EnsembleLimits.of(settings),
    )
    return queued(
        EnsemblePublic.of,
        row,
        response,
        session=session,
        background=background,
        runner=runner,
        job_ids=job_ids,
    )


@router.get(
    "/ensembles/{ensemble_id}/members",
    response_model=MembersPublic,
    responses={**_404, 200: {"content": {"text/csv": {}, "application/vnd.apache.parquet": {}}}},
    summary="Members, filtered and paginated; format=csv or parquet exports every matching member",
)
def list_members(
    ensemble_id: Id,
    session: SessionDep,
    _read: ReadAccess,
    ensemble: EnsembleDep,
    offset: Offset = 0,
    limit: Annotated[
        int | None, Query(ge=1, le=1000, description="page size (json: default 50; csv/parquet: default all)")
    ] = None,
    stop_reason: Annotated[str | None, Query(max_length=32)] = None,
    tumbling: Annotated[str | None, Query(max_length=16)] = None,
    distance_min_m: Annotated[float | None, Query(allow_inf_nan=False)] = None,
    distance_max_m: Annotated[float | None, Query(allow_inf_nan=False)] = None,
    index_min: Annotated[int | None, Query(ge=0, le=MAX_ID)] = None,
    index_max: Annotated[int | None, Query(ge=0, le=MAX_ID)] = None,
    sort: Annotated[str, Query(pattern="^-?(" + "|".join(MEMBER_SORTABLE) + ")$")] = "member_index",
    format: Literal["json", "csv", "parquet"] = "json",
):
    cond = members.member_conditions(
        ensemble_id=ensemble_id,
        stop_reason=stop_reason,
        tumbling=tumbling,
        distance_min_m=distance_min_m,
        distance_max_m=distance_max_m,
        index_min=index_min,
        index_max=index_max,
    )
    if format == "json":
        page = limit or 50
        rows, count = members.list_members(
            session=session, conditions=cond, sort=sort, offset=offset, limit=page
        )
        return MembersPublic(
            data=[MemberPublic.of(r) for r in rows],
            count=count,
            offset=offset,
            limit=page,
            stations_m=members.stations_of(ensemble),
        )
    results = members.stored_results(
        session=session, ensemble=ensemble, conditions=cond, sort=sort, offset=offset, limit=limit
    )
    data = io.BytesIO()  # written in memory: MemberResults' writers take binary file-like objects
    if format == "csv":
        results.to_csv(data)
        media = "text/csv"
    else:
        results.to_parquet(data)
        media = "application/vnd.apache.parquet"
    return Response(
        data.getvalue(),
        media_type=media,
        headers={"Content-Disposition": f'attachment; filename="ensemble-{ensemble_id}-members.{format}"'},
    )


@router.get("/ensembles/{ensemble_id}/members/{member_index}", response_model=MemberPublic, responses=_404)
def get_member(
    ensemble_id: Id, member_index: MemberIndex, session: SessionDep, _read: ReadAccess, _ensemble: EnsembleDep
) -> MemberPublic:
    return MemberPublic.of(
        members.get_member(session=session, ensemble_id=ensemble_id, member_index=member_index)
    )


@router.get(
    "/ensembles/{ensemble_id}/members/{member_index}/history",
    response_model=HistoryPublic,
    responses=_404,
    summary="Decimated time history of one member (when the ensemble kept them), paged by samples",
)
def get_history(
    ensemble_id: Id,
    member_index: MemberIndex,
    session: SessionDep,
    blobs: BlobsDep,
    settings: SettingsDep,
    _read: ReadAccess,
    _ensemble: EnsembleDep,
    offset: Annotated[int, Query(ge=0, le=MAX_ID, description="first sample of the page")] = 0,
    limit: Annotated[
        int | None,
        Query(ge=1, le=MAX_ID, description="samples in the page (default and at most "
              "FRAGCAT_HISTORY_PAGE_SAMPLES, 50,000)"),
    ] = None,
) -> HistoryPublic:
    member = members.get_member(session=session, ensemble_id=ensemble_id, member_index=member_index)
    h = members.history(blobs=blobs, member=member)
    count = int(len(h["time_s"]))
    page = min(limit or settings.history_page_samples, settings.history_page_samples)
    window = slice(offset, offset + page)
    end = min(count, offset + page)
    return HistoryPublic(
        member_index=member_index,
        count=count,
        offset=offset,
        limit=page,
        next_offset=end if end < count else None,
        time_s=h["time_s"][window].tolist(),
        position_m=h["position_m"][window].tolist(),
        velocity_m_s=h["velocity_m_s"][window].tolist(),
        quaternion=h["quaternion"][window].tolist(),
        omega_body_rad_s=h["omega_body_rad_s"][window].tolist(),
    )


@router.get(
    "/ensembles/{ensemble_id}/figures/{name}.png",
    response_class=Response,
    responses={**_404, 409: {"model": ErrorBody}, 200: {"content": {"image/png": {}}}},
    summary="A study figure: " + ", ".join(FIGURES),
)
def get_figure(
    name: str, session: SessionDep, blobs: BlobsDep, _read: ReadAccess, ensemble: EnsembleDep
) -> Response:
    png = figures.figure_png(session=session, blobs=blobs, ensemble=ensemble, name=name)
    return Response(png, media_type="image/png")


@router.get(
    "/catalogue/summary",
    response_model=CataloguePublic,
    tags=["catalogue"],
    summary="One row per fragment with its latest ensemble's statistics",
)
def catalogue_summary(
    session: SessionDep,
    _read: ReadAccess,
    offset: Offset = 0,
    limit: Limit = 50,
    distance_p95_min_m: Annotated[float | None, Query(allow_inf_nan=False)] = None,
    distance_p95_max_m: Annotated[float | None, Query(allow_inf_nan=False)] = None,
    mass_min_kg: Annotated[float | None, Query(allow_inf_nan=False)] = None,
    mass_max_kg: Annotated[float | None, Query(allow_inf_nan=False)] = None,
    tag: Annotated[str | None, Query(max_length=64)] = None,
    material: Annotated[str | None, Query(max_length=100)] = None,
    scenario: Annotated[
        str | None,
        Query(
            max_length=64,
            description="a scenario key (services.catalog.scenarios.scenario_key of an ensemble's spec, "
            "e.g. sc-0123456789ab: launch, stop, environment and aero kind): each fragment's latest "
            "ensemble of that scenario, and only fragments that have one",
        ),
    ] = None,
) -> CataloguePublic:
    rows, count = summaries.catalogue_summary(
        session=session,
        distance_p95_min_m=distance_p95_min_m,
        distance_p95_max_m=distance_p95_max_m,
        mass_min_kg=mass_min_kg,
        mass_max_kg=mass_max_kg,
        tag=tag,
        material=material,
        scenario=scenario,
        offset=offset,
        limit=limit,
    )
    data = [
        CatalogueRow(fragment=FragmentPublic.of(f), ensemble=EnsemblePublic.of(e) if e else None)
        for f, e in rows
    ]
    return CataloguePublic(data=data, count=count, offset=offset, limit=limit)
