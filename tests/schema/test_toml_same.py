"""The TOML fly sections and the study parser, now through the codec, give the same objects as
the parsers before it (``data/toml_before.json``, made by ``data/make_toml_before.py`` with the
pre-codec code): every field of InitialState, StopConditions, EnvironmentConfig,
IntegratorConfig (with StepControl), the output dict, rate_damping, and the study's base spec."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from tests.schema.data.make_toml_before import sections, study

DATA = Path(__file__).parent / "data"
REPO = Path(__file__).resolve().parents[2]
BEFORE = json.loads((DATA / "toml_before.json").read_text())


def _doc(name: str) -> dict:
    if name in BEFORE["docs"]:
        return BEFORE["docs"][name]
    return tomllib.loads((REPO / "examples" / f"{name}.toml").read_text())


@pytest.mark.parametrize("name", sorted(BEFORE["fly"]))
def test_fly_sections_decode_to_the_same_objects(name):
    assert sections(_doc(name)) == BEFORE["fly"][name], "bit-identical fields (floats compared exactly)"


@pytest.mark.parametrize("name", sorted(BEFORE["study"]))
def test_study_parses_to_the_same_configuration(name):
    assert study(REPO / "examples" / f"{name}.toml") == BEFORE["study"][name]
