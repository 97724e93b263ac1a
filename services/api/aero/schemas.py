"""Aero database schemas: AeroDatabaseCreate, AeroDatabasePublic, AeroDatabasesPublic, CoefficientsPublic."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field

Mach = Annotated[float, Field(gt=0, le=50, allow_inf_nan=False)]


class AeroDatabaseCreate(BaseModel):
    """Compute a whole-sphere coefficient table of a fragment's mesh."""

    model_config = ConfigDict(extra="forbid")

    method: str = Field(
        "newtonian",
        max_length=32,
        description="coefficient provider; GET /version lists them ('newtonian' is the built-in surrogate)",
    )
    mach: Annotated[
        list[Mach],
        Field(
            min_length=1,
            max_length=50,
            description="Mach numbers; below the method's range (1.2 for "
            "newtonian) they are extrapolated and flagged",
        ),
    ]
    step_deg: Annotated[
        float, Field(gt=0, le=90, allow_inf_nan=False, description="grid spacing in degrees; must divide 90")
    ] = 5.0
    symmetry: Literal["auto", "none"] | Annotated[list[Literal["yz", "xz", "xy"]], Field(max_length=3)] = (
        "auto"
    )
    options: dict = Field(default_factory=dict, description="the method's options, e.g. NewtonianOptions")
    reference_area_m2: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    reference_length_m: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None


class AeroDatabasePublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    fragment_id: int
    method: str
    status: str = Field(description="queued, running, ready or failed")
    progress: float = Field(description="fraction of chunks done, 0-1")
    chunks_done: int
    chunks_total: int
    error: str | None
    mach: list[float]
    step_deg: float | None
    n_alpha: int | None
    n_beta: int | None
    reference_area_m2: float | None
    reference_length_m: float | None
    cd_mean: float | None = Field(description="sphere-averaged drag coefficient at the first Mach number")
    cd_min: float | None
    cd_max: float | None
    parameters: dict
    warnings: list[dict] = Field(
        default_factory=list,
        description="what a user of the table should know, counted per kind [{kind, count, message, ...}]: "
        "subsonic_extrapolated, pole_rows_averaged, moments_transferred",
    )
    input_hash: str
    created_at: datetime
    finished_at: datetime | None
    url: str
    coefficients_url: str

    @classmethod
    def of(cls, row) -> AeroDatabasePublic:
        url = f"/fragments/{row.fragment_id}/aero-databases/{row.id}"
        params = {k: v for k, v in (row.parameters or {}).items() if k != "plan"}
        plan = (row.parameters or {}).get("plan")
        if plan:
            params["symmetry_planes"] = plan.get("planes")
            params["computed_mach"] = plan.get("compute_mach")
        progress = (
            1.0
            if row.status == "ready"
            else (row.chunks_done / row.chunks_total if row.chunks_total else 0.0)
        )
        return cls(
            id=row.id,
            fragment_id=row.fragment_id,
            method=row.method,
            status=row.status,
            progress=progress,
            chunks_done=row.chunks_done,
            chunks_total=row.chunks_total,
            error=row.error,
            mach=row.mach_list,
            step_deg=row.step_deg,
            n_alpha=row.n_alpha,
            n_beta=row.n_beta,
            reference_area_m2=row.reference_area_m2,
            reference_length_m=row.reference_length_m,
            cd_mean=row.cd_mean,
            cd_min=row.cd_min,
            cd_max=row.cd_max,
            parameters=params,
            warnings=row.warnings or [],
            input_hash=row.input_hash,
            created_at=row.created_at,
            finished_at=row.finished_at,
            url=url,
            coefficients_url=url + "/coefficients",
        )


class AeroDatabasesPublic(BaseModel):
    data: list[AeroDatabasePublic]
    count: int
    offset: int
    limit: int


class CoefficientsPublic(BaseModel):
    """The table's arrays: ``coefficients[m][i][j] = [Cx, Cy, Cz, Cl, Cm, Cn]`` at
    ``(mach[m], alpha_deg[i], beta_deg[j])``, body axes, on 0.5 rho U^2 A_r (and L_r for moments)."""

    mach: list[float]
    alpha_deg: list[float]
    beta_deg: list[float]
    columns: list[str]
    coefficients: list
    reference_area_m2: float
    reference_length_m: float
    moment_center_m: list[float]
    flags: dict
