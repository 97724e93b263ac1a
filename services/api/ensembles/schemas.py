"""Ensemble schemas: EnsembleCreate, EnsembleExtend, EnsemblePublic, EnsemblesPublic, members, catalogue."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from services.api.fragments.schemas import FragmentPublic


class ConstantDragModel(BaseModel):
    """Orientation-independent drag (report Appendix C): no side force, no moment."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["constant_drag"]
    cd: Annotated[float, Field(ge=0, allow_inf_nan=False, description="drag coefficient")]
    reference_area_m2: Annotated[float, Field(gt=0, allow_inf_nan=False, description="m^2")]


class NoAeroModel(BaseModel):
    """No aerodynamic loads (a vacuum flight)."""

    model_config = ConfigDict(extra="forbid")

    kind: Literal["none"]


AeroModel = Annotated[ConstantDragModel | NoAeroModel, Field(discriminator="kind")]
#: Integers are strict: ``true`` or ``"10"`` is refused, not read as 1 or 10.
StrictId = Annotated[int, Field(ge=1, le=2**31 - 1, strict=True)]


class EnsembleCreate(BaseModel):
    """A Monte Carlo ensemble of one fragment.

    ``stop`` holds the stop conditions (``horizontal_speed_m_s``, ``speed_m_s``, ``distance_m``,
    ``ground``, ``time_s``; the first reached wins). ``sampling`` the initial-condition
    distributions, merged over the defaults (``initial.velocity_m_s`` = (2500, 0, 0) m/s,
    uniform random attitude): ``initial`` {position_m, velocity_m_s, quaternion,
    omega_body_rad_s}, ``attitude`` (uniform | fixed), ``angular_speed_deg_s`` (a number or
    {"kind": "uniform", "low": .., "high": ..}, ...), ``speed_sigma_m_s``, ``direction_cone_deg``,
    ``scale``. ``options`` the flight configuration merged over the defaults: ``environment``,
    ``integrator``, ``rate_damping``, ``drift_stations_m`` (m), ``history_every`` (0: no history).
    """

    model_config = ConfigDict(extra="forbid")

    fragment_id: StrictId
    aero_database_id: StrictId | None = Field(
        None, description="a ready coefficient table of the fragment (or give aero, not both)"
    )
    aero: AeroModel | None = Field(
        None,
        description="analytic model instead of a table: {'kind': 'constant_drag', "
        "'cd': 1.2, 'reference_area_m2': 3e-4} or {'kind': 'none'}",
    )
    n: int = Field(strict=True, description="number of members (1 to the service's maximum)")
    seed: Annotated[int, Field(ge=0, le=2**63 - 1, strict=True)] = 0
    stop: dict[str, Any]
    sampling: dict[str, Any] = Field(default_factory=dict)
    options: dict[str, Any] = Field(default_factory=dict)
    label: Annotated[str, Field(max_length=100)] = "ensemble"


class EnsembleExtend(BaseModel):
    model_config = ConfigDict(extra="forbid")

    additional: int = Field(strict=True, description="members to add (indices N..N+K-1, same root seed)")


class EnsemblePublic(BaseModel):
    id: int
    fragment_id: int
    aero_database_id: int | None
    status: str = Field(description="queued, running, done or failed")
    n_requested: int
    n_done: int
    progress: float
    root_seed: int
    error: str | None
    compute_time_s: float
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    distance_p05_m: float | None
    distance_p50_m: float | None
    distance_p95_m: float | None
    distance_max_m: float | None
    final_angular_speed_p50_rad_s: float | None
    final_angular_speed_p95_rad_s: float | None
    summary: dict | None = Field(description="statistics of the stored members (fragmodel.ensemble.stats)")
    warnings: list[dict] = Field(
        default_factory=list,
        description="science warnings counted per kind, [{kind, count, message, ...}]: mach_clamped "
        "(members, and load evaluations, outside the table's Mach range), members_failed, max_steps, "
        "station_not_reached, stop_distance_not_reached, tumbling_not_classified, and the table's own "
        "(source: aero_database); empty when there is nothing to say",
    )
    spec: dict
    input_hash: str
    url: str
    members_url: str

    @classmethod
    def of(cls, row) -> EnsemblePublic:
        url = f"/ensembles/{row.id}"
        return cls(
            id=row.id,
            fragment_id=row.fragment_id,
            aero_database_id=row.aero_database_id,
            status=row.status,
            n_requested=row.n_requested,
            n_done=row.n_done,
            progress=row.n_done / row.n_requested if row.n_requested else 0.0,
            root_seed=row.root_seed,
            error=row.error,
            compute_time_s=row.compute_time_s or 0.0,
            created_at=row.created_at,
            started_at=row.started_at,
            finished_at=row.finished_at,
            distance_p05_m=row.distance_p05_m,
            distance_p50_m=row.distance_p50_m,
            distance_p95_m=row.distance_p95_m,
            distance_max_m=row.distance_max_m,
            final_angular_speed_p50_rad_s=row.final_angular_speed_p50_rad_s,
            final_angular_speed_p95_rad_s=row.final_angular_speed_p95_rad_s,
            summary=row.summary,
            warnings=row.warnings or [],
            spec={**row.spec, "n": row.n_requested},
            input_hash=row.input_hash,
            url=url,
            members_url=url + "/members",
        )


class EnsemblesPublic(BaseModel):
    data: list[EnsemblePublic]
    count: int
    offset: int
    limit: int


class MemberPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    member_index: int
    scale: float
    initial_speed_m_s: float
    initial_angular_speed_rad_s: float
    stop_reason: str
    time_s: float
    distance_m: float
    steps: int
    mach_clamped_evaluations: int = Field(description="load evaluations outside the table's Mach range")
    final_speed_m_s: float
    final_horizontal_speed_m_s: float
    final_angular_speed_rad_s: float
    final_drift_m: float
    tumbling: str = Field(description="max, min, other, or empty when not classified (no history)")
    tumbling_alignment_max_axis: float | None = Field(
        description="mean |cos| of the late-time rotation axis with the largest-inertia principal axis"
    )
    tumbling_alignment_mid_axis: float | None
    tumbling_alignment_min_axis: float | None
    final_x_m: float
    final_y_m: float
    final_z_m: float
    initial_state: dict
    final_state: dict
    stations: dict
    has_history: bool

    @classmethod
    def of(cls, row) -> MemberPublic:
        d = {k: getattr(row, k) for k in cls.model_fields if k != "has_history"}
        d["mach_clamped_evaluations"] = d["mach_clamped_evaluations"] or 0
        return cls(**d, has_history=row.history_sha256 is not None)


class MembersPublic(BaseModel):
    data: list[MemberPublic]
    count: int
    offset: int
    limit: int
    stations_m: list[float]


class HistoryPublic(BaseModel):
    member_index: int
    time_s: list[float]
    position_m: list[list[float]]
    velocity_m_s: list[list[float]]
    quaternion: list[list[float]]
    omega_body_rad_s: list[list[float]]


class CatalogueRow(BaseModel):
    fragment: FragmentPublic
    ensemble: EnsemblePublic | None


class CataloguePublic(BaseModel):
    data: list[CatalogueRow]
    count: int
    offset: int
    limit: int
