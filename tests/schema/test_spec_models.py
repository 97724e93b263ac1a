"""The Pydantic models are generated from the schema's field table: every field of every section
is in the JSON schema (what /openapi.json shows) with its unit, default and range."""

from __future__ import annotations

import pytest

from fragmodel import schema
from services.api.ensembles.spec_models import AERO_MODELS, DISTRIBUTION_MODELS, SECTION_MODELS, EnsembleTree


def _props(model) -> tuple[dict, dict]:
    s = model.model_json_schema()
    return s["properties"], s.get("$defs", {})


def _number_schema(prop: dict) -> dict:
    """The number branch of a property (nullable fields are anyOf [number, null])."""
    for alt in prop.get("anyOf", [prop]):
        if alt.get("type") in ("number", "integer"):
            return alt
    return prop


CASES = [(EnsembleTree, f) for f in schema.ENSEMBLE_FIELDS]
CASES += [(SECTION_MODELS[n], f) for n in schema.SECTION_NAMES for f in schema.SECTIONS[n].fields]
CASES += [(m, f) for k, m in AERO_MODELS.items() for f in schema.AERO_KINDS[k].fields]
CASES += [(m, f) for k, m in DISTRIBUTION_MODELS.items() for f in schema.DISTRIBUTION_KINDS[k].fields]


@pytest.mark.parametrize("model, f", CASES, ids=lambda x: getattr(x, "name", getattr(x, "__name__", "")))
def test_every_field_is_documented_with_unit_default_and_range(model, f):
    props, _ = _props(model)
    prop = props[f.name]
    text = prop.get("description", "")
    if f.unit:
        assert f"unit: {f.unit}" in text and prop.get("unit") == f.unit, prop
    if not f.required:
        assert "default" in prop and prop["default"] == f.default, prop
    if f.type in ("number", "integer"):
        num = _number_schema(prop)
        for bound, key in (("gt", "exclusiveMinimum"), ("ge", "minimum"), ("lt", "exclusiveMaximum"),
                           ("le", "maximum")):
            if getattr(f, bound) is not None:
                assert num[key] == getattr(f, bound), (f.name, key, prop)
    if f.type == "choice":
        alts = prop.get("anyOf", [prop])
        assert any(set(a.get("enum", [a.get("const")])) == set(f.choices) for a in alts), prop
    if f.type == "vector":
        assert prop["minItems"] == prop["maxItems"] == f.length, prop


def test_required_fields_and_sections():
    s = EnsembleTree.model_json_schema()
    assert set(s["required"]) == {"n", "stop"}
    assert s["additionalProperties"] is False
    assert set(s["properties"]) == ({f.name for f in schema.ENSEMBLE_FIELDS} | set(schema.SECTION_NAMES)
                                    | {"aero"})
