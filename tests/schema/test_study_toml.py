"""The study file's [ensemble] table through the codec: the [ensemble.stop]-style spelling of the
fly sections, and the errors naming file, table and key. (That the redesign left the quick and
example studies' summary.json numbers bit-identical was checked against runs made before it;
the kernels' atan2 change since then moves them at the rounding level, see
tests/flight/test_kernel_vs_libm_atan2.py.)"""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from fragmodel.ensemble.study import parse_study

REPO = Path(__file__).resolve().parents[2]
QUICK = REPO / "examples" / "quick-study.toml"

BASE = """
[fragment]
example = true
[aero]
method = "constant"
cd = 1.0
reference_area_m2 = 4e-4
"""
FLY = """
[initial]
velocity_m_s = [2500.0, 0.0, 0.0]
[stop]
horizontal_speed_m_s = 2000.0
"""


def _parse(text: str):
    return parse_study(tomllib.loads(text), "s.toml")


def test_fly_sections_may_be_spelled_inside_ensemble():
    top = _parse(BASE + FLY + "[ensemble]\nn = 3\nseed = 1\n")
    inside = _parse(BASE + "[ensemble]\nn = 3\nseed = 1\n"
                    "[ensemble.initial]\nvelocity_m_s = [2500.0, 0.0, 0.0]\n"
                    "[ensemble.stop]\nhorizontal_speed_m_s = 2000.0\n")
    assert top.base["fragment"].mass == inside.base["fragment"].mass
    for k, v in top.base.items():
        if k == "fragment":
            continue
        w = inside.base[k]
        assert (v == w).all() if hasattr(v, "all") else v == w, k


@pytest.mark.parametrize("text, message", [
    (BASE + FLY + "[ensemble]\nn = 3\nseed = 1\n[ensemble.stop]\ntime_s = 1.0\n",
     "[stop] and [ensemble.stop]: the same table given twice"),
    (BASE + "[initial]\nvelocity_m_s = [2500.0, 0.0, 0.0]\n[ensemble]\nn = 3\nseed = 1\n"
            "[ensemble.stop]\nspeed_m_s = -1.0\n",
     "[ensemble.stop] speed_m_s: must be positive (m/s), got -1.0"),
    (BASE + FLY.replace("2000.0", "-2.0") + "[ensemble]\nn = 3\nseed = 1\n",
     "[stop] horizontal_speed_m_s: must be positive (m/s)"),
    (BASE + FLY + "[ensemble]\nn = 3\nsed = 1\n", "[ensemble] sed: unknown key; did you mean 'seed'?"),
    (BASE + FLY + "[ensemble]\nn = 3\nseed = 1\nlabel = 'x'\n", "[ensemble] label: a study names its cases"),
    (BASE + FLY + "[ensemble]\nn = 3\nseed = 1\nscale = {kind = 'uniform', low = 2, high = 1}\n",
     "[ensemble] scale: low must not exceed high"),
    (BASE + FLY + "[ensemble]\nn = 3\nseed = 1\ndirection_cone_deg = 95\n",
     "[ensemble] direction_cone_deg: must be in [0, 90] (deg), got 95"),
    (BASE + FLY + "[integrator]\natol = {position_m = 1e-6}\n[ensemble]\nn = 3\nseed = 1\n",
     "[integrator.atol] velocity_m_s: missing"),
    (BASE + "[stop]\ntime_s = 1.0\n[ensemble]\nn = 3\nseed = 1\n", "[initial]: missing section"),
    (BASE + FLY + "[ensemble]\nn = 3\nseed = 1\n[analyses]\nbootstrap = 'many'\n",
     "[analyses] bootstrap: must be a whole number, got 'many'"),
])
def test_errors_name_the_file_table_and_key(text, message):
    with pytest.raises(ValueError) as exc:
        _parse(text)
    assert str(exc.value).startswith("s.toml: ") and message in str(exc.value), str(exc.value)
