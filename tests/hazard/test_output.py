"""hazard.json, hazard.nc, members.parquet / crossings.parquet and the figures, written from a
small synthetic HazardResult (no flights: the arrays are made up, consistent in shape and units)."""

from __future__ import annotations

import io
import json
from types import SimpleNamespace

import numpy as np
import pyarrow.parquet as pq
import pytest

from fragmodel.hazard.config import parse_hazard
from fragmodel.hazard.criteria import criteria as make_criteria
from fragmodel.hazard.output import (
    MAP_VARIABLES,
    crossings_to_parquet,
    members_to_parquet,
    write_hazard_outputs,
)
from fragmodel.hazard.result import CROSSING_COLUMNS, MEMBER_COLUMNS, HazardMembers, HazardResult

#: hazard.json keys that scripts rely on (docs/hazard.md), as dotted paths.
DESIGN_KEYS = ("source.n_fragments", "source.initial_speed_m_s", "source.mott.mu_kg",
               "source.mott.mean_mass_kg", "hfd_m.value", "hfd_m.ci95", "hfd_m.by_sector", "tp12.hfd_m",
               "policy.hfd_m", "warnings", "grid", "criteria", "p_hit_range_m", "furthest_hazardous_m",
               "convergence", "n_members", "seed",
               "timing_s", "config")

TINY_TOML = {
    "source": {"kind": "isotropic", "n_fragments": 1000, "mass_kg": 0.01, "speed_m_s": 1000.0},
    "aero": {"kind": "none"}, "flight": {"gravity": False, "ground": False, "step": "fixed", "dt_s": 1e-3},
    "ensemble": {"n": 300, "seed": 3},
    "grid": {"r_min_m": 5.0, "r_max_m": 500.0, "growth": 0.25, "sectors": 6},
    "output": {"bootstrap": 20},
}


def _grid(cfg):
    return cfg.grid_object()


def synthetic_members(grid, n: int = 300, seed: int = 0) -> HazardMembers:
    """Members thrown uniformly over the sphere, slowing exponentially with range."""
    rng = np.random.default_rng(seed)
    r = np.asarray(grid.centres_m, dtype=float)
    mass = rng.lognormal(np.log(0.005), 0.8, n)
    v0 = np.full(n, 1500.0)
    az = rng.uniform(0, 360, n)
    el = np.degrees(np.arcsin(rng.uniform(-1, 1, n)))
    decay = 150.0 * np.cbrt(mass / 0.005)
    reach = rng.uniform(20, 600, n)
    speed = v0[:, None] * np.exp(-r[None, :] / decay[:, None])
    crossed = r[None, :] <= reach[:, None]
    nan = np.where(crossed, 1.0, np.nan)
    landed = rng.random(n) < 0.9
    impact_r = np.where(landed, reach, np.nan)
    impact_v = np.where(landed, v0 * np.exp(-reach / decay), np.nan)
    return HazardMembers(
        member=np.arange(n, dtype=np.int64), shape=np.where(np.arange(n) % 2, "chunky-1", "example"),
        zone=np.zeros(n, dtype=np.int64), weight=np.full(n, 1000.0 / n), mass_kg=mass,
        scale=np.cbrt(mass / 0.045),
        launch_speed_m_s=v0, launch_azimuth_deg=az, launch_elevation_deg=el,
        launch_angular_speed_deg_s=np.zeros(n), stop_reason=np.where(landed, "ground", "time"),
        time_s=reach / 500.0, steps=np.full(n, 100, dtype=np.int64), landed=landed,
        impact_x_m=impact_r * np.cos(np.radians(az)), impact_y_m=impact_r * np.sin(np.radians(az)),
        impact_range_m=impact_r, impact_azimuth_deg=np.where(landed, az, np.nan), impact_speed_m_s=impact_v,
        impact_energy_j=0.5 * mass * impact_v ** 2, impact_angle_deg=np.where(landed, 30.0, np.nan),
        final_angular_speed_deg_s=rng.uniform(0, 1e5, n), mach_clamped=rng.random(n) < 0.05,
        subsonic=rng.random(n) < 0.1, range_m=r.copy(),
        cross_time_s=nan * r[None, :] / 1000.0, cross_speed_m_s=nan * speed,
        cross_energy_j=nan * 0.5 * mass[:, None] * speed ** 2, cross_azimuth_deg=nan * az[:, None],
        cross_elevation_deg=nan * el[:, None], cross_path_angle_deg=nan * -el[:, None],
    )


def synthetic_analysis(members: HazardMembers, grid, crit):
    """An Analysis stand-in: the maps binned from the members, made-up distances."""
    ns = len(grid.azimuth_deg)
    nr = len(grid.centres_m)
    sector = np.minimum((np.asarray(members.launch_azimuth_deg) / (360.0 / ns)).astype(int), ns - 1)
    lo, hi = grid.inflight_band_deg
    inband = (members.cross_elevation_deg >= lo) & (members.cross_elevation_deg <= hi)
    crossed = np.isfinite(members.cross_time_s) & inband
    haz = crossed & (members.cross_energy_j >= crit.energy_j)
    q_in = np.zeros((nr, ns))
    q_haz = np.zeros((nr, ns))
    for s in range(ns):
        sel = sector == s
        q_in[:, s] = (members.weight[sel, None] * crossed[sel]).sum(0)
        q_haz[:, s] = (members.weight[sel, None] * haz[sel]).sum(0)
    q_in /= grid.sphere_area_m2
    q_haz /= grid.sphere_area_m2
    ground = np.zeros((nr, ns))
    ground_haz = np.zeros((nr, ns))
    ring = np.searchsorted(grid.edges_m, np.nan_to_num(members.impact_range_m, nan=-1.0)) - 1
    ok = members.landed & (ring >= 0) & (ring < nr)
    np.add.at(ground, (ring[ok], sector[ok]), members.weight[ok])
    hz = ok & (members.impact_energy_j >= crit.energy_j)
    np.add.at(ground_haz, (ring[hz], sector[hz]), members.weight[hz])
    maps = {"inflight_density_m2": q_in, "hazardous_inflight_density_m2": q_haz,
            "ground_density_m2": ground / grid.cell_area_m2,
            "hazardous_ground_density_m2": ground_haz / grid.cell_area_m2,
            "p_hit": -np.expm1(-q_haz * crit.presented_area_m2)}
    by = [60.0 + 5 * k for k in range(ns)]
    by[1] = float("nan")
    d = {"hfd_m": {"value": 70.0, "ci95": [62.0, 79.0], "by_sector": by,
                   "by_sector_ci95": [[b - 5, b + 5] for b in by], "n_members": 42,
                   "criterion_m2": crit.density_m2},
         "p_hit_range_m": {"value": 40.0, "ci95": [35.0, 45.0]},
         "furthest_hazardous_m": {"value": 480.0, "ci95": [450.0, float("nan")]},
         "warnings": ["fewer than 10 members set the HFD of sector 1"]}
    return SimpleNamespace(**maps, maps=maps, warnings=d["warnings"], to_dict=lambda: d)


def synthetic_result(n: int = 300) -> HazardResult:
    from fragmodel.hazard.baselines import dod_default_hfd_m, tp12_hfd

    cfg = parse_hazard(TINY_TOML, None, path="tiny.toml")
    grid = _grid(cfg)
    crit = make_criteria("hazardous")
    m = synthetic_members(grid, n)
    a = synthetic_analysis(m, grid, crit)
    source = {"kind": "cylinder", "n_fragments": 1000.0, "initial_speed_m_s": 1500.0,
              "mott": {"mu_kg": 0.0025, "mean_mass_kg": 0.005, "b": 0.0779, "beta": 0.5},
              "casing_mass_kg": 5.0, "charge_mass_kg": 2.0, "net_explosive_weight_kg": 2.0,
              "tnt_equivalence": 1.0, "gurney_m_s": 2440.0, "explosive": "TNT", "height_m": 1.0}
    tp12 = tp12_hfd(initial_speed_m_s=1500.0, mean_mass_kg=0.005, fragments_per_steradian=300.0,
                    criteria=crit)
    return HazardResult(
        config=cfg, source=source, grid=grid, criteria=crit, members=m, analysis=a,
        convergence={"n": [n // 4, n], "hfd_m": [75.0, 70.0], "ci95": [[60.0, 90.0], [62.0, 79.0]]},
        tp12=tp12, policy=dod_default_hfd_m(2.0),
        shapes=[{"name": "example", "kind": "example", "fraction": 0.5},
                {"name": "chunky-1", "kind": "chunky", "fraction": 0.5}],
        warnings=list(a.warnings) + ["15 of 300 members left their coefficient table's Mach range"],
        timing_s={"flights": 1.0, "analysis": 0.1}, seed=3, n=n)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("hazard-out")
    res = synthetic_result()
    return res, out, write_hazard_outputs(res, out)


def _get(d, dotted):
    for k in dotted.split("."):
        assert isinstance(d, dict) and k in d, f"hazard.json lacks {dotted!r} (at {k!r})"
        d = d[k]
    return d


def test_every_file_is_written(written):
    _, out, files = written
    for key in ("json", "netcdf", "members", "crossings", "report", "hazard_map", "density_range",
                "energy_range", "mass_distribution"):
        assert key in files and files[key].exists() and files[key].parent == out, key
    for name in ("hazard.json", "hazard.nc", "members.parquet", "crossings.parquet", "report.html"):
        assert (out / name).exists(), name
    assert all(files[k].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for k in
               ("hazard_map", "density_range", "energy_range", "mass_distribution"))


def test_hazard_json_has_every_design_key_and_no_nan(written):
    res, out, _ = written
    text = (out / "hazard.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    s = json.loads(text)
    for k in DESIGN_KEYS:
        _get(s, k)
    assert s["hfd_m"]["by_sector"][1] is None, "NaN is written as null"
    assert s["furthest_hazardous_m"]["ci95"][1] is None
    assert s["n_members"] == res.n and s["seed"] == 3
    assert s["config"]["ensemble"] == {"n": 300, "seed": 3}
    assert s["study_file"] == "tiny.toml"
    assert s["outputs"]["netcdf"] == "hazard.nc" and s["outputs"]["report"] == "report.html"
    assert s["flights"]["landed"] == int(res.members.landed.sum())


def test_hazard_nc_opens_with_xarray_with_units(written):
    import xarray as xr

    res, out, _ = written
    g = res.grid
    with xr.open_dataset(out / "hazard.nc") as ds:
        assert set(ds.coords) >= {"range_m", "azimuth_deg"}
        np.testing.assert_allclose(ds["range_m"].values, g.centres_m)
        np.testing.assert_allclose(ds["azimuth_deg"].values, g.azimuth_deg)
        assert ds["range_m"].attrs["units"] == "m" and ds["azimuth_deg"].attrs["units"] == "degree"
        np.testing.assert_allclose(ds["range_edges_m"].values, g.edges_m)
        np.testing.assert_allclose(ds["range_m_bounds"].values[:, 0], g.edges_m[:-1])
        for name, (units, _) in MAP_VARIABLES.items():
            v = ds[name]
            assert v.dims == ("range_m", "azimuth_deg"), name
            assert v.attrs["units"] == units and v.attrs["long_name"], name
            np.testing.assert_allclose(v.values, getattr(res.analysis, name), equal_nan=True)
        assert ds["inflight_density_m2"].attrs["units"] == "m-2" and ds["p_hit"].attrs["units"] == "1"
        assert ds["cell_area_m2"].attrs["units"] == "m2"
        np.testing.assert_allclose(ds["cell_area_m2"].values, g.cell_area_m2)
        for name in ("ground_density_m2", "hazardous_ground_density_m2"):
            assert ds[name].attrs["cell_measures"] == "area: cell_area_m2"
        assert ds.attrs["hfd_m"] == 70.0
        np.testing.assert_allclose(ds.attrs["hfd_ci95_m"], [62.0, 79.0])
        assert ds.attrs["criteria_energy_j"] == pytest.approx(78.6374, rel=1e-5)
        assert ds.attrs["criteria_density_m2"] == pytest.approx(1 / 55.741824)
        assert np.isnan(ds["hfd_by_sector_m"].values[1])
        assert ds.attrs["policy_hfd_m"] == pytest.approx(res.policy["hfd_m"])


def test_members_parquet_reads_back_with_the_columns(written):
    res, out, _ = written
    t = pq.read_table(out / "members.parquet")
    assert t.num_rows == res.n
    assert t.column_names[:len(MEMBER_COLUMNS)] == list(MEMBER_COLUMNS)
    assert {"n_crossings", "max_cross_range_m"} <= set(t.column_names)
    np.testing.assert_array_equal(t["weight"].to_numpy(), res.members.weight)
    np.testing.assert_array_equal(t["impact_energy_j"].to_numpy(), res.members.impact_energy_j)
    assert t.column("shape").to_pylist()[:2] == ["example", "chunky-1"]
    assert t.schema.field("mass_kg").metadata[b"unit"] == b"kg"
    meta = json.loads(t.schema.metadata[b"fragmodel.range_m"])
    np.testing.assert_allclose(meta, res.members.range_m)
    crossed = np.isfinite(res.members.cross_time_s)
    np.testing.assert_array_equal(t["n_crossings"].to_numpy(), crossed.sum(1))
    # the crossings themselves, as list columns: members.parquet alone holds weights, crossings
    # and impacts (issue 22)
    m = res.members
    lists = t["cross_energy_j"].to_pylist()
    ranges = t["cross_range_m"].to_pylist()
    for i in range(res.n):
        k = np.flatnonzero(crossed[i])
        np.testing.assert_array_equal(np.asarray(lists[i], dtype=float), m.cross_energy_j[i, k])
        np.testing.assert_array_equal(np.asarray(ranges[i], dtype=float), m.range_m[k])


def test_crossings_parquet_is_long_form_of_the_crossed_spheres(written):
    res, out, _ = written
    m = res.members
    t = pq.read_table(out / "crossings.parquet")
    crossed = np.isfinite(m.cross_time_s)
    assert t.num_rows == int(crossed.sum())
    assert t.column_names == ["member", "ring", "range_m", *CROSSING_COLUMNS]
    i, k = t["member"].to_numpy(), t["ring"].to_numpy()
    np.testing.assert_array_equal(t["range_m"].to_numpy(), m.range_m[k])
    np.testing.assert_array_equal(t["cross_energy_j"].to_numpy(), m.cross_energy_j[i, k])
    assert np.isfinite(t["cross_speed_m_s"].to_numpy()).all()


def test_parquet_writers_take_a_binary_file_object(written):
    res, out, _ = written
    buf = io.BytesIO()
    assert members_to_parquet(res.members, buf) is buf
    assert buf.getvalue() == (out / "members.parquet").read_bytes()
    buf = io.BytesIO()
    assert crossings_to_parquet(res.members, buf) is buf
    assert pq.read_table(io.BytesIO(buf.getvalue())).num_rows > 0


def test_outputs_without_figures_or_report(tmp_path):
    files = write_hazard_outputs(synthetic_result(80), tmp_path, figures=False, report=False)
    assert set(files) == {"json", "netcdf", "members", "crossings"}
    assert not list(tmp_path.glob("*.png")) and not (tmp_path / "report.html").exists()
    with pytest.raises(ValueError, match="not a directory"):
        write_hazard_outputs(synthetic_result(80), files["json"])


def test_figures_go_to_memory_too():
    from fragmodel.plots import hazard as P

    res = synthetic_result(60)
    g = res.grid
    q = res.analysis.hazardous_inflight_density_m2
    buf = io.BytesIO()
    assert P.plot_hazard_map(buf, g.edges_m, g.azimuth_edges_deg, q, criterion_m2=res.criteria.density_m2,
                             hfd_m=70.0, hfd_by_sector_m=[60] * 6, tp12_m=100.0, policy_m=200.0,
                             radius="linear") is buf
    assert buf.getvalue()[:4] == b"\x89PNG"
    buf = io.BytesIO()
    P.plot_hazard_map(buf, g.edges_m, g.azimuth_edges_deg, np.zeros_like(q), criterion_m2=0.01)  # none
    assert buf.getvalue()[:4] == b"\x89PNG"
    with pytest.raises(ValueError, match="shape"):
        P.plot_hazard_map(io.BytesIO(), g.edges_m, g.azimuth_edges_deg, q[:-1], criterion_m2=0.01)


def test_pooled_interval_brackets_the_pooled_density():
    from fragmodel.plots.hazard import pooled_density_interval

    res = synthetic_result(300)
    g = res.grid
    q = res.analysis.hazardous_inflight_density_m2
    pooled = (q * g.sphere_area_m2).sum(1) / g.sphere_area_m2.sum(1)
    ci = pooled_density_interval(res.members, g, res.criteria.energy_j, resamples=200, seed=1)
    some = pooled > 0
    assert some.sum() >= 3
    assert np.all(ci[some, 0] <= pooled[some] * 1.0001) and np.all(ci[some, 1] >= pooled[some] * 0.9999)
    assert np.all(ci[some, 0] < ci[some, 1])


def test_outputs_from_the_real_analysis(tmp_path):
    """The same files from :func:`fragmodel.hazard.analysis.analyse` of the synthetic members (the
    names the writers read are the analysis's own)."""
    import xarray as xr

    from fragmodel.hazard.analysis import analyse

    res = synthetic_result(200)
    res.analysis = analyse(res.members, res.grid, res.criteria, bootstrap=20, seed=1)
    files = write_hazard_outputs(res, tmp_path, figures=False)
    s = json.loads(files["json"].read_text())
    for k in DESIGN_KEYS:
        _get(s, k)
    with xr.open_dataset(files["netcdf"]) as ds:
        np.testing.assert_allclose(ds["hazardous_inflight_density_m2"].values,
                                   res.analysis.hazardous_inflight_density_m2)
    assert "Distances and baselines" in files["report"].read_text()
