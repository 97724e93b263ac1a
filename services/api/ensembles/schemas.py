"""Ensemble schemas: EnsembleCreate, EnsembleExtend, EnsemblePublic, EnsemblesPublic, members, catalogue."""

from __future__ import annotations

from datetime import datetime
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, create_model, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from services.api.ensembles.spec_models import TREE_FIELDS, AeroModel
from services.api.fragments.schemas import FragmentPublic

#: Integers are strict: ``true`` or ``"10"`` is refused, not read as 1 or 10.
StrictId = Annotated[int, Field(ge=1, le=2**31 - 1, strict=True)]
#: Keys only the v1 body had (``sampling``: the initial conditions, ``options``: the flight
#: configuration); a body with one of them is a v1 body, translated by ``fragmodel.schema.upgrade``.
V1_BODY_KEYS = ("sampling", "options")
_IDS = ("fragment_id", "aero_database_id")


def is_v1_body(data) -> bool:
    return isinstance(data, dict) and any(k in data for k in V1_BODY_KEYS)


def upgrade_v1_body(data: dict) -> dict:
    """The v2 body of a v1 ``POST /ensembles`` body (``stop`` / ``sampling`` / ``options`` /
    ``aero``): ``fragmodel.schema.upgrade`` on the tree part, the ids kept as they are."""
    from fragmodel import schema

    tree = schema.upgrade(dict(data))  # the ids pass through; a table's aero becomes kind table
    tree.pop("version", None)
    if tree.get("aero_database_id") is not None and tree.get("aero") == {"kind": "table"}:
        del tree["aero"]  # the v1 body had no aero with a table: the same request as none given
    return tree


def _loc(path: str) -> tuple:
    """``"initial.velocity_m_s[2]"`` -> ``("initial", "velocity_m_s", 2)``."""
    out: list = []
    for part in path.split(".") if path else ():
        name, *indices = part.replace("]", "").split("[")
        out.append(name)
        out += [int(i) for i in indices if i.isdigit()]
    return tuple(out)


def _schema_error(exc, data) -> ValidationError:
    """The codec's refusal as a validation error at the field's location in the body (so the 422
    names the path, ``details[].loc`` = ``["body", "stop", "speed_m_s"]``, with the codec's
    message: unit, range, "did you mean ...?")."""
    value = data
    for key in _loc(exc.path):
        try:
            value = value[key]
        except (KeyError, IndexError, TypeError):
            value = None
            break
    detail = InitErrorDetails(
        type=PydanticCustomError("ensemble_tree", "{problem}", {"problem": exc.problem}),
        loc=_loc(exc.path),
        input=value,
    )
    return ValidationError.from_exception_data("EnsembleCreate", [detail])


class _EnsembleCreateBase(BaseModel):
    """The behaviour of :class:`EnsembleCreate` (its fields are the tree's, made below)."""

    model_config = ConfigDict(extra="forbid")

    fragment_id: StrictId = Field(..., description="the fragment")
    aero_database_id: StrictId | None = Field(
        None, description="a ready coefficient table of the fragment (or an analytic aero, not both)"
    )
    _v1_body: bool = PrivateAttr(default=False)

    @model_validator(mode="wrap")
    @classmethod
    def _accept_v1_body_and_check_with_the_codec(cls, data, handler):
        """A v1 body is translated first (``Deprecation``); then the codec of
        ``fragmodel.schema`` checks the tree, so a refused field is named by its path with the
        codec's message (unknown keys with "did you mean ...?"); then the models check it too."""
        from fragmodel import schema

        v1 = is_v1_body(data)
        if isinstance(data, dict):
            if "aero" in data and data["aero"] is None:
                data = {k: v for k, v in data.items() if k != "aero"}  # null: not given
            try:
                if v1:
                    data = upgrade_v1_body(data)
                schema.decode_ensemble({k: v for k, v in data.items() if k not in _IDS}, where="ensemble")
            except schema.SchemaError as exc:
                raise _schema_error(exc, data) from None
        model = handler(data)
        model._v1_body = v1
        return model

    @property
    def was_v1_body(self) -> bool:
        """True when the request came in the deprecated v1 shape (``sampling`` / ``options``)."""
        return self._v1_body

    def tree(self) -> dict:
        """The ensemble tree of the body (the fields given; the codec fills in the defaults)."""
        return self.model_dump(mode="json", exclude_unset=True, exclude=set(_IDS))


_BODY_FIELDS: dict[str, Any] = {k: v for k, v in TREE_FIELDS.items() if k not in ("version", "aero")}
#: A Monte Carlo ensemble of one fragment (the ``POST /ensembles`` body): the base's ids and
#: behaviour plus the tree's fields, generated from ``fragmodel.schema`` (type checkers see the base).
_DOC = """A Monte Carlo ensemble of one fragment: ``fragment_id``, ``aero_database_id`` (a ready
coefficient table of the fragment) and the ensemble tree of ``fragmodel.schema`` (the names of a
study TOML's ``[ensemble]`` and of the stored ``spec``, units in the names): ``n``, ``seed``,
``label``, the sampling of the initial conditions (``attitude``, ``angular_speed_deg_s``,
``speed_sigma_m_s``, ``direction_cone_deg``, ``scale``), ``initial``, ``stop``, ``environment``,
``integrator``, ``output`` and ``aero`` (an analytic model; with ``aero_database_id`` omitted or
``{"kind": "table", "rate_damping": true}``). Deprecated but accepted: the v1 body (``stop``,
``sampling``, ``options``, ``aero``), translated by ``fragmodel.schema.upgrade`` (the response then
carries ``Deprecation: true``)."""

if TYPE_CHECKING:
    EnsembleCreate = _EnsembleCreateBase
else:
    EnsembleCreate = create_model(
        "EnsembleCreate",
        __base__=_EnsembleCreateBase,
        __doc__=_DOC,
        **_BODY_FIELDS,
        aero=(
            AeroModel | None,
            Field(
                None,
                description="aerodynamic model: {'kind': 'constant_drag', 'cd': 1.2, 'reference_area_m2': "
                "3e-4}, {'kind': 'none'}, or with aero_database_id {'kind': 'table', 'rate_damping': true} "
                "(omitted with aero_database_id: the table without rate damping)",
            ),
        ),
    )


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
    summary: dict | None = Field(
        description="statistics of the stored members: exactly the block of "
        "fragmodel.ensemble.summary.summarize, the study's summary (n, stop_reasons, quantile blocks "
        "distance_m, time_s, final_speed_m_s, final_angular_speed_deg_s (deg/s), final_drift_m; "
        "lateral_drift per drift station, histogram, tumbling, bootstrap), plus refreshed_at, warnings "
        "and, when no member has a tumbling class, tumbling.reason; null before the first member"
    )
    warnings: list[dict] = Field(
        default_factory=list,
        description="science warnings counted per kind, [{kind, count, message, ...}]: mach_clamped "
        "(members, and load evaluations, outside the table's Mach range), members_failed, max_steps, "
        "station_not_reached, stop_distance_not_reached, tumbling_not_classified, and the table's own "
        "(source: aero_database); empty when there is nothing to say",
    )
    spec: dict = Field(
        description="the stored ensemble tree (fragmodel.schema, version 2): every field of the "
        "request with its default filled in, the table's identity in aero; n = members requested"
    )
    input_hash: str
    url: str
    members_url: str

    @classmethod
    def of(cls, row) -> EnsemblePublic:
        from services.catalog.ensembles.spec import stored_tree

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
            spec=stored_tree(row),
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
    count: int = Field(description="samples of the whole history")
    offset: int = Field(description="first sample of this page")
    limit: int = Field(description="page size (at most FRAGCAT_HISTORY_PAGE_SAMPLES)")
    next_offset: int | None = Field(description="offset of the next page; null on the last page")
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
