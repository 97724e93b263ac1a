"""The study file's [ensemble] table through the codec: the same study as before (summary.json of
examples/quick-study.toml against /work/baseline), the [ensemble.stop]-style spelling of the fly
sections, and the errors naming file, table and key."""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path

import pytest

from fragmodel.cli import main
from fragmodel.ensemble.study import parse_study
from fragmodel.schema import decode_ensemble, upgrade

REPO = Path(__file__).resolve().parents[2]
QUICK = REPO / "examples" / "quick-study.toml"
BASELINE = Path(os.environ.get("FRAGMODEL_BASELINE", "/work/baseline")) / "quick-out" / "summary.json"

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


def _walk(a, b, path, out):
    """Paths where two JSON trees give different values (keys only one side has are skipped: the
    summary builder renames keys in the same issue)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in set(a) & set(b):
            _walk(a[k], b[k], f"{path}/{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(path)
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            _walk(x, y, f"{path}[{i}]", out)
    elif a != b and not (a != a and b != b):
        out.append(f"{path}: {a!r} != {b!r}")


@pytest.mark.slow
@pytest.mark.skipif(not BASELINE.is_file(), reason="no baseline quick-out/summary.json")
def test_quick_study_summary_equals_the_baseline(tmp_path, monkeypatch):
    """The quick study's numbers are bit-identical to the run before issue 11, and each case's
    stored spec is the v2 form of the baseline's v1 spec."""
    monkeypatch.chdir(REPO)  # the baseline was made there: "source" is the relative path
    assert main(["study", "examples/quick-study.toml", "--out", str(tmp_path)]) == 0
    new = json.loads((tmp_path / "summary.json").read_text())
    old = json.loads(BASELINE.read_text())
    cases_old, cases_new = old.pop("cases"), new.pop("cases")
    assert set(cases_old) == set(cases_new)
    for label, spec in cases_old.items():
        assert decode_ensemble(upgrade(spec)) == cases_new[label], label
    for volatile in ("runtime", "outputs", "inputs"):
        old.pop(volatile), new.pop(volatile)
    diffs: list = []
    _walk(old, new, "", diffs)
    assert not diffs, diffs[:20]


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
