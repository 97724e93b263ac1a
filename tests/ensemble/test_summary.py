"""fragmodel.ensemble.summary.summarize: the one summary block (study and catalogue), its keys,
its units and its options."""

import json
import math

import numpy as np
import pytest

from fragmodel.ensemble import EnsembleSpec, run_members
from fragmodel.ensemble.stats import QUANTILE_KEYS, bootstrap_quantiles, histogram, quantile_block
from fragmodel.ensemble.summary import QUANTITIES, SummaryOptions, summarize
from fragmodel.ensemble.tumbling import TumblingOptions

TOP_KEYS = {"n", "stop_reasons", *QUANTITIES, "lateral_drift", "histogram", "tumbling", "bootstrap"}


@pytest.fixture(scope="module")
def members(fragment, table, short_config):
    spec = EnsembleSpec(fragment, table, short_config, n=8, seed=5,
                        angular_speed_deg_s={"kind": "uniform", "low": 0.0, "high": 2e4})
    return run_members(spec, workers=1)


def test_keys_units_and_values(members):
    s = summarize(members)
    assert set(s) == TOP_KEYS, sorted(s)
    assert s["n"] == 8 and sum(s["stop_reasons"].values()) == 8
    for k in QUANTITIES:
        assert set(s[k]) == {*QUANTILE_KEYS, "n"}, k
    # deg/s from the samples in deg/s (bit for bit), never a scaled rad/s block
    deg = np.asarray(members["final_angular_speed_rad_s"]) * (180.0 / math.pi)
    assert s["final_angular_speed_deg_s"] == quantile_block(deg)
    assert s["final_angular_speed_deg_s"]["median"] == pytest.approx(
        math.degrees(float(np.median(members["final_angular_speed_rad_s"]))), rel=1e-12)
    assert s["distance_m"] == quantile_block(members["distance_m"])
    assert s["final_drift_m"] == quantile_block(members["final_drift_m"])
    assert s["histogram"]["final_angular_speed_deg_s"] == histogram(deg, 15, log=True)
    assert [r["x_m"] for r in s["lateral_drift"]] == [5.0, 10.0]
    assert s["bootstrap"] is None, "no bootstrap without a seed"
    json.dumps(s, allow_nan=False)


def test_stations_default_and_override(members):
    default = summarize(members)["lateral_drift"]
    assert default == summarize(members, stations_m=members.stations_m)["lateral_drift"]
    assert summarize(members, stations_m=[5.0, 10.0])["lateral_drift"] == default
    assert summarize(members, stations_m=[])["lateral_drift"] == [], "no stations: no drift block"
    with pytest.raises(ValueError):
        summarize(members, stations_m=[5.0, 10.0, 20.0])  # the drift columns hold two stations


def test_tumbling_block(members):
    s = summarize(members)
    t = s["tumbling"]
    assert t["classified"] is True and t["n"] + t["n_unclassified"] == 8
    assert t["fraction_max_axis"] + t["fraction_min_axis"] + t["fraction_other"] == pytest.approx(1.0)
    assert t["options"] == {"window_fraction": TumblingOptions().window_fraction,
                            "max_cone_deg": TumblingOptions().max_cone_deg,
                            "sign_fraction": TumblingOptions().sign_fraction}
    assert sum(t["nearest_axis_fraction"].values()) == pytest.approx(1.0)
    assert summarize(members, options=SummaryOptions(tumbling=None))["tumbling"] is None
    unlabelled = members.take(np.arange(8))
    unlabelled.columns["tumbling"] = np.array([""] * 8, dtype=object)
    assert summarize(unlabelled)["tumbling"] == {"classified": False, "n_unclassified": 8}


def test_bootstrap_keys(members):
    opt = SummaryOptions(bootstrap_seed=3, bootstrap_resamples=50, bootstrap_keys=("final_speed_m_s",))
    b = summarize(members, options=opt)["bootstrap"]
    assert list(b) == ["final_speed_m_s"]
    assert b["final_speed_m_s"] == bootstrap_quantiles(members["final_speed_m_s"], 3, 50, 0.95)
    with pytest.raises(ValueError, match="bootstrap_keys: unknown"):
        SummaryOptions(bootstrap_keys=("final_angular_speed_rad_s",))
    with pytest.raises(ValueError, match="bootstrap_resamples"):
        SummaryOptions(bootstrap_seed=1, bootstrap_resamples=5)
    with pytest.raises(ValueError, match="histogram_bins"):
        SummaryOptions(histogram_bins=0)


def test_subset_equals_masked_blocks_and_empty_subset(members):
    """A size case summarises the members that reached its stop distance: the blocks of the subset
    are those of the masked samples (NaN left out), and no member gives null blocks, not a crash."""
    mask = np.arange(8) % 3 != 0
    sub = summarize(members.take(mask))
    for k in ("final_speed_m_s", "final_drift_m"):
        assert sub[k] == quantile_block(np.where(mask, members[k], np.nan)), k
    empty = summarize(members.take(np.zeros(8, dtype=bool)))
    assert empty["n"] == 0 and empty["stop_reasons"] == {} and empty["distance_m"]["median"] is None
    json.dumps(empty, allow_nan=False)


def test_histogram_of_values_a_few_ulps_apart():
    """Every member stopped at the stop distance (25 m, to a few ulps): numpy cannot make 15
    finite bins over that span; the histogram widens it instead of failing."""
    x = 25.0 + np.arange(4) * np.spacing(25.0)
    h = histogram(x, 15)
    assert sum(h["counts"]) == 4 and h["edges"][0] < 25.0 < h["edges"][-1]
