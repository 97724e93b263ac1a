"""The report's section-5 statements that the study reproduces, asserted (issue 9, item 20).

Runs ``examples/report-study.toml`` (what ``make demo`` runs: 100 members per case, a 5-degree
Newtonian table at Mach 0.6-7.5, RK4 at 1e-5 s; about 7 s on two cores) once per module and
checks, for each row of docs/validation.md's table "The report's study" whose agreement is
"yes", the report's statement with the bar its wording allows, and the study's documented number
to the digits printed there, half a unit in the last digit (so the documentation and the code
cannot drift apart). Where the docs give the 95 % bootstrap interval of a statistic, that
interval is the bar. The rows marked "no" (drift about twice the report's) are asserted as
documented too, so an improvement shows up as a failing test to update, not as a stale page.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fragmodel.cli import main

ROOT = Path(__file__).resolve().parents[2]
STUDY = ROOT / "examples" / "report-study.toml"


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("report-study")
    assert main(["study", str(STUDY), "--out", str(out), "--no-progress"]) == 0
    return json.loads((out / "summary.json").read_text())


def half_ulp(printed: str) -> float:
    """Half a unit in the last printed digit of a number as the docs print it ("101.0" -> 0.05,
    "1.32e5" -> 500, "912" -> 0.5)."""
    mantissa, _, exponent = printed.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return 0.5 * 10.0 ** (-decimals + (int(exponent) if exponent else 0))


def _docs(value, printed: str, what: str = ""):
    """The study's number as docs/validation.md prints it, to the printed precision (half a unit
    in the last digit, plus 1e-9 relative for the round trip)."""
    documented = float(printed)
    bar = half_ulp(printed) + 1e-9 * abs(documented)
    assert abs(value - documented) <= bar, f"{what}: docs/validation.md says {printed}, got {value:.6g}"


def test_orientation_distances(study):
    o = study["orientation_study"]
    d, boot = o["distance_m"], o["bootstrap"]["distance_m"]
    assert o["n"] == 100 and o["stop_reasons"] == {"horizontal_speed": 100}
    # 5.1.2: distance to 1 km/s spans ~45-160 m; documented 44.3-164.1 m
    assert 40.0 < d["min"] < 50.0 and 150.0 < d["max"] < 180.0, (d["min"], d["max"])
    _docs(d["min"], "44.3", what="min distance")
    _docs(d["max"], "164.1", what="max distance")
    # Figure 5-4: most likely 90-130 m; documented p25-p75 90.6-110.9 m
    assert 85.0 < d["p25"] and d["p75"] < 130.0, (d["p25"], d["p75"])
    _docs(d["p25"], "90.6", what="p25")
    _docs(d["p75"], "110.9", what="p75")
    # the median within its documented 95 % bootstrap interval [97.7, 104.1]; documented 101.0
    assert 97.6 < d["median"] < 104.2 and 97.6 < boot["median"]["low"] < d["median"] < boot["median"]["high"]
    _docs(d["median"], "101.0", what="median distance")
    # skewed left: sign yes (documented -0.42, interval [-1.12, +0.39] includes 0: not significant)
    assert d["skewness"] < 0 and boot["skewness"]["low"] < 0 < boot["skewness"]["high"]
    _docs(d["skewness"], "-0.42", what="skewness")


def test_orientation_one_dof_bounds_and_mean_drag(study):
    o = study["orientation_study"]
    d, one = o["distance_m"], o["one_dof"]
    # the max/min-drag 1DOF curves bound every member's distance; min-drag bound ~600 m
    assert one["distance_max_cd_m"] <= d["min"] and d["max"] <= one["distance_min_cd_m"]
    assert 550.0 < one["distance_min_cd_m"] < 750.0, one["distance_min_cd_m"]
    _docs(one["distance_max_cd_m"], "36.2", what="max-drag 1DOF distance")
    _docs(one["distance_min_cd_m"], "674", what="min-drag 1DOF distance")
    _docs(one["max_cd"], "2.92", what="max C_D")
    _docs(one["min_cd"], "0.157", what="min C_D")
    # the mean-drag 1DOF distance approximates the most likely one: documented 110.4 m vs median
    # 101.0 m (9 % long); bar: within 15 % of the median and inside the p25-p75 band's reach
    assert 1.0 < one["distance_mean_cd_m"] / d["median"] < 1.15
    _docs(one["distance_mean_cd_m"], "110.4", what="mean-drag 1DOF distance")
    _docs(one["mean_cd"], "0.955", what="effective mean C_D")


def test_orientation_drift_and_angular_speed(study):
    o = study["orientation_study"]
    drift = {r["x_m"]: r for r in o["lateral_drift"]}
    assert sorted(drift) == [20.0, 40.0, 60.0, 80.0, 100.0]
    # documented (a "no": about 2x the report's 0.8 -> 1.5 % mean and 1.6 -> 3.3 % max)
    for x, mean_pc, max_pc in ((20.0, "1.60", "3.63"), (40.0, "2.03", "5.04"), (60.0, "2.44", "6.51"),
                               (80.0, "2.63", "6.60"), (100.0, "2.48", "6.48")):
        _docs(100 * drift[x]["mean_ratio"], mean_pc, what=f"mean drift ratio (%) at {x} m")
        _docs(100 * drift[x]["max_ratio"], max_pc, what=f"max drift ratio (%) at {x} m")
    # drift nearly symmetric with a slight right skew further out: +0.55 at 20 m rising to +1.0 at 100 m
    assert 0.0 < drift[20.0]["drift_m"]["skewness"] < drift[100.0]["drift_m"]["skewness"]
    # Figure 5-6: final angular speed centred ~1e5 deg/s, spread ~5e4-2.5e5; documented median
    # 1.32e5 [1.13e5, 1.53e5], p05-p95 4.6e4-3.2e5
    w, wb = o["final_angular_speed_deg_s"], o["bootstrap"]["final_angular_speed_deg_s"]
    assert 1.13e5 < w["median"] < 1.53e5 and wb["median"]["low"] < w["median"] < wb["median"]["high"]
    assert 3e4 < w["p05"] < 7e4 and 2e5 < w["p95"] < 4e5, (w["p05"], w["p95"])
    _docs(w["median"], "1.32e5", what="median final angular speed")
    # 5.2: late-time spin-precession about the max or min axis, min preferred
    t = o["tumbling"]
    assert t["fraction_min_axis"] > t["fraction_max_axis"], t
    assert t["nearest_axis_fraction"]["min"] > max(t["nearest_axis_fraction"]["mid"],
                                                   t["nearest_axis_fraction"]["max"]), t


def test_spin_sweep(study):
    cases = {c["initial_angular_speed_deg_s"]: c for c in study["spin_study"]}
    assert sorted(cases) == [0.0, 1e3, 1e4, 1e5, 1e6]
    steady = study["steady_tumbling"]["steady_tumbling_rate_deg_s"]
    _docs(steady, "1.32e5", what="steady tumbling rate")
    base = cases[0.0]
    # 5.3: below the steady rate the final rates and distances are the same as without spin
    for w0 in (1e3, 1e4):
        c = cases[w0]
        assert c["final_angular_speed_deg_s"]["median"] == pytest.approx(steady, rel=0.25), w0
        assert c["distance_m"]["median"] == pytest.approx(base["distance_m"]["median"], rel=0.05), w0
    _docs(cases[1e3]["final_angular_speed_deg_s"]["median"], "1.52e5", what="final median, 1e3 deg/s")
    _docs(cases[1e4]["final_angular_speed_deg_s"]["median"], "1.38e5", what="final median, 1e4 deg/s")
    _docs(cases[1e3]["distance_m"]["median"], "103.4", what="distance median, 1e3 deg/s")
    _docs(cases[1e4]["distance_m"]["median"], "101.5", what="distance median, 1e4 deg/s")
    # at 1e5 deg/s the final rate is above the steady rate; at 1e6 centred on the initial rate with a
    # smaller relative spread
    assert cases[1e5]["final_angular_speed_deg_s"]["median"] > steady
    top = cases[1e6]["final_angular_speed_deg_s"]
    assert top["median"] == pytest.approx(1e6, rel=0.1)
    spread = {k: (c["final_angular_speed_deg_s"]["p95"] - c["final_angular_speed_deg_s"]["p05"])
              / c["final_angular_speed_deg_s"]["median"] for k, c in cases.items()}
    assert spread[1e6] < spread[0.0] / 2, spread
    _docs(cases[1e5]["final_angular_speed_deg_s"]["median"], "1.88e5", what="final median, 1e5 deg/s")
    _docs(top["median"], "1.01e6", what="final median, 1e6 deg/s")
    # Figure 5-10: above the steady rate a larger mean distance, a much larger spread, and the left
    # skew turns right: documented means 99.8 -> 114.2 -> 138.1 m, p95 123.9 -> 189.6 -> 284.4 m
    means = [cases[w]["distance_m"]["mean"] for w in (0.0, 1e5, 1e6)]
    p95 = [cases[w]["distance_m"]["p95"] for w in (0.0, 1e5, 1e6)]
    assert means[0] < means[1] < means[2] and p95[0] < p95[1] < p95[2], (means, p95)
    assert base["distance_m"]["skewness"] < 0 < cases[1e5]["distance_m"]["skewness"]
    assert cases[1e6]["distance_m"]["skewness"] > 0
    for got, printed in zip(means + p95, ("99.8", "114.2", "138.1", "123.9", "189.6", "284.4"), strict=True):
        _docs(got, printed, what="spin-sweep distance mean / p95")


def test_size_sweep(study):
    sizes = {round(c["length_m"], 3): c for c in study["size_study"]}
    assert sorted(sizes) == [0.01, 0.02, 0.03, 0.04, 0.05]
    order = sorted(sizes)
    assert all(sizes[L]["stop_distance_m"] == 25.0 for L in order)
    at = {L: sizes[L]["at_stop_distance"] for L in order}  # the members that reached 25 m
    mean_v = [at[L]["final_speed_m_s"]["mean"] for L in order]
    one_dof = [sizes[L]["one_dof_final_speed_m_s"] for L in order]
    drift = [at[L]["final_drift_m"]["mean"] for L in order]
    spin = [at[L]["final_angular_speed_deg_s"]["median"] for L in order]
    # Figure 5-11: the speed at 25 m falls as fragments get smaller, left-skewed; the 1DOF model
    # slightly over-predicts the mean (documented 5-10 % above)
    assert all(a < b for a, b in zip(mean_v, mean_v[1:], strict=False)), mean_v
    assert all(at[L]["final_speed_m_s"]["skewness"] < 0 for L in order)
    for v, v1 in zip(mean_v, one_dof, strict=True):
        assert 1.0 < v1 / v < 1.11, (v1, v)
    printed = ("912", "1469", "1735", "1888", "1982", "1003", "1595", "1855", "1999", "2091")
    for got, p in zip(mean_v + one_dof, printed, strict=True):
        _docs(got, p, what="size-sweep speed at 25 m")
    # Figure 5-12: smaller fragments drift more, levelling off from 3 cm
    assert all(a > b for a, b in zip(drift, drift[1:], strict=False)), drift
    assert drift[0] - drift[2] > 2 * (drift[2] - drift[4]), "levels off from 3 cm"
    for got, p in zip(drift, ("0.79", "0.60", "0.49", "0.44", "0.41"), strict=True):
        _docs(got, p, what="size-sweep mean drift at 25 m")
    # Figure 5-13: angular speed falls with size; the 4.4 cm fragment keeps ~60 % of its steady rate
    # after 25 m (documented: the 4 cm case, 8.9e4 / 1.32e5 = 67 %)
    assert all(a > b for a, b in zip(spin, spin[1:], strict=False)), spin
    steady = study["steady_tumbling"]["steady_tumbling_rate_deg_s"]
    assert 0.5 < at[0.04]["final_angular_speed_deg_s"]["median"] / steady < 0.8
    for got, p in zip(spin, ("6.8e5", "2.3e5", "1.4e5", "8.9e4", "7.8e4"), strict=True):
        _docs(got, p, what="size-sweep angular speed median")
