"""Hazard study schemas: the request (the ``fragmodel hazard`` TOML's sections as JSON, typed
here for the OpenAPI document and decoded by the library's own codec,
:func:`fragmodel.hazard.config.parse_hazard`), the study's public form and the extension.

The models type each key (numbers strict: ``"10"`` or ``true`` is refused; an integer is a
valid number) and refuse unknown keys; the ranges, units and cross-key rules are the codec's,
whose refusals name the key path (``source.wall_thickness_m: must be positive (m), got -0.01``).
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

_FORBID = ConfigDict(extra="forbid")
Num = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Int = Annotated[int, Field(strict=True)]
Vec3 = Annotated[list[Num], Field(min_length=3, max_length=3)]
Pair = Annotated[list[Num], Field(min_length=2, max_length=2)]


class HazardSource(BaseModel):
    """``[source]``: the item that detonates (SI; the keys that apply depend on ``kind``)."""

    model_config = _FORBID
    kind: Literal["cylinder", "zones", "isotropic"] = Field(
        description="cylinder (a cased charge: Gurney speed, Mott masses, side-spray belt), isotropic "
        "(the validation source); zones (a CSV of emission zones) is run by `fragmodel hazard` only"
    )
    inner_diameter_m: Num | None = Field(None, description="cylinder: charge diameter d, m")
    wall_thickness_m: Num | None = Field(None, description="cylinder: casing wall t, m")
    length_m: Num | None = Field(None, description="cylinder: length, m")
    casing_density_kg_m3: Num | None = Field(None, description="cylinder: casing density, kg/m^3")
    charge_density_kg_m3: Num | None = Field(None, description="cylinder: charge density, kg/m^3")
    explosive: str | None = Field(
        None, description="cylinder: a row of the explosives table (TNT, Comp B, ...)"
    )
    gurney_m_s: Num | None = Field(
        None, description="cylinder: Gurney constant sqrt(2E), m/s (overrides the table's)"
    )
    mott_b: Num | None = Field(None, description="cylinder: Mott's B, lb^(1/2) in^(-7/6) (Mott's units)")
    mott_beta: Num | None = Field(None, description="cylinder: exponent of the Mott distribution (0.5)")
    axis: Vec3 | None = Field(None, description="the item's axis (a direction; default [0, 0, 1], up)")
    height_m: Num | None = Field(None, description="height of the item's centre above the ground, m")
    belt_half_width_deg: Num | None = Field(
        None, description="cylinder: half-width of the side-spray belt, deg (15)"
    )
    taylor_deflection: bool | None = Field(
        None, description="cylinder: tilt the belt by the Taylor angle (true)"
    )
    detonation_speed_m_s: Num | None = Field(None, description="cylinder: detonation speed D, m/s")
    tnt_equivalence: Num | None = Field(None, description="cylinder: TNT equivalence of the charge")
    csv: str | None = Field(None, description="zones: a CSV file (refused by the catalogue: no file paths)")
    net_explosive_weight_kg: Num | None = Field(None, description="zones: net explosive weight, kg")
    n_fragments: Num | None = Field(None, description="isotropic: real fragments N0")
    mass_kg: Num | None = Field(None, description="isotropic: fragment mass, kg")
    speed_m_s: Num | None = Field(None, description="isotropic: launch speed, m/s")


class HazardShape(BaseModel):
    """``[[shapes]]``: a fragment shape and its share of the members."""

    model_config = _FORBID
    kind: Literal["example", "chunky", "plate", "rod", "catalogue", "mesh"] = Field(
        description="example (the bundled fragment), chunky / plate / rod (synthetic, from seed), "
        "catalogue (a stored fragment: fragment_id, optionally aero_database_id); mesh (a file) is "
        "refused by the catalogue: upload it as a fragment"
    )
    fraction: Num | None = Field(None, description="share of the members (normalised; 1)")
    seed: Int | None = Field(None, description="synthetic kinds: the shape's seed (0)")
    density_kg_m3: Num | None = Field(None, description="kg/m^3 (7800); not for catalogue shapes")
    name: str | None = Field(None, description="unique name (the shape column of members.parquet)")
    fragment_id: Int | None = Field(None, description="catalogue: the fragment's id")
    aero_database_id: Int | None = Field(
        None,
        description="catalogue: one of the fragment's coefficient tables (else one is built from [aero])",
    )
    mesh: str | None = Field(None, description="mesh: a file path (refused by the catalogue)")
    length_unit: str | None = Field(None, description="mesh: the file's unit")
    table: str | None = Field(
        None, description="a table file (refused by the catalogue: give aero_database_id)"
    )
    allow_implausible: bool | None = Field(
        None,
        description="accept a density outside 500..25000 kg/m^3 (else refused as a likely unit slip, "
        "e.g. g/cm^3 given as kg/m^3)",
    )


class HazardAero(BaseModel):
    """``[aero]``: how the shapes' loads are modelled."""

    model_config = _FORBID
    kind: Literal["table", "none", "constant_drag"] | None = Field(None, description="table (default)")
    mach: list[Num] | None = Field(None, description="table: Mach numbers of a built table")
    step_deg: Num | None = Field(None, description="table: orientation grid of a built table, deg (15)")
    rate_damping: bool | None = Field(None, description="table: damping moments from the body rates (true)")
    cd: Num | None = Field(None, description="constant_drag: drag coefficient on the presented area S/4")


#: Bounds of a hazard study's flights (docs/service.md, "Limits"): the step sizes as an
#: ensemble's (FRAGCAT_MIN_DT_S's default; the scaled step's own defaults 80 times finer at most)
#: and a safety stop of an hour (a fragment of the example cylinder lands within a minute).
HAZARD_MIN_DT_S = 1e-7
HAZARD_MAX_DT_S = 0.01
HAZARD_MAX_TIME_S = 3600.0
HAZARD_MIN_LENGTHS_PER_STEP = 0.1
HAZARD_MIN_RAD_PER_STEP = 0.01
#: Output and summary bounds: azimuth sectors of the map (one a degree; the default 12) and
#: bootstrap resamples (each one recomputes the summary over every member; the default 200).
HAZARD_MAX_SECTORS = 360
HAZARD_MAX_BOOTSTRAP = 2000


class HazardFlight(BaseModel):
    """``[flight]``: the 6DOF flights."""

    model_config = _FORBID
    gravity: bool | None = None
    atmosphere: Literal["standard", "constant"] | None = None
    ground: bool | None = Field(None, description="a flight ends on the ground (true)")
    time_s: Num | None = Field(None, gt=0, le=HAZARD_MAX_TIME_S, description="safety stop, s (120)")
    step: Literal["scaled", "fixed"] | None = None
    lengths_per_step: Num | None = Field(
        None, ge=HAZARD_MIN_LENGTHS_PER_STEP, description="scaled step: reference lengths per step (8)"
    )
    rad_per_step: Num | None = Field(
        None, ge=HAZARD_MIN_RAD_PER_STEP, description="scaled step: rad turned per step (0.8)"
    )
    dt_max_s: Num | None = Field(
        None, ge=HAZARD_MIN_DT_S, le=1.0, description="scaled step: largest step, s (0.01)"
    )
    dt_s: Num | None = Field(None, ge=HAZARD_MIN_DT_S, le=HAZARD_MAX_DT_S, description="fixed step, s (1e-5)")
    angular_speed_deg_s: Num | Pair | None = Field(
        None, description="initial tumbling, deg/s: a number, or [lo, hi] drawn uniformly (0)"
    )


class HazardEnsemble(BaseModel):
    """``[ensemble]``: simulated fragments (members) and the root seed."""

    model_config = _FORBID
    n: Int | None = Field(None, description="members (10000)")
    seed: Int | None = Field(None, description="root seed (1)")


class HazardGrid(BaseModel):
    """``[grid]``: the polar grid of the densities."""

    model_config = _FORBID
    r_min_m: Num | None = Field(None, description="innermost ring edge, m (5)")
    r_max_m: Num | None = Field(None, description="the rings reach at least this, m (5000)")
    growth: Num | None = Field(None, description="ring edges r_min (1 + growth)^k (0.10)")
    sectors: Int | None = Field(None, ge=1, le=HAZARD_MAX_SECTORS, description="azimuth sectors (12)")
    inflight_band_deg: Pair | None = Field(
        None, description="elevation band counted in flight, deg ([-10, 10])"
    )


class HazardCriteria(BaseModel):
    """``[criteria]``: what is hazardous."""

    model_config = _FORBID
    set: Literal["hazardous", "injury", "custom"] | None = Field(
        None, description="hazardous: 78.64 J and 1 per 55.742 m^2; injury: 14.91 J; custom: give energy_j"
    )
    energy_j: Num | None = Field(None, description="J")
    density_m2: Num | None = Field(None, description="per m^2")
    presented_area_m2: Num | None = Field(None, description="exposed person, m^2 (0.58)")
    p_hit: Num | None = Field(None, description="the P(hit) whose range is reported (0.01)")


class HazardOutput(BaseModel):
    model_config = _FORBID
    bootstrap: Int | None = Field(
        None, ge=0, le=HAZARD_MAX_BOOTSTRAP, description="resamples for the 95 % intervals (200; 0 = none)"
    )


class HazardStudyCreate(BaseModel):
    """A hazard study: the sections of the ``fragmodel hazard`` TOML file, as JSON."""

    model_config = _FORBID
    source: HazardSource
    shapes: list[HazardShape] | None = Field(None, description="default: one example shape")
    aero: HazardAero | None = None
    flight: HazardFlight | None = None
    ensemble: HazardEnsemble | None = None
    grid: HazardGrid | None = None
    criteria: HazardCriteria | None = None
    output: HazardOutput | None = None

    @model_validator(mode="after")
    def _bounded_fixed_step_cost(self) -> HazardStudyCreate:
        """A fixed step flies ``time_s / dt_s`` steps at most a member: the study's estimate
        (members x that) is bounded as an ensemble's (FRAGCAT_MAX_ENSEMBLE_STEPS' default)."""
        from services.catalog.ensembles.limits import EnsembleLimits

        f = self.flight
        if f is None or f.step != "fixed":
            return self
        n = (self.ensemble.n if self.ensemble and self.ensemble.n is not None else 10000)
        steps = math.ceil((f.time_s if f.time_s is not None else 120.0) / (f.dt_s if f.dt_s else 1e-5))
        limit = EnsembleLimits().max_ensemble_steps
        if n * steps > limit:
            raise ValueError(
                f"flight: estimated cost {n * steps:.3g} member-steps ({n} members x {steps} fixed steps "
                f"of flight.time_s / flight.dt_s) is above the limit of {limit:.3g} member-steps "
                "(FRAGCAT_MAX_ENSEMBLE_STEPS): fewer members, a larger flight.dt_s, a shorter "
                "flight.time_s, or step = \"scaled\""
            )
        return self

    def tree(self) -> dict:
        """The TOML tree the codec decodes (keys not given are left out: the codec's defaults)."""
        return self.model_dump(exclude_none=True)


class HazardStudyExtend(BaseModel):
    model_config = _FORBID
    additional: Int = Field(gt=0, description="members to add (indices N..N+K-1, same seed)")


FIGURE_NAMES_DOC = "the figures of `fragmodel hazard` (fig_*.png)"


class HazardStudyPublic(BaseModel):
    id: int
    status: str = Field(description="queued, running, done or failed")
    n_requested: int = Field(description="members (simulated fragments) asked for, extensions included")
    n_done: int = Field(description="members flown and stored")
    progress: float = Field(description="n_done / n_requested")
    seed: int
    error: str | None
    compute_time_s: float = Field(description="computation summed over the jobs, s")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    hfd_m: float | None = Field(description="hazardous fragment distance of the stored summary, m")
    summary_n: int | None = Field(description="members of the stored summary (null before the first)")
    warnings: list[str] = Field(default_factory=list, description="the summary's warnings")
    shapes: list[dict] | None = Field(description="the shapes flown (mass, table); null until prepared")
    files: list[str] = Field(default_factory=list, description="the stored files of `fragmodel hazard`")
    figures: list[str] = Field(default_factory=list, description=FIGURE_NAMES_DOC)
    spec: dict = Field(description="the canonical description: every section with its defaults filled")
    input_hash: str
    url: str
    summary_url: str
    map_url: str
    members_url: str
    page_url: str

    @classmethod
    def of(cls, row) -> HazardStudyPublic:
        url = f"/hazard-studies/{row.id}"
        files = sorted((row.outputs or {}).keys())
        return cls(
            id=row.id,
            status=row.status,
            n_requested=row.n_requested,
            n_done=row.n_done,
            progress=row.n_done / row.n_requested if row.n_requested else 0.0,
            seed=row.seed,
            error=row.error,
            compute_time_s=row.compute_time_s or 0.0,
            created_at=row.created_at,
            started_at=row.started_at,
            finished_at=row.finished_at,
            hfd_m=row.hfd_m,
            summary_n=row.summary_n,
            warnings=list(row.warnings or []),
            shapes=[s.get("info", s) for s in row.shapes] if row.shapes else None,
            files=files,
            figures=[f.removesuffix(".png") for f in files if f.endswith(".png")],
            spec=row.spec,
            input_hash=row.input_hash,
            url=url,
            summary_url=f"{url}/summary",
            map_url=f"{url}/map.nc",
            members_url=f"{url}/members",
            page_url=f"/ui{url}",
        )


class HazardStudiesPublic(BaseModel):
    data: list[HazardStudyPublic]
    count: int
    offset: int
    limit: int


class HazardSummary(BaseModel):
    """hazard.json of `fragmodel hazard` (every number of the study; keys scripts rely on:
    source.n_fragments, source.initial_speed_m_s, source.mott.mu_kg, hfd_m.value, hfd_m.ci95,
    hfd_m.by_sector, tp12.hfd_m, policy.hfd_m, warnings)."""

    model_config = ConfigDict(extra="allow")
    n_members: int
    seed: int
    source: dict[str, Any]
    hfd_m: dict[str, Any]
    tp12: dict[str, Any]
    policy: dict[str, Any]
    warnings: list[str]


class HazardRangeBlock(BaseModel):
    ensemble_id: int = Field(description="the latest finished ensemble flown with the table")
    n_members: int
    range_p50_m: float | None = Field(None, description="median over the members, m")
    range_p95_m: float | None = Field(None, description="95th percentile over the members, m")
    n_censored: int | None = Field(
        None, description="members still above the energy where their flight stopped (their range is beyond)"
    )


class HazardRankingRow(BaseModel):
    fragment_id: int
    name: str
    mass_kg: float
    aero_database_id: int
    method: str
    energy_j: float = Field(description="the criterion's energy, J")
    terminal_speed_m_s: float | None = Field(description="sqrt(2 m g / (rho C_D A)), sea level, m/s")
    terminal_energy_j: float | None = Field(description="kinetic energy at the terminal speed, J")
    terminal_hazardous: bool | None = Field(description="terminal_energy_j >= energy_j")
    terminal_note: str | None
    range_p50_m: float | None = Field(description="range at which the energy falls to energy_j, median, m")
    range_p95_m: float | None
    range: HazardRangeBlock | None = Field(description="null when no finished ensemble used the table")


class HazardRankingPublic(BaseModel):
    data: list[HazardRankingRow]
    count: int
    offset: int
    limit: int
