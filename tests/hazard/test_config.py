"""Hazard study files: the examples parse, defaults are filled, and every bad file is refused with
one line naming the key path or the CSV row."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from fragmodel.hazard.config import (
    DEFAULT_MACH,
    HazardConfig,
    load_hazard,
    parse_hazard,
)

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"

ISO = {"source": {"kind": "isotropic", "n_fragments": 1000, "mass_kg": 0.01, "speed_m_s": 1000.0}}
CYL = {"source": {"kind": "cylinder", "inner_diameter_m": 0.10, "wall_thickness_m": 0.010, "length_m": 0.30,
                  "casing_density_kg_m3": 7850.0, "charge_density_kg_m3": 1630.0, "explosive": "TNT"}}
ZONES_OK = "theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n60,80,500,1500,0.002\n80,100,800,1600,0.002\n"


def _with(base: dict, **sections) -> dict:
    tree = copy.deepcopy(base)
    for name, value in sections.items():
        if isinstance(value, dict) and isinstance(tree.get(name), dict):
            tree[name].update(value)
        else:
            tree[name] = value
    return tree


def _refused(tree: dict, base_dir=None) -> str:
    with pytest.raises(ValueError) as info:
        parse_hazard(tree, base_dir)
    msg = str(info.value)
    assert "\n" not in msg, f"not one line: {msg!r}"
    return msg


# ----------------------------------------------------------------------------- what is accepted


def test_both_examples_parse():
    iso = load_hazard(EXAMPLES / "hazard-isotropic.toml")
    assert iso.source.kind == "isotropic" and iso.aero.kind == "none"
    assert not iso.flight.gravity and not iso.flight.ground
    assert iso.ensemble.n == 20000 and iso.grid.r_max_m == 2000.0 and iso.warnings == ()
    assert iso.source_object().n_fragments == pytest.approx(10000)
    cyl = load_hazard(EXAMPLES / "hazard-cylinder.toml")
    assert cyl.source.kind == "cylinder" and cyl.source.params["axis"] == (0.0, 0.0, 1.0)
    assert [s.kind for s in cyl.shapes] == ["example", "chunky", "plate", "rod"]
    assert [s.fraction for s in cyl.shapes] == pytest.approx([0.4, 0.3, 0.15, 0.15])
    assert [s.name for s in cyl.shapes] == ["example", "chunky-1", "plate-2", "rod-3"]
    assert cyl.ensemble.n == 100000 and cyl.ensemble.seed == 1
    src = cyl.source_object()
    assert src.n_fragments > 100 and 1000 < src.initial_speed_m_s < 3000
    assert cyl.path.endswith("hazard-cylinder.toml") and cyl.base_dir == EXAMPLES


def test_defaults_are_the_documented_ones():
    cfg = parse_hazard(ISO)
    assert [(s.kind, s.fraction) for s in cfg.shapes] == [("example", 1.0)]
    a = cfg.aero
    assert (a.kind, a.mach, a.step_deg, a.rate_damping) == ("table", DEFAULT_MACH, 15.0, True)
    assert DEFAULT_MACH == (0.01, 0.5, 0.8, 1.2, 2.0, 3.0, 4.5, 6.5, 9.0)
    f = cfg.flight
    assert (f.gravity, f.atmosphere, f.ground, f.time_s, f.step) == (True, "standard", True, 120.0, "scaled")
    assert (f.lengths_per_step, f.rad_per_step, f.dt_max_s, f.dt_s) == (8.0, 0.8, 0.01, 1e-5)
    assert f.angular_speed_deg_s == (0.0, 0.0)
    assert (cfg.ensemble.n, cfg.ensemble.seed) == (10000, 1)
    g = cfg.grid
    assert (g.r_min_m, g.r_max_m, g.growth, g.sectors, g.inflight_band_deg) == (5.0, 5000.0, 0.10, 12,
                                                                               (-10.0, 10.0))
    c = cfg.criteria
    assert (c.set, c.presented_area_m2, c.p_hit) == ("hazardous", 0.58, 0.01)
    assert c.energy_j is None and c.density_m2 is None  # the set's
    assert cfg.output.bootstrap == 200
    assert cfg.source.params["height_m"] == 0.0


def test_to_dict_is_canonical_and_parses_back():
    for path in (EXAMPLES / "hazard-isotropic.toml", EXAMPLES / "hazard-cylinder.toml"):
        cfg = load_hazard(path)
        d = cfg.to_dict()
        assert list(d) == ["source", "shapes", "aero", "flight", "ensemble", "grid", "criteria", "output"]
        assert parse_hazard(d) == cfg
    d = parse_hazard(ISO).to_dict()
    assert d["aero"] == {"kind": "table", "mach": list(DEFAULT_MACH), "step_deg": 15.0, "rate_damping": True}
    assert d["flight"]["angular_speed_deg_s"] == 0.0 and d["grid"]["inflight_band_deg"] == [-10.0, 10.0]
    assert d["criteria"]["p_hit"] == 0.01 and d["output"] == {"bootstrap": 200}


def test_the_science_objects_come_from_the_config():
    cfg = parse_hazard(_with(CYL, criteria={"set": "injury", "presented_area_m2": 0.557},
                             grid={"sectors": 8, "r_max_m": 1000.0}))
    crit = cfg.criteria_object()
    assert crit.name == "injury" and crit.energy_j == pytest.approx(14.914, rel=1e-4)
    assert crit.presented_area_m2 == 0.557
    g = cfg.grid_object()
    assert g.n_sectors == 8 and g.edges_m[-1] >= 1000.0 and g.n_rings == cfg.grid.n_rings
    custom = parse_hazard(_with(ISO, criteria={"set": "custom", "energy_j": 20.0, "density_m2": 0.01}))
    assert custom.criteria_object().energy_j == 20.0 and custom.criteria_object().density_m2 == 0.01


def test_spin_range_shapes_and_paths(tmp_path):
    (tmp_path / "zones.csv").write_text(ZONES_OK)
    stl = ROOT / "fragmodel" / "data" / "example_fragment.stl"
    tree = {"source": {"kind": "zones", "csv": "zones.csv", "net_explosive_weight_kg": 2.0},
            "flight": {"angular_speed_deg_s": [100, 2000]},
            "shapes": [{"kind": "mesh", "mesh": str(stl), "length_unit": "mm", "fraction": 3},
                       {"kind": "rod", "fraction": 1, "name": "stick"}]}
    cfg = parse_hazard(tree, tmp_path)
    assert cfg.source.params["csv"] == (tmp_path / "zones.csv").resolve()
    assert len(cfg.source.zones) == 2 and cfg.source_object().n_fragments == pytest.approx(1300)
    assert cfg.flight.angular_speed_deg_s == (100.0, 2000.0)
    assert cfg.to_dict()["flight"]["angular_speed_deg_s"] == [100.0, 2000.0]
    assert [(s.name, s.fraction, s.seed) for s in cfg.shapes] == [("example_fragment", 0.75, None),
                                                                   ("stick", 0.25, 0)]
    assert parse_hazard(cfg.to_dict()) == cfg  # absolute paths: any base directory


def test_overrides_and_validation_warnings():
    cfg = parse_hazard(CYL)
    small = cfg.with_overrides(n=200, seed=7)
    assert (small.ensemble.n, small.ensemble.seed) == (200, 7) and small.source == cfg.source
    assert cfg.with_overrides() == cfg
    with pytest.raises(ValueError, match="--n: must be at least 1"):
        cfg.with_overrides(n=0)
    vac = parse_hazard(_with(CYL, aero={"kind": "none"}, flight={"gravity": False, "ground": False}))
    assert len(vac.warnings) == 3 and "vacuum" in vac.warnings[0]
    iso = parse_hazard(_with(ISO, aero={"kind": "none"}, flight={"gravity": False, "ground": False}))
    assert iso.warnings == ()
    assert isinstance(iso, HazardConfig)


# ----------------------------------------------------------------------------- what is refused

BAD = [
    # (tree change, expected start of the message, a fragment of it)
    ({"shape": [{"kind": "example"}]}, "shape: unknown key", "did you mean 'shapes'"),
    ({"source": {"wall_thicknes_m": 0.01}}, "source.wall_thicknes_m: unknown key",
     "did you mean 'wall_thickness_m'"),
    ({"grid": {"sector": 6}}, "grid.sector: unknown key", "did you mean 'sectors'"),
    ({"source": {"wall_thickness_m": 0.06}}, "source.wall_thickness_m:", "not thinner than the charge"),
    ({"source": {"wall_thickness_m": -0.01}}, "source.wall_thickness_m:", "positive"),
    ({"source": {"explosive": "TNTT"}}, "source.explosive:", "did you mean 'TNT'"),
    ({"source": {"explosive": None}}, "source.gurney_m_s:", "required"),
    ({"source": {"axis": [0, 0, 0]}}, "source.axis:", "zero vector"),
    ({"source": {"axis": [0, 1]}}, "source.axis:", "3 numbers"),
    ({"source": {"kind": "sphere"}}, "source.kind:", "must be one of"),
    ({"source": {"taylor_deflection": "yes"}}, "source.taylor_deflection:", "true or false"),
    ({"ensemble": {"n": 0}}, "ensemble.n:", "at least 1"),
    ({"ensemble": {"n": 10.5}}, "ensemble.n:", "whole number"),
    ({"ensemble": {"seed": -1}}, "ensemble.seed:", "non-negative"),
    ({"grid": {"growth": 0.0}}, "grid.growth:", "positive"),
    ({"grid": {"growth": 1e-5}}, "grid.growth:", "rings"),
    ({"grid": {"r_min_m": 100.0, "r_max_m": 50.0}}, "grid.r_max_m:", "above r_min_m"),
    ({"grid": {"sectors": 0}}, "grid.sectors:", "at least 1"),
    ({"grid": {"inflight_band_deg": [10, -10]}}, "grid.inflight_band_deg:", "lo < hi"),
    ({"grid": {"inflight_band_deg": [-100, 10]}}, "grid.inflight_band_deg[0]:", "[-90, 90]"),
    ({"criteria": {"energy_j": 0.0}}, "criteria.energy_j:", "positive"),
    ({"criteria": {"density_m2": -1.0}}, "criteria.density_m2:", "positive"),
    ({"criteria": {"set": "custom"}}, "criteria.energy_j:", "custom"),
    ({"criteria": {"set": "hazardus"}}, "criteria.set:", "did you mean 'hazardous'"),
    ({"criteria": {"p_hit": 1.5}}, "criteria.p_hit:", "< 1"),
    ({"flight": {"dt_s": 0.0}}, "flight.dt_s:", "positive"),
    ({"flight": {"lengths_per_step": -4.0}}, "flight.lengths_per_step:", "positive"),
    ({"flight": {"rad_per_step": 0}}, "flight.rad_per_step:", "positive"),
    ({"flight": {"dt_max_s": 0}}, "flight.dt_max_s:", "positive"),
    ({"flight": {"time_s": -1}}, "flight.time_s:", "positive"),
    ({"flight": {"step": "adaptive"}}, "flight.step:", "must be one of"),
    ({"flight": {"gravity": "yes"}}, "flight.gravity:", "true or false"),
    ({"flight": {"angular_speed_deg_s": [500, 100]}}, "flight.angular_speed_deg_s:", "lo <= hi"),
    ({"flight": {"angular_speed_deg_s": -5}}, "flight.angular_speed_deg_s:", "non-negative"),
    ({"aero": {"kind": "none", "mach": [2.0]}}, "aero.mach:", "does not apply to kind 'none'"),
    ({"aero": {"mach": [2.0, 1.0]}}, "aero.mach:", "increasing"),
    ({"aero": {"mach": [-1.0]}}, "aero.mach[0]:", "positive"),
    ({"aero": {"step_deg": 0}}, "aero.step_deg:", "positive"),
    ({"aero": {"kind": "constant_drag"}}, "aero.cd:", "missing"),
    ({"aero": {"kind": "constant_drag", "cd": -0.5}}, "aero.cd:", "positive"),
    ({"output": {"bootstrap": -1}}, "output.bootstrap:", "non-negative"),
    ({"output": {"bootstrap": 5}}, "output.bootstrap:", "at least 10"),
    ({"shapes": [{"kind": "example"}, {"kind": "chunk"}]}, "shapes[1].kind:", "did you mean 'chunky'"),
    ({"shapes": [{"kind": "example", "fraction": -0.5}]}, "shapes[0].fraction:", "positive"),
    ({"shapes": [{"kind": "example", "seed": 3}]}, "shapes[0].seed:", "synthetic"),
    ({"shapes": [{"kind": "rod", "seed": -3}]}, "shapes[0].seed:", "non-negative"),
    ({"shapes": [{"fraction": 1}]}, "shapes[0].kind:", "missing"),
    ({"shapes": [{"kind": "mesh", "mesh": "nowhere.stl", "length_unit": "mm"}]}, "shapes[0].mesh:",
     "no such mesh file"),
    ({"shapes": [{"kind": "example", "table": "t.npz"}], "aero": {"kind": "none"}}, "shapes[0].table:",
     "aero.kind = 'table'"),
    ({"shapes": {"kind": "example"}}, "shapes:", "array of tables"),
    ({"shapes": [{"kind": "rod", "name": "a"}, {"kind": "plate", "name": "a"}]}, "shapes[1].name:",
     "already"),
]


@pytest.mark.parametrize("change, head, fragment", BAD, ids=[b[1] + " " + b[2] for b in BAD])
def test_bad_configurations_are_refused_in_one_line(change, head, fragment):
    msg = _refused(_with(CYL, **change))
    assert msg.startswith(head), msg
    assert fragment in msg, msg


def test_isotropic_and_missing_sections_are_refused():
    assert _refused(_with(ISO, source={"n_fragments": -5})).startswith("source.n_fragments: must be positive")
    assert _refused(_with(ISO, source={"mass_kg": 0})).startswith("source.mass_kg:")
    assert _refused({"source": {"kind": "isotropic", "mass_kg": 0.01, "speed_m_s": 1.0}}).startswith(
        "source.n_fragments: missing")
    assert _refused(_with(ISO, source={"explosive": "TNT"})).startswith("source.explosive: unknown key")
    assert _refused({"grid": {}}).startswith("source: missing")
    assert _refused({"source": {"n_fragments": 3}}).startswith("source.kind: missing")
    assert _refused({"source": {"kind": "cylinder", "inner_diameter_m": 0.1}}).startswith(
        "source.wall_thickness_m: missing")


def test_zones_csv_is_read_and_checked_at_parse_time(tmp_path):
    z = {"source": {"kind": "zones", "csv": "zones.csv"}}
    (tmp_path / "zones.csv").write_text("theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n"
                                        "30,45,100,1500,0.002\n40,60,100,1500,0.002\n")
    msg = _refused(z, tmp_path)
    assert msg.startswith("source.csv: zones.csv row 2:") and "overlaps" in msg, msg
    (tmp_path / "zones.csv").write_text("theta1_deg,theta2_deg,count,speed_m_s,mott_mu_kg\n"
                                        "30,45,-100,1500,0.002\n")
    msg = _refused(z, tmp_path)
    assert msg.startswith("source.csv: zones.csv row 1:") and "count" in msg, msg
    msg = _refused({"source": {"kind": "zones", "csv": "other.csv"}}, tmp_path)
    assert msg.startswith("source.csv: no such zones CSV file"), msg
    assert _refused({"source": {"kind": "zones"}}).startswith("source.csv: missing")


def test_load_hazard_names_the_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[source]\nkind = "isotropic"\nn_fragments = 100\nmass_kg = 0.01\nspeed_m_s = 900\n'
                 "[ensemble]\nn = 0\n")
    with pytest.raises(ValueError) as info:
        load_hazard(p)
    assert str(info.value) == f"{p}: ensemble.n: must be at least 1, got 0"
    p.write_text("[source\nkind = 1\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_hazard(p)
    with pytest.raises(FileNotFoundError):
        load_hazard(tmp_path / "missing.toml")
    with pytest.raises(IsADirectoryError):
        load_hazard(tmp_path)
