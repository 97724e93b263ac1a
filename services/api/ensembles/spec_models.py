"""Pydantic models of the ensemble tree, generated from ``fragmodel.schema``'s field table.

One model per section (``InitialSection``, ``StopSection``, ``EnvironmentSection``,
``IntegratorSection`` with ``ControlSection``, ``OutputSection``), one per kind of the tagged
tables (aero: ``TableAero``, ``ConstantDragAero``, ``NoneAero``; distributions:
``FixedDistribution``, ...), and :class:`EnsembleTree` for the whole tree. Every field's type,
bounds, default, unit and description come from :mod:`fragmodel.schema.fields`, so
``/openapi.json`` documents them as the codec checks them; the cross-field rules run the same
rule functions (:data:`fragmodel.schema.RULES`) as the codec.

Numbers are strict as in the codec: ``true`` or ``"10"`` is refused; an integer field takes a
whole float (``5.0``) as the codec does. Unknown keys are refused (``extra="forbid"``).
``tests/schema/test_pydantic_matches_codec.py`` checks that these models and
``fragmodel.schema.decode_ensemble`` accept and refuse the same trees.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeVar, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    create_model,
    model_validator,
)
from pydantic import Field as PField

from fragmodel.schema import fields as F

if TYPE_CHECKING:  # what model_validator(mode="after") makes of a function (annotations only)
    from pydantic._internal._decorators import ModelValidatorDecoratorInfo, PydanticDescriptorProxy

_T = TypeVar("_T")

__all__ = [
    "EnsembleTree",
    "InitialSection",
    "StopSection",
    "EnvironmentSection",
    "IntegratorSection",
    "ControlSection",
    "OutputSection",
    "ToleranceGroups",
    "TableAero",
    "ConstantDragAero",
    "NoneAero",
    "AeroModel",
    "DistributionModel",
    "DISTRIBUTION_MODELS",
    "SECTION_MODELS",
    "AERO_MODELS",
    "TREE_FIELDS",
]

_FORBID = ConfigDict(extra="forbid", validate_default=True)


# ----------------------------------------------------------------------------- value types

def _whole(v: Any) -> Any:
    """Integer fields take a whole float (5.0 -> 5) as the codec does; bool is not a number."""
    if isinstance(v, bool):
        raise ValueError("must be a whole number, got a boolean")
    if isinstance(v, float) and math.isfinite(v) and v.is_integer():
        return int(v)
    return v


def _bounds(f: F.Field) -> dict:
    return {k: getattr(f, k) for k in ("gt", "ge", "lt", "le") if getattr(f, k) is not None}


def _describe(f: F.Field) -> str:
    parts = [f.description.rstrip(".")] if f.description else []
    if f.unit:
        parts.append(f"unit: {f.unit}")
    rng = f.range_text()
    if rng and f.type not in ("bool", "string", "choice"):
        parts.append(f"range: {rng}")
    if not f.required:
        parts.append(f"default: {json.dumps(f.default)}")  # as JSON: null, false, {"kind": ...}
    return "; ".join(parts)


def _number(f: F.Field) -> Any:
    return Annotated[float, PField(strict=True, allow_inf_nan=False, **_bounds(f))]


def _increasing(v: list | None) -> list | None:
    if v is not None and any(b <= a for a, b in zip(v, v[1:], strict=False)):
        raise ValueError(f"must be strictly increasing, got {v}")
    return v


def _type(f: F.Field) -> Any:
    """The Pydantic type of a schema field (without nullability)."""
    t = f.type
    if t == "number":
        return _number(f)
    if t == "integer":
        if not f.whole_floats:
            return Annotated[int, PField(strict=True, **_bounds(f))]
        # constraints before the validator, so the JSON schema shows them as minimum/maximum
        return Annotated[int, PField(strict=True, **_bounds(f)), BeforeValidator(_whole)]
    if t == "bool":
        return Annotated[bool, PField(strict=True)]
    if t == "string":
        return Annotated[str, PField(strict=True, max_length=f.max_length)]
    if t == "choice":
        return Literal[f.choices]
    # the element types below are built at run time: mypy sees a variable where a type belongs (valid-type)
    if t == "vector":
        element = _number(F.Field(f.name, "number"))
        return Annotated[list[element], PField(min_length=f.length, max_length=f.length)]  # type: ignore[valid-type]
    if t == "numbers":
        element = _number(F.Field(f.name, "number", gt=f.gt, ge=f.ge, lt=f.lt, le=f.le))
        if f.increasing:
            return Annotated[list[element], AfterValidator(_increasing)]  # type: ignore[valid-type]
        return list[element]  # type: ignore[valid-type]
    if t == "distribution":
        return Union[_number(F.Field(f.name, "number")), DistributionModel]  # noqa: UP007
    if t == "tolerance":
        return Union[_number(F.Field(f.name, "number", gt=f.gt)), ToleranceGroups]  # noqa: UP007
    raise AssertionError(t)  # pragma: no cover


def _field(f: F.Field) -> tuple[Any, Any]:
    """``(annotation, FieldInfo)`` for create_model."""
    ann = _type(f)
    if f.nullable:
        ann = Union[ann, None]  # noqa: UP007
    unit: dict[str, Any] = {"unit": f.unit} if f.unit else {}
    if f.required:
        return ann, PField(..., description=_describe(f), json_schema_extra=unit or None)
    default = f.default
    if isinstance(default, list | dict):
        return ann, PField(default_factory=lambda d=default: _copy(d), description=_describe(f),
                           json_schema_extra={"default": default, **unit})
    return ann, PField(default, description=_describe(f), json_schema_extra=unit or None)


def _copy(d: _T) -> _T:
    import copy

    return copy.deepcopy(d)


def _rules_validator(section: str) -> PydanticDescriptorProxy[ModelValidatorDecoratorInfo]:
    """An after-validator running the schema's rules of ``section`` on the model's values."""
    rules = F.rules_of(section)

    def check(self: BaseModel) -> BaseModel:
        values = self.model_dump()
        given = frozenset(self.model_fields_set)
        for rule in rules:
            bad = rule.check(values, given)
            if bad is not None:
                key, problem = bad
                raise ValueError(f"{key}: {problem}" if key else problem)
        return self

    return model_validator(mode="after")(check)


def _model(name: str, sec: F.Section, rules: str, doc: str,
           extra_fields: dict[str, tuple[Any, Any]] | None = None,
           spellings: tuple[F.Field, ...] = ()) -> type[BaseModel]:
    fields = {f.name: _field(f) for f in tuple(sec.fields) + tuple(spellings)}
    fields.update(extra_fields or {})
    validators = {"_rules": _rules_validator(rules)} if F.rules_of(rules) else {}
    # call-overload (here and below): mypy matches the **fields dict against create_model's own
    # __config__/__doc__/__validators__ parameters too, so no overload of the stub fits
    model: type[BaseModel] = create_model(  # type: ignore[call-overload]
        name, __config__=_FORBID, __doc__=doc, __validators__=validators, **fields)
    return model


# ----------------------------------------------------------------------------- distributions

DISTRIBUTION_MODELS: dict[str, type[BaseModel]] = {
    kind: _model(f"{kind.capitalize()}Distribution", sec, f"distribution.{kind}", sec.description,
                 {"kind": (Literal[kind], PField(..., description="distribution kind"))})
    for kind, sec in F.DISTRIBUTION_KINDS.items()
}
# valid-type: a union of the generated models, built at run time
DistributionModel = Annotated[Union[tuple(DISTRIBUTION_MODELS.values())], Discriminator("kind")]  # type: ignore[valid-type]  # noqa: UP007, E501

ToleranceGroups = create_model(  # type: ignore[call-overload]
    "ToleranceGroups", __config__=_FORBID,
    __doc__="one tolerance per state group (each > 0)",
    **{g: (Annotated[float, PField(strict=True, allow_inf_nan=False, gt=0)], PField(..., description=g))
       for g in F.TOLERANCE_GROUPS},
)


# ----------------------------------------------------------------------------- sections

ControlSection = _model("ControlSection", F.SECTIONS["integrator.control"], "integrator.control",
                        F.SECTIONS["integrator.control"].description)

SECTION_MODELS: dict[str, type[BaseModel]] = {}
for _name in F.SECTION_NAMES:
    _sec = F.SECTIONS[_name]
    _extra = ({"control": (ControlSection, PField(default_factory=ControlSection,
                                                  description=ControlSection.__doc__))}
              if _name == "integrator" else None)
    SECTION_MODELS[_name] = _model(f"{_name.capitalize()}Section", _sec, _name, _sec.description, _extra,
                                   F.INPUT_SPELLINGS.get(_name, ()))

InitialSection = SECTION_MODELS["initial"]
StopSection = SECTION_MODELS["stop"]
EnvironmentSection = SECTION_MODELS["environment"]
IntegratorSection = SECTION_MODELS["integrator"]
OutputSection = SECTION_MODELS["output"]

AERO_MODELS: dict[str, type[BaseModel]] = {
    kind: _model({"table": "TableAero", "constant_drag": "ConstantDragAero", "none": "NoneAero"}[kind], sec,
                 f"aero.{kind}", sec.description,
                 {"kind": (Literal[kind], PField(..., description="aerodynamic model kind"))})
    for kind, sec in F.AERO_KINDS.items()
}
TableAero = AERO_MODELS["table"]
ConstantDragAero = AERO_MODELS["constant_drag"]
NoneAero = AERO_MODELS["none"]
AeroModel = Annotated[Union[tuple(AERO_MODELS.values())], Discriminator("kind")]  # type: ignore[valid-type]  # noqa: UP007


# ----------------------------------------------------------------------------- the tree

def _section_field(name: str) -> tuple[Any, Any]:
    model = SECTION_MODELS[name]
    if F.SECTIONS[name].required:
        return model, PField(..., description=F.SECTIONS[name].description)
    return model, PField(default_factory=model, description=F.SECTIONS[name].description)


#: The fields of the tree for create_model (the API body adds fragment_id and aero_database_id).
TREE_FIELDS: dict[str, tuple[Any, Any]] = {
    **{f.name: _field(f) for f in F.ENSEMBLE_FIELDS},
    **{name: _section_field(name) for name in F.SECTION_NAMES},
    "aero": (AeroModel, PField(default_factory=lambda: NoneAero(kind="none"),
                               description="aerodynamic model: kind table (with aero_database_id), "
                                           "constant_drag or none; rate_damping",
                               json_schema_extra={"default": dict(F.AERO_DEFAULT)})),
}

EnsembleTree = create_model(  # type: ignore[call-overload]
    "EnsembleTree", __config__=_FORBID,
    __doc__="The ensemble tree, version 2 (fragmodel.schema): the same names as a study file's "
            "[ensemble] table and the stored spec; units in the names.",
    __validators__={"_rules": _rules_validator("")},
    **TREE_FIELDS,
)
