"""Bounds on a hazard study's flights (issue 25, item 10): the same holes as an ensemble's, a
1e-300 s fixed step or a vanishing scaled step, refused with 422 naming the key."""

from __future__ import annotations

import copy

import pytest
from sqlalchemy import func, select

from tests.hazard.test_run import CYL


def _tree(**flight) -> dict:
    t = copy.deepcopy(CYL)
    t["ensemble"] = {"n": 20, "seed": 1}
    t["flight"] = {**t.get("flight", {}), **flight}
    return t


def _studies(settings) -> int:
    from services.catalog.db import session_scope
    from services.catalog.hazard.models import HazardStudy

    with session_scope(settings.database_url_value) as s:
        return int(s.scalar(select(func.count()).select_from(HazardStudy)))


@pytest.mark.parametrize(
    "flight, key, needle",
    [
        ({"step": "fixed", "dt_s": 1e-300}, "flight.dt_s", "0.0000001"),
        ({"step": "fixed", "dt_s": 5.0}, "flight.dt_s", "0.01"),
        ({"time_s": 1e12}, "flight.time_s", "3600"),
        ({"step": "scaled", "lengths_per_step": 1e-9}, "flight.lengths_per_step", "0.1"),
        ({"step": "scaled", "rad_per_step": 1e-9}, "flight.rad_per_step", "0.01"),
        ({"step": "scaled", "dt_max_s": 1e-300}, "flight.dt_max_s", "0.0000001"),
    ],
)
def test_vanishing_steps_and_endless_flights_are_refused(client, settings, flight, key, needle):
    before = _studies(settings)
    r = client.post("/hazard-studies", json=_tree(**flight))
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert key in err["message"] and needle in err["message"], err
    assert _studies(settings) == before


def test_the_cost_of_a_fixed_step_study_is_bounded(client, settings):
    tree = _tree(step="fixed", dt_s=1e-7, time_s=3600.0)  # 3.6e10 steps a member
    before = _studies(settings)
    r = client.post("/hazard-studies", json=tree)
    assert r.status_code == 422, r.text
    msg = r.json()["error"]["message"]
    for needle in ("estimated cost", "7.2e+11", "20 members x 36000000000", "FRAGCAT_MAX_ENSEMBLE_STEPS",
                   "flight.dt_s"):
        assert needle in msg, (needle, msg)
    assert _studies(settings) == before


@pytest.mark.parametrize(
    "section, values, key, needle",
    [
        ("grid", {"sectors": 10**7}, "grid.sectors", "360"),
        ("output", {"bootstrap": 10**9}, "output.bootstrap", "2000"),
    ],
)
def test_the_map_and_the_bootstrap_are_bounded(client, settings, section, values, key, needle):
    """10^7 azimuth sectors (a map of 10^7 x rings cells) or 10^9 bootstrap resamples (each one
    over every member) were accepted."""
    tree = _tree()
    tree[section] = values
    before = _studies(settings)
    r = client.post("/hazard-studies", json=tree)
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert key in err["message"] and needle in err["message"], err
    assert _studies(settings) == before


def test_the_bundled_hazard_examples_are_within_the_bounds():
    import glob
    import tomllib

    from services.api.hazard.schemas import HazardStudyCreate
    from tests.services.conftest import REPO

    files = sorted(glob.glob(str(REPO / "examples" / "hazard-*.toml")))
    assert len(files) >= 2
    for path in files:
        with open(path, "rb") as fh:
            HazardStudyCreate.model_validate(tomllib.load(fh))  # raises on a bound
