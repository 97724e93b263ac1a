"""Statistics on samples with known answers."""

import numpy as np
import pytest
from scipy import stats as sps

from fragmodel.ensemble.stats import (
    QUANTILE_KEYS,
    bootstrap_quantiles,
    drift_statistics,
    histogram,
    quantile_block,
    skewness,
)


def test_quantile_block_exact_small_array():
    # type-7 quantiles of 1..5: position (n-1)p; exact by hand
    b = quantile_block([5.0, 1.0, 3.0, 2.0, 4.0])
    assert set(QUANTILE_KEYS) <= set(b)
    assert b["min"] == 1.0 and b["max"] == 5.0
    assert b["median"] == 3.0 and b["mean"] == 3.0
    assert b["p25"] == 2.0 and b["p75"] == 4.0
    assert b["p05"] == pytest.approx(1.2, abs=1e-15) and b["p95"] == pytest.approx(4.8, abs=1e-15)
    assert b["skewness"] == 0.0, "a symmetric sample has zero skewness exactly"
    assert b["n"] == 5


def test_skewness_exact_and_sign():
    x = np.array([0.0, 0.0, 0.0, 3.0])
    # mean 0.75; m2 = (3*0.5625 + 5.0625)/4 = 1.6875; m3 = (3*-0.421875 + 11.390625)/4 = 2.53125
    assert skewness(x) == pytest.approx(2.53125 / 1.6875 ** 1.5, rel=1e-14)
    assert skewness(-x) == pytest.approx(-skewness(x), rel=1e-14), "left tail -> negative skewness"
    assert skewness(x) == pytest.approx(sps.skew(x, bias=True), rel=1e-12)
    assert skewness([1.0, 1.0, 1.0]) == 0.0 and skewness([1.0, 2.0]) == 0.0


def test_nan_members_are_skipped():
    b = quantile_block([1.0, np.nan, 3.0])
    assert b["n"] == 2 and b["median"] == 2.0
    e = quantile_block([np.nan])
    assert e["n"] == 0 and np.isnan(e["median"])
    with pytest.raises(ValueError, match=r"shape \(n,\)"):
        quantile_block(np.zeros((2, 2)))


def test_normal_sample_quantiles_within_sampling_error():
    rng = np.random.default_rng(12345)
    n = 20000
    x = rng.normal(10.0, 2.0, n)
    b = quantile_block(x)
    # standard error of the p-quantile: sqrt(p(1-p)/n)/pdf(z_p) * sigma; 5 standard errors
    for key, p in (("p05", 0.05), ("p25", 0.25), ("median", 0.5), ("p75", 0.75), ("p95", 0.95)):
        z = sps.norm.ppf(p)
        se = np.sqrt(p * (1 - p) / n) / sps.norm.pdf(z) * 2.0
        assert abs(b[key] - (10.0 + 2.0 * z)) < 5 * se, f"{key}: {b[key]} vs {10 + 2 * z} (5 SE = {5 * se})"
    # skewness of a normal sample: SE ~ sqrt(6/n)
    assert abs(b["skewness"]) < 5 * np.sqrt(6.0 / n), "normal sample skewness within 5 SE of 0"
    assert abs(b["mean"] - 10.0) < 5 * 2.0 / np.sqrt(n)


def test_lognormal_is_right_skewed():
    rng = np.random.default_rng(1)
    x = rng.lognormal(0.0, 0.5, 5000)
    s = 0.5 ** 2
    exact = (np.exp(s) + 2) * np.sqrt(np.exp(s) - 1)  # 1.75 for sigma 0.5
    assert skewness(x) == pytest.approx(exact, rel=0.25), "lognormal skewness within 25 % (heavy tail)"


def test_histogram_counts_and_log_edges():
    h = histogram([0.5, 1.5, 1.6, 2.5], bins=3, range_=(0.0, 3.0))
    assert h["counts"] == [1, 2, 1] and h["edges"] == [0.0, 1.0, 2.0, 3.0]
    hl = histogram([1.0, 10.0, 100.0], bins=2, log=True)
    assert hl["edges"] == pytest.approx([1.0, 10.0, 100.0]) and sum(hl["counts"]) == 3


def test_bootstrap_is_seeded_and_covers_truth():
    rng = np.random.default_rng(7)
    x = rng.normal(0.0, 1.0, 400)
    a = bootstrap_quantiles(x, seed=3, n_resamples=500)
    b = bootstrap_quantiles(x, seed=3, n_resamples=500)
    assert a == b, "same seed -> identical intervals"
    for k in QUANTILE_KEYS:
        assert a[k]["low"] <= a[k]["high"]
    # coverage: over 60 independent samples the 95 % interval of the median holds the true 0 in
    # about 57 of them; binomial(60, 0.95) gives >= 50 with probability > 0.999 (the percentile
    # bootstrap under-covers slightly at n = 100, hence the margin)
    hits = 0
    for r in range(60):
        y = np.random.default_rng(1000 + r).normal(0.0, 1.0, 100)
        ci = bootstrap_quantiles(y, seed=r, n_resamples=300)["median"]
        hits += ci["low"] < 0.0 < ci["high"]
    assert hits >= 50, f"median interval covered the truth in {hits}/60 samples"
    # the interval width of the median ~ 2 * 1.96 * 1.2533/sqrt(n) = 0.245
    w = a["median"]["high"] - a["median"]["low"]
    assert 0.12 < w < 0.40, f"median interval width {w} near the asymptotic 0.245"
    # the level itself: neither check above tells a 90 % interval from a 95 % one (a 90 % interval
    # covers 54 of 60 and is 0.84 times as wide). The percentile bootstrap of the MEAN of a
    # normal sample is the normal-theory interval mean +- z s / sqrt(n) (s with 1/n, as the
    # resamples use), so its width over 2 z_0.975 s / sqrt(n) is 1 at 95 % and
    # z_0.95 / z_0.975 = 0.839 at 90 %. Bar +-5 %: the Monte Carlo error of the 2.5 % and
    # 97.5 % quantiles of 4000 resamples is ~2 % of the width.
    m = bootstrap_quantiles(x, seed=3, n_resamples=4000)["mean"]
    ratio = (m["high"] - m["low"]) / (2 * 1.959964 * x.std() / np.sqrt(x.size))
    assert ratio == pytest.approx(1.0, abs=0.05), f"mean interval is {ratio:.3f} of the 95 % normal width"
    m90 = bootstrap_quantiles(x, seed=3, n_resamples=4000, confidence=0.90)["mean"]
    ratio90 = (m90["high"] - m90["low"]) / (2 * 1.959964 * x.std() / np.sqrt(x.size))
    assert ratio90 == pytest.approx(1.644854 / 1.959964, abs=0.05), f"90 % interval ratio {ratio90:.3f}"
    with pytest.raises(ValueError, match="confidence"):
        bootstrap_quantiles(x, confidence=1.5)


def test_drift_statistics_exact():
    d = np.array([[0.1, 0.4], [0.3, np.nan], [0.2, 0.8]])
    out = drift_statistics(d, [20.0, 40.0])
    assert out[0]["mean_m"] == pytest.approx(0.2) and out[0]["max_m"] == 0.3
    assert out[0]["mean_ratio"] == pytest.approx(0.01) and out[0]["max_ratio"] == pytest.approx(0.015)
    assert out[1]["n_reached"] == 2 and out[1]["mean_m"] == pytest.approx(0.6)
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        drift_statistics(d, [1.0, 2.0, 3.0])
