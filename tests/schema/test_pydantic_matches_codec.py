"""The API's Pydantic models (services/api/ensembles/spec_models.py) and the codec
(fragmodel.schema.decode_ensemble) accept and refuse the same trees.

Generated trees (tests/schema/strategies.py) hold valid values, values out of range and on the
bounds, wrong types (strings, bool for a number, null), unknown and misspelled keys, missing
sections, nested distributions and aero kinds, and the fly format's input spellings. A tree is
checked as a Python dict and as the JSON text a client sends.

``test_the_property_can_fail`` breaks one bound in the codec only and shows that the property
finds a tree on which the two disagree (so the equivalence test is not vacuous).
"""

from __future__ import annotations

import dataclasses
import json

import pytest
from hypothesis import HealthCheck, given, settings
from pydantic import ValidationError

from fragmodel import schema
from fragmodel.schema import codec
from services.api.ensembles.spec_models import EnsembleTree
from tests.schema.strategies import trees

pytestmark = pytest.mark.filterwarnings("error::UserWarning")  # pydantic serializer warnings are bugs


def verdicts(tree) -> tuple[str | None, str | None, str | None]:
    """(codec error, Pydantic error on the dict, Pydantic error on the JSON text); None = accepted."""
    try:
        schema.decode_ensemble(tree)
        c = None
    except schema.SchemaError as exc:
        c = str(exc)
    try:
        EnsembleTree.model_validate(tree)
        p = None
    except ValidationError as exc:
        p = str(exc)
    try:
        EnsembleTree.model_validate_json(json.dumps(tree, allow_nan=False))
        j = None
    except ValidationError as exc:
        j = str(exc)
    return c, p, j


def agree(tree) -> bool:
    c, p, j = verdicts(tree)
    return (c is None) == (p is None) == (j is None)


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=trees())
def test_pydantic_and_codec_accept_the_same_trees(tree):
    c, p, j = verdicts(tree)
    assert (c is None) == (p is None), f"codec: {c or 'accepted'}\npydantic: {p or 'accepted'}\ntree: {tree}"
    assert (p is None) == (j is None), f"dict: {p or 'accepted'}\njson: {j or 'accepted'}\ntree: {tree}"


def test_the_generated_trees_are_both_accepted_and_refused():
    """The strategy is not degenerate: it gives trees of both verdicts."""
    from hypothesis import find

    find(trees(), _accepted, settings=settings(max_examples=2000, deadline=None, database=None))
    find(trees(), lambda t: not _accepted(t),
         settings=settings(max_examples=2000, deadline=None, database=None))


def _accepted(tree) -> bool:
    try:
        schema.decode_ensemble(tree)
        return True
    except schema.SchemaError:
        return False


def test_the_property_can_fail(monkeypatch):
    """Break one bound in the codec only (direction_cone_deg <= 45 instead of 90): the property
    finds a tree on which the codec and the models disagree."""
    from hypothesis import find

    top = codec._TOP
    broken = tuple(dataclasses.replace(f, le=45.0) if f.name == "direction_cone_deg" else f
                   for f in top.fields)
    monkeypatch.setattr(codec, "_TOP", dataclasses.replace(top, fields=broken))
    # derandomize: the search is the same every run (a random one missed ~1 run in 5)
    bad = find(trees(), lambda t: not agree(t),
               settings=settings(max_examples=5000, deadline=None, database=None, derandomize=True))
    assert 45 < bad["direction_cone_deg"] <= 90, bad
