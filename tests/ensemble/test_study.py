"""The study command end to end on the shipped small study, and its refusals of bad input."""

import json
import math
from pathlib import Path

import matplotlib.image as mpimg
import pyarrow.parquet as pq
import pytest

from fragmodel.cli import main
from fragmodel.ensemble.stats import QUANTILE_KEYS
from fragmodel.plots.ensemble import STYLE

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "examples" / "quick-study.toml"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    assert main(["study", str(QUICK), "--out", str(out), "--no-progress"]) == 0
    return out, json.loads((out / "summary.json").read_text())


def _finite_numbers(obj, path="summary"):
    """Every number in the summary is finite (NaN/inf would have been written as null)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _finite_numbers(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _finite_numbers(v, f"{path}[{i}]")
    elif isinstance(obj, float):
        if not math.isfinite(obj):
            yield path


def _block(q, where):
    assert set(QUANTILE_KEYS) <= set(q), f"{where}: quantile block keys {sorted(q)}"
    for k in QUANTILE_KEYS:
        assert isinstance(q[k], float) and math.isfinite(q[k]), f"{where}.{k} = {q[k]!r}"
    assert q["min"] <= q["p05"] <= q["p25"] <= q["median"] <= q["p75"] <= q["p95"] <= q["max"], where


def test_study_writes_every_file(quick):
    out, s = quick
    for name in ("report.html", "summary.json", "members.parquet", "members.csv"):
        assert (out / name).stat().st_size > 0, name
    figs = s["outputs"]["figures"]
    assert set(figs) == {"trajectories", "velocity_distance", "distance_histogram", "drift",
                         "angular_speed_histogram", "omega_body", "convergence", "spin_final_angular_speed",
                         "spin_distance", "size_speed", "size_drift", "size_angular_speed"}
    for key, name in figs.items():
        img = mpimg.imread(out / name)
        w, h = STYLE.pixels(double=key == "trajectories")
        assert img.shape[:2] == (h, w), f"{name}: {img.shape[:2]}"
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == len(figs), "every figure embedded in the page"
    assert "src=\"http" not in page and "<script" not in page, "self-contained"


def test_summary_has_the_required_keys(quick):
    _, s = quick
    assert list(_finite_numbers(s)) == []
    fr = s["fragment"]
    assert fr["mass_kg"] == pytest.approx(0.045, rel=0.02)
    assert fr["characteristic_length_m"] == pytest.approx(0.044, rel=0.02)
    assert len(fr["principal_moments_kg_m2"]) == 3
    o = s["orientation_study"]
    assert o["n"] == 12
    _block(o["distance_m"], "orientation_study.distance_m")
    _block(o["final_angular_speed_deg_s"], "orientation_study.final_angular_speed_deg_s")
    assert [r["x_m"] for r in o["lateral_drift"]] == [10.0, 20.0, 30.0]
    for r in o["lateral_drift"]:
        assert {"x_m", "mean_m", "max_m", "mean_ratio", "max_ratio"} <= set(r)
        assert r["mean_ratio"] == pytest.approx(r["mean_m"] / r["x_m"], rel=1e-12)
    one = o["one_dof"]
    for k in ("mean_cd", "min_cd", "max_cd", "distance_mean_cd_m", "distance_min_cd_m", "distance_max_cd_m"):
        assert math.isfinite(one[k]), k
    assert one["distance_max_cd_m"] < one["distance_mean_cd_m"] < one["distance_min_cd_m"]
    t = o["tumbling"]
    assert t["fraction_max_axis"] + t["fraction_min_axis"] + t["fraction_other"] == pytest.approx(1.0)
    assert sum(t["nearest_axis_fraction"].values()) == pytest.approx(1.0)
    # mean |cos| >= cos 45 deg to the min axis implies (Jensen) no other axis is nearer
    assert t["nearest_axis_fraction"]["min"] >= t["fraction_min_axis"]
    assert [r["initial_angular_speed_deg_s"] for r in s["spin_study"]] == [0.0, 1e5]
    for r in s["spin_study"]:
        _block(r["distance_m"], "spin.distance_m")
        _block(r["final_angular_speed_deg_s"], "spin.final_angular_speed_deg_s")
    # the zero-spin case is the orientation ensemble itself (same members, reused)
    assert s["spin_study"][0]["distance_m"] == o["distance_m"]
    for r in s["size_study"]:
        assert r["stop_distance_m"] == 10.0
        for k in ("final_speed_m_s", "final_drift_m", "final_angular_speed_deg_s"):
            _block(r["at_stop_distance"][k], f"size.at_stop_distance.{k}")
        assert math.isfinite(r["one_dof_final_speed_m_s"])
    speeds = [r["at_stop_distance"]["final_speed_m_s"]["mean"] for r in s["size_study"]]
    assert speeds[0] < speeds[1], \
        "larger fragments keep more speed (report section 5.4)"
    rt = s["runtime"]
    assert rt["trajectories"] == 12 + 12 + 24, "spin 0 reused: orientation 12 + spin 12 + size 24"
    assert rt["steps"] > 0 and 0 < rt["integration_wall_s"] <= rt["wall_s"]


def test_members_table(quick):
    out, s = quick
    t = pq.read_table(out / "members.parquet")
    assert t.num_rows == 12 + 2 * 12 + 2 * 12
    cases = t.column("case").to_pylist()
    assert cases.count("orientation") == 12 and cases.count("spin 100000 deg/s") == 12
    assert set(t.column("analysis").to_pylist()) == {"orientation", "spin", "size"}
    for col in ("member_index", "initial_quaternion_w", "initial_omega_body_rad_s_x", "scale", "stop_reason",
                "distance_m", "final_speed_m_s", "final_angular_speed_rad_s", "station_drift_m@10m"):
        assert col in t.column_names, col


def test_json_output(tmp_path, capsys):
    assert main(["study", str(QUICK), "--out", str(tmp_path), "--json", "--no-progress"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["seed"] == 7 and s["orientation_study"]["n"] == 12


def _write(tmp_path, text: str) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(text)
    return p


BASE = """
[fragment]
example = true
[aero]
method = "constant"
cd = 1.0
reference_area_m2 = 4e-4
[initial]
velocity_m_s = [2500.0, 0.0, 0.0]
[stop]
horizontal_speed_m_s = 2000.0
"""


@pytest.mark.parametrize("extra, message", [
    ("[ensemble]\nn = 0\nseed = 1\n", "[ensemble] n: must be positive"),
    ("[ensemble]\nn = 3\n", "[ensemble] seed: missing"),
    ("[ensemble]\nn = 3\nseed = 1\nattitude = 'random'\n", "[ensemble] attitude"),
    ("[ensemble]\nn = 3\nseed = 1\nspin = 3\n", "[ensemble] spin: unknown key; expected one of"),
    ("[ensemble]\nn = 3\nseed = 1\n[analyses]\nspin = {speeds_deg_s = [1e3, 0]}\n", "strictly increasing"),
    ("[ensemble]\nn = 3\nseed = 1\n[analyses]\norientation = false\n", "no analysis switched on"),
    ("[ensemble]\nn = 3\nseed = 1\n[analyses]\norientation = 'yes'\n", "[analyses] orientation"),
    ("[ensemble]\nn = 3\nseed = 1\n[analyses]\nconvergence = true\n",
     "[analyses] convergence: unknown key; expected one of"),
    ("[ensemble]\nn = 3\nseed = 1\n[analyses.size]\nlengths_m = [0.01]\nstop_distance_m = -1\n",
     "[analyses.size] stop_distance_m: must be positive"),
    ("[ensemble]\nn = 3\nseed = 1\n[extra]\nx = 1\n", "[top level] extra: unknown key; expected one of"),
    ("[ensemble]\nn = 3\nseed = 1\nangular_speed_deg_s = {kind = 'normal', mean = 0, sigma = 1}\n",
     "magnitude"),
])
def test_bad_configs_exit_2_with_one_line(tmp_path, capsys, extra, message):
    p = _write(tmp_path, BASE + extra)
    assert main(["study", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert str(p) in err and message in err, err


def test_out_must_be_a_directory(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["study", str(QUICK), "--out", str(f)]) == 2
    assert "is not a directory" in capsys.readouterr().err


def test_bad_fly_section_and_missing_file(tmp_path, capsys):
    p = _write(tmp_path, BASE.replace("cd = 1.0", "cd = 'x'") + "[ensemble]\nn = 3\nseed = 1\n")
    assert main(["study", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "[aero] cd" in err and err.count("\n") == 1, err
    assert main(["study", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "nope.toml" in capsys.readouterr().err


def test_orientation_only_with_an_analytic_model(tmp_path):
    """A study with only orientation = true runs just that ensemble (here with constant drag, whose
    1DOF distance is exact: every member flies m/b ln(2500/2000))."""
    p = _write(tmp_path, BASE + "[ensemble]\nn = 4\nseed = 1\n[analyses]\norientation = true\n")
    out = tmp_path / "o"
    assert main(["study", str(p), "--out", str(out), "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["spin_study"] == [] and s["size_study"] == [] and s["runtime"]["trajectories"] == 4
    o = s["orientation_study"]
    for k in ("min", "max"):
        assert o["distance_m"][k] == pytest.approx(o["one_dof"]["distance_mean_cd_m"], rel=1e-6), \
            "constant drag: every member's 6DOF distance equals eq. C.8 (RK4 dt 1e-5 s error < 1e-6)"
    assert o["tumbling"] is None


def test_any_member_can_be_reflown_from_the_outputs(quick):
    """summary.json keeps every case's spec; with the fragment and the (deterministically rebuilt)
    table, run_members(spec, [i]) gives member i's row of members.parquet bit for bit."""
    import tomllib

    import numpy as np

    from fragmodel.ensemble import EnsembleSpec, MemberResults, run_members
    from fragmodel.flight.toml import parse_aero_section, parse_fragment_section

    out, s = quick
    doc = tomllib.loads(QUICK.read_text())
    fragment = parse_fragment_section(doc["fragment"])
    table = parse_aero_section(doc["aero"], fragment)
    rows = MemberResults.from_arrow(pq.read_table(out / "members.parquet"))
    for case, i in (("size 4 cm", 5), ("spin 100000 deg/s", 2), ("orientation", 11)):
        spec = EnsembleSpec.from_dict(s["cases"][case], fragment, table)
        again = run_members(spec, [i], workers=1)
        row = np.flatnonzero((rows["case"] == case) & (rows["member_index"] == i))
        assert row.size == 1
        for k in ("final_position_m", "final_velocity_m_s", "final_omega_body_rad_s", "time_s", "scale"):
            assert np.array_equal(again[k], rows[k][row]), f"{case} member {i}: {k} differs"


def test_members_that_miss_the_stop_are_reported(tmp_path):
    """A stop reason other than the intended one (here the time safety net) is a summary warning."""
    text = BASE.replace("horizontal_speed_m_s = 2000.0", "horizontal_speed_m_s = 2000.0\ntime_s = 1e-3")
    p = _write(tmp_path, text + "[ensemble]\nn = 3\nseed = 1\n[analyses]\norientation = true\n")
    out = tmp_path / "o"
    assert main(["study", str(p), "--out", str(out), "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["orientation_study"]["stop_reasons"] == {"time": 3}
    assert any("3 members stopped with reason 'time'" in w for w in s["warnings"]), s["warnings"]
    assert "stopped with reason" in (out / "report.html").read_text()


def test_size_study_with_constant_drag_is_eq_c11(tmp_path):
    """With one drag coefficient every member of a size case flies eq. C.11 exactly: the 6DOF speed
    at the stop distance equals v0 exp(-C/L) (mass s^3 and area s^2 scaling end to end)."""
    p = _write(tmp_path, BASE + "[ensemble]\nn = 3\nseed = 1\n[analyses.size]\nlengths_m = [0.01, 0.03]\n"
                                "stop_distance_m = 20.0\n")
    out = tmp_path / "o"
    assert main(["study", str(p), "--out", str(out), "--no-progress"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["orientation_study"] is None
    for r in s["size_study"]:
        q = r["at_stop_distance"]["final_speed_m_s"]
        assert q["min"] == pytest.approx(r["one_dof_final_speed_m_s"], rel=1e-7), \
            "RK4 (dt 1e-5 s) against the closed form: < 1e-7 relative"
        assert q["max"] == pytest.approx(q["min"], rel=1e-12), "constant drag: orientation does not matter"


def test_size_case_that_never_reaches_its_distance_is_reported_not_a_crash(tmp_path, capsys):
    """No member reaches the stop distance within the time limit: the quantile blocks are null,
    the short text says n/a and how many reached it (it used to raise a TypeError traceback)."""
    text = BASE.replace("horizontal_speed_m_s = 2000.0", "horizontal_speed_m_s = 2000.0\ntime_s = 1e-3")
    p = _write(tmp_path, text + "[ensemble]\nn = 2\nseed = 1\n[analyses.size]\nlengths_m = [0.02]\n"
                                "stop_distance_m = 50.0\n")
    out = tmp_path / "o"
    assert main(["study", str(p), "--out", str(out), "--no-progress"]) == 0
    text_out = capsys.readouterr().out
    assert "speed at 50m median n/a m/s" in text_out and "(0 of 2 reached 50m)" in text_out, text_out
    s = json.loads((out / "summary.json").read_text())
    row = s["size_study"][0]
    assert row["n_reached"] == 0 and row["at_stop_distance"]["n"] == 0
    assert row["at_stop_distance"]["final_speed_m_s"]["median"] is None
    assert any("reason 'time'" in w for w in s["warnings"]), s["warnings"]
