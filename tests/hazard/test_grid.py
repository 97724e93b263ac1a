"""PolarGrid: rings, exact areas, binning, validation; the distance interpolation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fragmodel.hazard.grid import PolarGrid, distance_where


def test_rings_are_geometric_up_to_the_first_edge_beyond_r_max():
    g = PolarGrid(r_min_m=5.0, r_max_m=5000.0, growth=0.10)
    e = g.edges_m
    assert np.allclose(e, 5.0 * 1.1 ** np.arange(e.size), rtol=1e-14, atol=0), "e_k = r_min 1.1^k (rel 1e-14)"
    assert e[-1] >= 5000.0 > e[-2], "the last edge is the first >= r_max"
    assert g.n_rings == e.size - 1 == 73, "ln(1000)/ln(1.1) = 72.5 -> 73 rings"
    assert np.allclose(g.centres_m, np.sqrt(e[:-1] * e[1:]), rtol=1e-15, atol=0), "centres geometric means"
    assert PolarGrid(r_min_m=1.0, r_max_m=1.21, growth=0.1).n_rings == 2, "an r_max on an edge is that edge"


def test_ground_cell_areas_are_exact():
    g = PolarGrid(r_min_m=5.0, r_max_m=2000.0, growth=0.15, n_sectors=7)
    e = g.edges_m
    assert g.cell_area_m2.shape == (g.n_rings, 7)
    assert g.cell_area_m2.sum() == pytest.approx(math.pi * (e[-1] ** 2 - e[0] ** 2), rel=1e-12), (
        "sum of ground cells = pi (e_last^2 - e_0^2) (rel 1e-12: summation rounding)"
    )
    k = 3
    assert g.cell_area_m2[k, 0] == pytest.approx(math.pi * (e[k + 1] ** 2 - e[k] ** 2) / 7, rel=1e-14), (
        "one cell = annulus / n_sectors (rel 1e-14)"
    )


def test_sphere_band_areas():
    g = PolarGrid(n_sectors=12)
    r = g.centres_m
    band = g.sphere_area_m2.sum(axis=1)
    assert np.allclose(band, 2 * math.pi * r**2 * 2 * math.sin(math.radians(10)), rtol=1e-13, atol=0), (
        "band [-10, 10] deg of sphere R: 2 pi R^2 (2 sin 10 deg) (rel 1e-13)"
    )
    whole = PolarGrid(inflight_band_deg=(-90, 90)).sphere_area_m2.sum(axis=1)
    assert np.allclose(whole, 4 * math.pi * r**2, rtol=1e-13, atol=0), (
        "the whole sphere is 4 pi R^2 (rel 1e-13)"
    )
    assert not np.allclose(whole, 4 * r**2), "and not 4 R^2 (pitfall 3)"


def test_sector_index_wraps():
    g = PolarGrid(n_sectors=12)
    az = np.array([0.0, 29.999, 30.0, 359.999, 360.0, 720.0 + 45.0, -1.0, np.nan])
    assert g.sector_index(az).tolist() == [0, 0, 1, 11, 0, 1, 11, -1], (
        "360 wraps to 0, -1 deg is the last sector"
    )
    assert np.allclose(g.azimuth_deg, np.arange(12) * 30 + 15), "sector centres"
    assert g.azimuth_edges_deg[0] == 0.0 and g.azimuth_edges_deg[-1] == 360.0


def test_ring_index_outside_is_minus_one():
    g = PolarGrid(r_min_m=5.0, r_max_m=50.0, growth=0.5)
    e = g.edges_m
    r = np.array([4.99, 5.0, 7.4, 7.5, e[-1] - 1e-9, e[-1], 1e9, np.nan])
    assert g.ring_index(r).tolist() == [-1, 0, 0, 1, g.n_rings - 1, -1, -1, -1], "[e_k, e_k+1), outside -1"


def test_in_band():
    g = PolarGrid(inflight_band_deg=(-10, 10))
    assert g.in_band([-10.0, 0.0, 9.99, 10.0, np.nan, -11]).tolist() == [
        True,
        True,
        True,
        False,
        False,
        False,
    ]


@pytest.mark.parametrize(
    ("kw", "key"),
    [
        ({"r_min_m": 0.0}, "grid.r_min_m"),
        ({"r_min_m": float("nan")}, "grid.r_min_m"),
        ({"r_max_m": 4.0}, "grid.r_max_m"),
        ({"growth": -0.1}, "grid.growth"),
        ({"growth": 1e-6}, "grid.growth"),
        ({"n_sectors": 0}, "grid.sectors"),
        ({"n_sectors": 2.5}, "grid.sectors"),
        ({"inflight_band_deg": (10, -10)}, "grid.inflight_band_deg"),
        ({"inflight_band_deg": (-100, 10)}, "grid.inflight_band_deg"),
        ({"inflight_band_deg": 5}, "grid.inflight_band_deg"),
    ],
)
def test_bad_parameters_name_the_key(kw, key):
    with pytest.raises(ValueError) as err:
        PolarGrid(**kw)
    msg = str(err.value)
    assert msg.startswith(key) and "\n" not in msg, f"one line naming {key}: {msg!r}"


def test_to_dict():
    d = PolarGrid().to_dict()
    for key in (
        "r_min_m",
        "r_max_m",
        "growth",
        "n_sectors",
        "inflight_band_deg",
        "n_rings",
        "edges_m",
        "centres_m",
    ):
        assert key in d, f"grid.to_dict() has {key!r}"


def test_distance_exact_for_a_power_law():
    g = PolarGrid(r_min_m=5.0, r_max_m=5000.0, growth=0.1)
    r = g.centres_m
    q = 1e4 / (4 * math.pi * r**2)
    c = 0.0179
    d, k, s = distance_where(r, q, c)
    assert float(d) == pytest.approx(math.sqrt(1e4 / (4 * math.pi * c)), rel=1e-12), (
        "log-log interpolation is exact for 1/R^2 (rel 1e-12)"
    )
    assert int(s) == 0 and r[int(k)] <= float(d) < r[int(k) + 1], "bracketed by ring k and k+1"


def test_distance_flags():
    r = np.array([10.0, 20.0, 40.0])
    d, _, s = distance_where(r, np.array([5.0, 4.0, 3.0]), 1.0, at_last_m=50.0)
    assert float(d) == 50.0 and int(s) == 1, "still above at the last ring: at_last_m, status 1"
    d, k, s = distance_where(r, np.array([0.5, 0.4, 0.3]), 1.0)
    assert math.isnan(float(d)) and int(s) == 2 and int(k) == -1, "never reached: NaN, status 2"
    d, _, s = distance_where(r, np.array([4.0, 0.0, 0.0]), 1.0)
    assert 10.0 < float(d) < 20.0 and int(s) == 0, "next ring empty: between the centres (linear in q)"
    d, _, _ = distance_where(r, np.array([[5.0, 4.0, 0.5], [0.1, 0.1, 0.1]]), 1.0)
    assert d.shape == (2,) and np.isnan(d[1]), "vectorised over leading axes"
