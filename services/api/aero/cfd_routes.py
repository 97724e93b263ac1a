"""``/fragments/{id}/aero-databases/{id}/orientations``: the flow-solver runs of an ``openfoam``
database (state, coefficients, cost, failures with their log tails) and their solver logs."""

from __future__ import annotations

from fastapi import APIRouter, Response
from pydantic import BaseModel, Field

from services.api.common import Id
from services.api.deps import BlobsDep, ReadAccess, SessionDep
from services.api.errors import ErrorBody
from services.catalog.aero import cfd, service
from services.catalog.errors import Invalid, NotFound

router = APIRouter(prefix="/fragments/{fragment_id}", tags=["aero databases"])


class OrientationPublic(BaseModel):
    index: int
    mach: float
    alpha_deg: float = Field(description="eq. 3.1 angle of attack of the flight direction, degrees")
    beta_deg: float = Field(description="eq. 3.1 sideslip beta_E of the flight direction, degrees")
    status: str = Field(description="pending | queued | running | done | failed")
    attempts: int = 0
    coefficients: list[float] | None = Field(None, description="[Cx, Cy, Cz, Cl, Cm, Cn], body axes")
    settled: bool | None = None
    steps: int | None = None
    cells: int | None = None
    wall_s: float | None = Field(None, description="solver wall time of the run that counted, s")
    flow_throughs: float | None = None
    relative_change: float | None = Field(None, description="settling measure at the end (documented window)")
    retried: bool | None = Field(None, description="the first run failed and the safer settings ran")
    first_failure: str | None = None
    reason: str | None = Field(
        None, description="failure kind: diverged, negative_temperature, unsettled, ..."
    )
    error: str | None = None
    log_tail: str | None = None
    reused_from_database: int | None = Field(
        None,
        description="the run was not repeated: its result is this earlier database's run with the same "
        "plan, Mach number and grid node (it stays here if that database is deleted)",
    )
    computed_in_database: int | None = Field(
        None, description="the database whose job ran the solver (differs when reused in a chain)"
    )
    log_url: str | None = None
    history_url: str | None = None


class OrientationsPublic(BaseModel):
    data: list[OrientationPublic]
    count: int
    mode: str = Field(
        description="full (every grid node by CFD) or corrected (K directions + corrected surrogate)"
    )
    mesh: dict | None = Field(None, description="the volume mesh: cells, points, settings")
    reused: int = Field(0, description="runs taken from earlier databases with the same plan, not re-run")
    mesh_reused_from_database: int | None = Field(
        None, description="the earlier database whose mesh was reused (no meshing job ran)"
    )
    correction: dict | None = Field(
        None, description="per Mach: the fitted correction and its held-out errors"
    )


def _database(session, fragment_id: int, aero_database_id: int):
    row = service.get_database(session=session, fragment_id=fragment_id, aero_database_id=aero_database_id)
    if row.method != cfd.METHOD:
        raise Invalid(
            f"aero database {row.id} is method {row.method!r}, not a flow-solver table", field="method"
        )
    return row


@router.get(
    "/aero-databases/{aero_database_id}/orientations",
    response_model=OrientationsPublic,
    operation_id="list_orientations",
    responses={404: {"model": ErrorBody}, 422: {"model": ErrorBody}},
)
def list_orientations(
    fragment_id: Id, aero_database_id: Id, session: SessionDep, blobs: BlobsDep, _read: ReadAccess
) -> OrientationsPublic:
    """Every flow-solver run of an ``openfoam`` database, filled in as runs land."""
    row = _database(session, fragment_id, aero_database_id)
    base = f"/fragments/{fragment_id}/aero-databases/{row.id}/orientations"
    items = []
    for o in cfd.orientations(session=session, blobs=blobs, db=row):
        o = dict(o)
        if o.pop("log_sha256", None):
            o["log_url"] = f"{base}/{o['index']}/log"
        if o.pop("history_sha256", None):
            o["history_url"] = f"{base}/{o['index']}/history"
        items.append(OrientationPublic(**{k: v for k, v in o.items() if k in OrientationPublic.model_fields}))
    correction = None
    if row.status == "ready" and row.table_sha256:
        correction = service.load_table(blobs=blobs, row=row).parameters.get("correction")
    return OrientationsPublic(
        data=items,
        count=len(items),
        mode=row.parameters.get("cfd", {}).get("mode", "full"),
        mesh=row.parameters.get("cfd", {}).get("mesh"),
        reused=row.parameters.get("cfd", {}).get("reused", 0),
        mesh_reused_from_database=row.parameters.get("cfd", {}).get("mesh_reused_from_database"),
        correction=correction,
    )


def _orientation_blob(session, blobs, fragment_id, aero_database_id, index, key) -> bytes:
    row = _database(session, fragment_id, aero_database_id)
    for o in cfd.orientations(session=session, blobs=blobs, db=row):
        if o["index"] == index:
            if not o.get(key):
                raise NotFound(
                    f"orientation {index} of aero database {row.id} has no {key.split('_')[0]} yet"
                )
            return blobs.get(o[key])
    raise NotFound(f"aero database {row.id} has no orientation {index}")


@router.get(
    "/aero-databases/{aero_database_id}/orientations/{index}/log",
    operation_id="get_orientation_log",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}, 404: {"model": ErrorBody}},
)
def get_orientation_log(
    fragment_id: Id, aero_database_id: Id, index: int, session: SessionDep, blobs: BlobsDep, _read: ReadAccess
) -> Response:
    """The whole solver log of one run (rhoCentralFoam's output)."""
    data = _orientation_blob(session, blobs, fragment_id, aero_database_id, index, "log_sha256")
    return Response(data, media_type="text/plain; charset=utf-8")


@router.get(
    "/aero-databases/{aero_database_id}/orientations/{index}/history",
    operation_id="get_orientation_history",
    response_class=Response,
    responses={200: {"content": {"text/csv": {"schema": {"type": "string"}}}}, 404: {"model": ErrorBody}},
)
def get_orientation_history(
    fragment_id: Id, aero_database_id: Id, index: int, session: SessionDep, blobs: BlobsDep, _read: ReadAccess
) -> Response:
    """The coefficient history of one run: ``time_s,Cx,Cy,Cz,Cl,Cm,Cn`` per solver step."""
    data = _orientation_blob(session, blobs, fragment_id, aero_database_id, index, "history_sha256")
    return Response(data, media_type="text/csv")
