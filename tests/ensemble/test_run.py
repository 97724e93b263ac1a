"""run_members: a member's result depends only on (spec, index); exports round-trip."""

import csv

import numpy as np
import pyarrow.parquet as pq
import pytest

from fragmodel.ensemble import EnsembleSpec, MemberResults, run_members, summarize
from fragmodel.ensemble.summary import SummaryOptions
from fragmodel.flight import FlightConfig

from .conftest import same_columns


@pytest.fixture(scope="module")
def spec(fragment, table, short_config):
    return EnsembleSpec(fragment, table, short_config, n=6, seed=99,
                        angular_speed_deg_s={"kind": "uniform", "low": 0.0, "high": 2e4})


@pytest.fixture(scope="module")
def full(spec):
    return run_members(spec, workers=1)


def test_member_flown_alone_is_identical(spec, full):
    for i in (0, 4):
        alone = run_members(spec, [i], workers=1)
        assert same_columns(alone, full.take([i])) == [], f"member {i} re-flown alone differs"
        h, g = alone.histories[0], full.histories[i]
        assert all(np.array_equal(h[k], g[k]) for k in h), "histories identical too"


def test_batch_order_workers_and_extension(spec, full):
    rev = run_members(spec, [5, 3, 1], workers=2)  # two threads, another order
    assert same_columns(rev, full.take([5, 3, 1])) == []
    ext = run_members(spec.with_(n=9), [6, 7, 8], workers=1)
    whole = run_members(spec.with_(n=9), workers=1)
    assert same_columns(whole.take(np.arange(6)), full) == [], "first N members unchanged by N -> N+K"
    assert same_columns(whole.take([6, 7, 8]), ext) == []


def test_history_and_stations_do_not_change_results(spec, full):
    """The study reuses the orientation ensemble (histories, stations) for an identical spin case."""
    plain = spec.with_(config=FlightConfig(stops=spec.config.stops, environment=spec.config.environment,
                                           integrator=spec.config.integrator))
    res = run_members(plain, workers=1)
    for k in ("time_s", "distance_m", "final_position_m", "final_velocity_m_s", "final_omega_body_rad_s",
              "final_quaternion", "steps"):
        assert np.array_equal(res[k], full[k]), k


def test_results_columns(spec, full):
    assert list(full.member_index) == list(range(6))
    assert set(full["stop_reason"]) == {"horizontal_speed"}
    assert np.allclose(full["final_horizontal_speed_m_s"], 2000.0, rtol=1e-9), "event located exactly"
    assert np.all(full["initial_angular_speed_rad_s"] <= np.radians(2e4) + 1e-12)
    assert set(full["tumbling"]) <= {"max", "min", "other"} and all(full["tumbling"])
    assert full["station_drift_m"].shape == (6, 2)
    assert np.allclose(full["final_drift_m"], np.hypot(full["final_position_m"][:, 1],
                                                       full["final_position_m"][:, 2]))
    s = summarize(full, options=SummaryOptions(bootstrap_seed=1))
    assert s["n"] == 6 and s["distance_m"]["n"] == 6 and len(s["lateral_drift"]) == 2
    assert s["bootstrap"]["distance_m"]["median"]["low"] <= s["distance_m"]["median"]


def test_parquet_and_csv_round_trip(full, tmp_path):
    res = full.with_case("orientation")
    res.to_parquet(tmp_path / "m.parquet")
    back = MemberResults.from_arrow(pq.read_table(tmp_path / "m.parquet"))
    assert same_columns(back, MemberResults(res.columns, res.stations_m)) == []
    assert "station_drift_m@5m" in back.flat_columns()
    res.to_csv(tmp_path / "m.csv")
    with open(tmp_path / "m.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and rows[0]["case"] == "orientation"
    assert float(rows[2]["distance_m"]) == res["distance_m"][2], "CSV floats read back bit-identical"
    assert float(rows[1]["initial_quaternion_w"]) == res["initial_quaternion"][1, 0]


def test_csv_angular_speeds_are_in_deg_s(full, tmp_path):
    """Issue 25, item 7: the members CSV gave angular speeds in rad/s where the report, the
    summaries, the page and statistics.csv give deg/s. The CSV now carries deg/s (column names
    ``..._deg_s``); Parquet keeps the library's rad/s."""
    full.to_csv(tmp_path / "m.csv")
    with open(tmp_path / "m.csv") as fh:
        rows = list(csv.DictReader(fh))
    header = list(rows[0])
    assert not [h for h in header if "rad_s" in h], header
    assert "final_angular_speed_deg_s" in header and "initial_omega_body_deg_s_x" in header
    assert any(h.startswith("station_angular_speed_deg_s@") for h in header)
    for i, r in enumerate(rows):
        assert float(r["final_angular_speed_deg_s"]) == pytest.approx(
            np.degrees(full["final_angular_speed_rad_s"][i]), rel=1e-15)
    full.to_parquet(tmp_path / "m.parquet")
    assert "final_angular_speed_rad_s" in pq.read_table(tmp_path / "m.parquet").column_names


def test_csv_text_cells_cannot_run_as_formulas(full, tmp_path):
    """Issue 25, item 10: a label starting with = + - @ went unchanged into the members CSV, where
    a spreadsheet runs it. Text cells get a leading quote (OWASP); numbers (negative ones too) and
    the Parquet file are unchanged."""
    bad = '=HYPERLINK("http://x.invalid","open")'
    res = full.with_case(bad, analysis="-orientation")
    res.to_csv(tmp_path / "m.csv")
    with open(tmp_path / "m.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["case"] for r in rows} == {"'" + bad} and {r["analysis"] for r in rows} == {"'-orientation"}
    negative = [k for k, v in full.flat_columns().items() if v.dtype.kind == "f" and (v < 0).any()]
    assert negative, "the fixture has negative numbers to keep"
    assert float(rows[0][negative[0]]) == full.flat_columns()[negative[0]][0], "a number keeps its sign"
    res.to_parquet(tmp_path / "m.parquet")
    assert set(pq.read_table(tmp_path / "m.parquet").column("case").to_pylist()) == {bad}


def test_study_uses_all_cores_above_the_small_batch_size_with_the_same_members(spec, full, monkeypatch):
    """Without --workers a batch over ``one_core_up_to`` flies on every core (fly_batch's threads:
    no pool to start), a smaller one or a one-core machine on one; no member changes."""
    from fragmodel.ensemble import study
    from fragmodel.ensemble.run import RunInfo
    from fragmodel.ensemble.spec import sample_members
    from fragmodel.ensemble.study import policy as study_policy
    from fragmodel.flight import Body

    states, _ = sample_members(spec, np.arange(6))
    body = Body.from_mass_properties(spec.fragment.mass)
    for cores, up_to, expect in ((2, 5, (2, "threads")), (2, 6, (1, "small")), (1, 2, (1, "one core"))):
        monkeypatch.setattr(study_policy, "cores", lambda c=cores: c)
        decisions = []
        res = study._fly(body, spec.aero, states, spec.config, None, None, False, RunInfo(), decisions,
                         "t", study.ParallelPolicy(one_core_up_to=up_to))
        assert (decisions[0]["workers"], decisions[0]["reason"]) == expect, (cores, up_to, decisions)
        assert np.array_equal(res.position_m, full["final_position_m"]), decisions
        assert np.array_equal(res.omega_body_rad_s, full["final_omega_body_rad_s"]), decisions
        assert len(res.histories) == 6
        assert np.array_equal(res.histories[4][:, 11:14], full.histories[4]["omega_body_rad_s"]), decisions
        assert res.parallel == ("threads" if expect[0] == 2 else "none"), res.parallel


def test_exports_to_memory_are_the_file_bytes(full, tmp_path):
    """to_csv and to_parquet take a binary file-like object too (the service exports in memory):
    the bytes are those of the file, written at the buffer's position, the buffer left open."""
    import io

    res = full.with_case("orientation")
    buf = io.BytesIO(b"head:")
    buf.seek(0, io.SEEK_END)
    assert res.to_csv(buf) is buf and not buf.closed
    assert buf.getvalue() == b"head:" + res.to_csv(tmp_path / "m.csv").read_bytes()
    pbuf = io.BytesIO()
    assert res.to_parquet(pbuf) is pbuf and not pbuf.closed
    back = MemberResults.from_arrow(pq.read_table(io.BytesIO(pbuf.getvalue())))
    assert same_columns(back, MemberResults(res.columns, res.stations_m)) == []
    disk = pq.read_table(res.to_parquet(tmp_path / "m.parquet"))
    assert pq.read_table(io.BytesIO(pbuf.getvalue())).equals(disk)
