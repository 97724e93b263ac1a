"""The fly configuration file and the ``fragmodel fly`` command."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fragmodel.cli import main
from fragmodel.flight import ConstantDrag, NoAero
from fragmodel.flight import toml as fc
from fragmodel.frames import quat_to_matrix, rotation_matrix_ypr

REPO = Path(__file__).resolve().parents[2]

CONSTANT = """
[fragment]
mass_g = 45.0
inertia_g_cm2 = [[25.0, 3.74, 11.5], [3.74, 79.2, 2.61], [11.5, 2.61, 57.8]]
[aero]
method = "constant"
cd = 1.0
reference_area_m2 = 3.6e-4
[initial]
velocity_m_s = [2500.0, 0.0, 0.0]
angular_velocity_body_deg_s = [1000.0, 0.0, 0.0]
[stop]
horizontal_speed_m_s = 1000.0
[output]
drift_station_every_m = 20.0
drift_station_to_m = 100.0
"""


def _write(tmp_path, text, name="fly.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_fly_json_matches_the_closed_form(tmp_path, capsys):
    p = _write(tmp_path, CONSTANT)
    assert main(["fly", str(p), "--json", "--history", str(tmp_path / "h.csv")]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("stop_reason", "time_s", "distance_m", "final_speed_m_s", "final_angular_speed_deg_s",
                "position_m", "velocity_m_s", "angular_velocity_body_rad_s", "steps"):
        assert key in out, key
    b = 0.5 * 1.0 * (101325.0 / (287.097 * 298.0)) * 3.6e-4
    assert out["distance_m"] == pytest.approx(0.045 / b * np.log(2.5), rel=1e-7), "eq. C.8"
    inertia = 1e-7 * np.array([[25.0, 3.74, 11.5], [3.74, 79.2, 2.61], [11.5, 2.61, 57.8]])
    w0 = np.deg2rad([1000.0, 0.0, 0.0])
    w1 = np.array(out["angular_velocity_body_rad_s"])
    assert w1 @ inertia @ w1 == pytest.approx(w0 @ inertia @ w0, rel=1e-9), \
        "no moment: rotational kinetic energy kept (x is not a principal axis, so omega wanders)"
    assert [s["x_m"] for s in out["stations"]] == [20.0, 40.0, 60.0, 80.0, 100.0]
    hist = np.loadtxt(tmp_path / "h.csv", delimiter=",", skiprows=1)
    assert hist.shape[1] == 14 and hist[-1, 0] == pytest.approx(out["time_s"])
    assert (tmp_path / "h.csv").read_text().startswith("time_s,x_m,y_m,z_m,vx_m_s")


def test_fly_human_output(tmp_path, capsys):
    assert main(["fly", str(_write(tmp_path, CONSTANT))]) == 0
    text = capsys.readouterr().out
    assert "stop reason        horizontal_speed" in text and "distance (x)" in text


@pytest.mark.parametrize("edit,match", [
    (("cd = 1.0", "cdd = 1.0"), r"\[aero\] cdd: unknown key; did you mean 'cd'\?"),
    (("[stop]\nhorizontal_speed_m_s = 1000.0", "[stop]"), "no stop condition"),
    (("method = \"constant\"", "method = \"constnt\""), "did you mean 'constant'"),
    (("velocity_m_s = [2500.0, 0.0, 0.0]", "velocity_m_s = [2500.0, 0.0]"), r"\[initial\] velocity_m_s"),
    (("cd = 1.0", "cd = -1.0"), r"\[aero\] cd: must be non-negative"),
    (("[output]", "[outptu]"), "did you mean 'output'"),
    (("mass_g = 45.0", "mass_g = 45.0\nmesh = \"nothere.stl\""), r"\[fragment\]"),
    (("[output]", "[integrator]\ndt_s = -1e-5\n[output]"), r"\[integrator\] dt_s: must be positive"),
    (("[output]", "[environment]\natmosphere = \"mars\"\n[output]"), r"\[environment\] atmosphere"),
])
def test_bad_configuration_exits_2_with_one_line(tmp_path, capsys, edit, match):
    text = CONSTANT.replace(*edit)
    assert text != CONSTANT
    p = _write(tmp_path, text)
    assert main(["fly", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert str(p) in err, "the message names the file"
    import re

    assert re.search(match, err), err


def test_missing_file_and_bad_toml(tmp_path, capsys):
    assert main(["fly", str(tmp_path / "none.toml")]) == 2
    assert "not found" in capsys.readouterr().err
    assert main(["fly", str(_write(tmp_path, "[stop\n"))]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_no_traceback_from_the_installed_command(tmp_path):
    p = _write(tmp_path, CONSTANT.replace("cd = 1.0", "cd = \"big\""))
    r = subprocess.run([sys.executable, "-m", "fragmodel.cli", "fly", str(p)], capture_output=True, text=True,
                       cwd=REPO)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and "[aero] cd: must be a finite number" in r.stderr


def test_section_parsers():
    ini = fc.parse_initial_section({"velocity_m_s": [1.0, 2.0, 3.0], "euler_deg": [30.0, -20.0, 75.0],
                                    "angular_velocity_body_deg_s": [180.0, 0.0, 0.0]})
    r = rotation_matrix_ypr(*np.deg2rad([30.0, -20.0, 75.0]))
    np.testing.assert_allclose(quat_to_matrix(ini.quaternion), r.T, atol=1e-12,
                               err_msg="euler_deg gives C = R(yaw, pitch, roll)^T (eq. 2.1)")
    np.testing.assert_allclose(ini.omega_body_rad_s, [np.pi, 0, 0])
    assert isinstance(fc.parse_aero_section({"method": "none"}), NoAero)
    assert isinstance(fc.parse_aero_section({"method": "constant", "cd": 0.9, "reference_area_m2": 1e-4}),
                      ConstantDrag)
    atol = {"position_m": 1e-6, "velocity_m_s": 1e-6, "quaternion": 1e-9, "omega_rad_s": 1e-6}
    integ = fc.parse_integrator_section({"method": "adaptive", "rtol": 1e-8, "atol": atol})
    assert integ.method == "adaptive" and integ.tolerance_vectors()[1][6] == 1e-9
    env = fc.parse_environment_section({"atmosphere": "standard", "start_altitude_m": 1000.0,
                                        "gravity": True})
    assert env.atmosphere == "standard" and env.gravity
    with pytest.raises(ValueError, match=r"\[environment\].*constant"):
        fc.parse_environment_section({"atmosphere": "standard", "temperature_k": 250.0})
    out = fc.parse_output_section({"drift_station_every_m": 20.0, "drift_station_to_m": 100.0,
                                   "history_every": 5})
    assert out == {"drift_stations_m": (20.0, 40.0, 60.0, 80.0, 100.0), "history_every": 5}
    with pytest.raises(ValueError, match=r"\[fragment\]"):
        fc.parse_fragment_section({"mass_kg": 0.045})


def test_table_path_resolves_against_the_config_folder(tmp_path, capsys):
    from .conftest import linear_field, table_from_field

    sub = tmp_path / "study"
    sub.mkdir()
    table_from_field(linear_field()).save(sub / "t.npz")
    text = CONSTANT.replace('method = "constant"\ncd = 1.0\nreference_area_m2 = 3.6e-4',
                            'method = "table"\ntable = "t.npz"')
    p = _write(sub, text)
    cfg = fc.load_fly_config(p)
    assert cfg.aero.coefficients.shape[-1] == 6
    assert main(["fly", str(p), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["aero"] == "CoefficientTable"


def test_shipped_constant_example_is_eq_c8(capsys):
    """examples/fly-constant.toml: one drag coefficient, so the distance to 1 km/s is eq. C.8,
    m / b ln(2.5) with b = 0.5 C_D rho A (a 50-400 m window passed a factor of 2)."""
    assert main(["fly", str(REPO / "examples" / "fly-constant.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stop_reason"] == "horizontal_speed"
    b = 0.5 * 1.0 * (101325.0 / (287.097 * 298.0)) * 6.6e-4
    assert out["distance_m"] == pytest.approx(0.045 / b * np.log(2.5), rel=1e-7), (
        "eq. C.8 (1e-7: the issue's closed-form bar; RK4 at 1e-5 s is exact to ~1e-15 here)")


def test_shipped_table_example_is_the_library_flight(capsys):
    """examples/fly-example.toml flies what the library flies for the same fragment, table,
    attitude and stops, written here without the config parser: the bundled fragment's own
    Newtonian table (Mach 2.5/4/7.5, 5 degrees), yaw/pitch/roll 30/-20/75 degrees (eq. 2.1),
    no spin, RK4 at 1e-5 s, bit for bit. And whatever the attitude, its path length lies between
    the 1DOF distances with the table's largest and smallest drag coefficient (side forces do no
    work), so downrange distance (<= path length) is under the minimum-drag bound."""
    from fragmodel.aero import build_table
    from fragmodel.aero.derived import drag_extrema
    from fragmodel.flight import Body, FlightConfig, InitialState, IntegratorConfig, StopConditions, fly
    from fragmodel.frames import matrix_to_quat
    from fragmodel.geometry import example_fragment

    assert main(["fly", str(REPO / "examples" / "fly-example.toml"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["stop_reason"] == "horizontal_speed"
    frag = example_fragment()
    table = build_table(frag, [2.5, 4.0, 7.5], 5.0)
    c_inertial_of_body = rotation_matrix_ypr(*np.deg2rad([30.0, -20.0, 75.0])).T
    initial = InitialState(np.zeros(3), np.array([2500.0, 0.0, 0.0]), matrix_to_quat(c_inertial_of_body),
                           np.zeros(3))
    config = FlightConfig(stops=StopConditions(horizontal_speed_m_s=1000.0, time_s=1.0),
                          integrator=IntegratorConfig(method="rk4", dt_s=1e-5),
                          drift_stations_m=(20.0, 40.0, 60.0, 80.0, 100.0))
    ref = fly(Body(frag.mass.mass_kg, frag.mass.inertia_kg_m2), table, initial, config)
    assert out["distance_m"] == ref.distance_m and out["time_s"] == ref.time_s, (out["distance_m"], ref)
    assert out["position_m"] == list(ref.position_m)
    rho = 101325.0 / (287.097 * 298.0)
    cd_min = min(drag_extrema(table, k)[0][0] for k in range(table.mach.size))
    s_max = frag.mass.mass_kg / (0.5 * rho * cd_min * table.reference_area_m2) * np.log(
        2500.0 / out["final_speed_m_s"])
    assert 0.0 < out["distance_m"] < s_max, (out["distance_m"], s_max)


def test_parser_refuses_garbage_with_value_errors_only():
    """Random values in every key of every section: the parser either accepts or raises
    ValueError / FileNotFoundError (what the CLI turns into one line), never anything else."""
    import tomllib

    from hypothesis import given, settings
    from hypothesis import strategies as st

    base = tomllib.loads(CONSTANT)
    values = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True),
                       st.text(max_size=5), st.lists(st.floats(-1e3, 1e3), max_size=4),
                       st.lists(st.lists(st.integers(-2, 2), max_size=3), max_size=3))
    sections = st.sampled_from(["fragment", "aero", "initial", "stop", "output", "environment", "integrator"])
    keys = st.sampled_from(["mass_g", "inertia_g_cm2", "cd", "reference_area_m2", "velocity_m_s", "method",
                            "euler_deg", "quaternion", "horizontal_speed_m_s", "time_s", "ground",
                            "drift_stations_m", "history_every", "atmosphere", "wind_m_s", "dt_s", "rtol",
                            "atol", "max_steps", "example"])

    @settings(max_examples=150, deadline=None)
    @given(edits=st.lists(st.tuples(sections, keys, values), min_size=1, max_size=3))
    def check(edits):
        doc = {k: dict(v) for k, v in base.items()}
        for sec, key, val in edits:
            if val is None:
                doc.setdefault(sec, {}).pop(key, None)
            else:
                doc.setdefault(sec, {})[key] = val
        try:
            fc.parse_fly_document(doc, source="fuzz.toml")
        except (ValueError, FileNotFoundError):
            pass

    check()


def test_fragment_from_mesh_file_and_relative_path(tmp_path):
    import shutil

    from fragmodel.geometry import example_fragment_path

    shutil.copy(example_fragment_path(), tmp_path / "frag.stl")
    frag = fc.parse_fragment_section({"mesh": "frag.stl", "length_unit": "mm", "density_kg_m3": 7800.0},
                                     base_dir=tmp_path)
    assert frag.mass.mass_kg == pytest.approx(0.045, rel=1e-3), "the bundled example is 45 g of steel"
    with pytest.raises(FileNotFoundError, match="frag2.stl"):
        fc.parse_fragment_section({"mesh": "frag2.stl", "length_unit": "mm", "density_kg_m3": 7800.0},
                                  base_dir=tmp_path)
    with pytest.raises(ValueError, match=r"\[fragment\] length_unit: missing"):
        fc.parse_fragment_section({"mesh": "frag.stl", "density_kg_m3": 7800.0}, base_dir=tmp_path)


def _table_config(sub, filename, extra=""):
    text = CONSTANT.replace('method = "constant"\ncd = 1.0\nreference_area_m2 = 3.6e-4',
                            f'method = "table"\ntable = "{filename}"{extra}')
    return _write(sub, text, name=f"fly-{filename}.toml")


def test_csv_table_from_another_solver_flies_like_the_npz(tmp_path):
    """[aero] table accepts the CSV import format (tables computed elsewhere): the same table
    written as .npz and as .csv (17 significant digits) gives the same trajectory."""
    from fragmodel.flight import fly

    from .conftest import linear_field, table_from_field

    table = table_from_field(linear_field(), step_deg=15.0, mach=(2.0, 8.0))
    table.save(tmp_path / "t.npz")
    table.to_csv(tmp_path / "t.csv")
    a = fc.load_fly_config(_table_config(tmp_path, "t.npz"))
    b = fc.load_fly_config(_table_config(tmp_path, "t.csv"))
    np.testing.assert_array_equal(b.aero.coefficients, a.aero.coefficients)
    ra, rb = (fly(fc_body(c), c.aero, c.initial, c.flight) for c in (a, b))
    assert ra.to_dict() == rb.to_dict(), "CSV and npz tables give the identical trajectory"
    with pytest.raises(ValueError, match=r"\[aero\].*reference_area_m2.*csv"):
        fc.load_fly_config(_table_config(tmp_path, "t.npz", "\nreference_area_m2 = 1e-3"))
    c = fc.load_fly_config(_table_config(tmp_path, "t.csv", "\nreference_area_m2 = 7.2e-4"))
    assert c.aero.reference_area_m2 == 7.2e-4, "a CSV's reference area can be overridden"


def fc_body(cfg):
    from fragmodel.flight import Body

    return Body.from_fragment(cfg.fragment)


def test_table_moments_are_transferred_to_the_centre_of_mass(tmp_path):
    """A table whose moments are about P != centre of mass: C_M,P = C_M,cm - ((P - cm)/L_r) x C_F.
    Loading it for a fragment with its centre of mass at the origin transfers the moments back,
    exactly (to rounding), so the trajectory is that of the table about the centre of mass."""
    from fragmodel.aero.table import CoefficientTable
    from fragmodel.flight import fly

    from .conftest import linear_field, table_from_field

    t = table_from_field(linear_field(), step_deg=15.0)
    p = np.array([0.004, -0.003, 0.002])  # m: comparable to the 4.4 cm fragment, a real lever arm
    arm = p / t.reference_length_m
    coef = t.coefficients.copy()
    coef[..., 3:] -= np.cross(arm, coef[..., :3])
    shifted = CoefficientTable(t.mach, t.alpha_deg, t.beta_deg, coef, t.reference_area_m2,
                               t.reference_length_m, moment_center_m=p)
    shifted.save(tmp_path / "p.npz")
    t.save(tmp_path / "cm.npz")
    a = fc.load_fly_config(_table_config(tmp_path, "cm.npz"))
    b = fc.load_fly_config(_table_config(tmp_path, "p.npz"))
    np.testing.assert_allclose(b.aero.coefficients, t.coefficients, rtol=0, atol=1e-15,
                               err_msg="moments back about the centre of mass (rounding only)")
    assert b.aero.flags["moments_transferred_from_m"] == pytest.approx(p.tolist())
    ra, rb = (fly(fc_body(c), c.aero, c.initial, c.flight) for c in (a, b))
    assert rb.distance_m == pytest.approx(ra.distance_m, rel=1e-10)
    np.testing.assert_allclose(rb.omega_body_rad_s, ra.omega_body_rad_s, rtol=1e-8, atol=1e-6)
    # without the transfer the moment differs by arm x C_F ~ 10 % of C_F: a different flight
    rw = fly(fc_body(b), shifted, b.initial, b.flight)
    assert abs(rw.distance_m - ra.distance_m) > 1e-3 * ra.distance_m or \
        np.linalg.norm(rw.omega_body_rad_s - ra.omega_body_rad_s) > 1e-2 * np.linalg.norm(ra.omega_body_rad_s)
    # damping derivatives move the same way: rows 3..5 gain arm x rows 0..2 for each rate column
    rng = np.random.default_rng(1)
    damp = rng.normal(size=t.coefficients.shape + (3,))
    td = CoefficientTable(t.mach, t.alpha_deg, t.beta_deg, coef, t.reference_area_m2, t.reference_length_m,
                          moment_center_m=p, damping=damp)
    moved = fc.moments_about_center_of_mass(td, np.zeros(3))
    damp = td.damping  # as stored (the table makes the pole rows consistent)
    for j in range(3):
        expected = damp[..., 3:, j] + np.cross(arm, damp[..., :3, j])
        np.testing.assert_allclose(moved.damping[..., 3:, j], expected, rtol=1e-14, atol=1e-15)
    assert fc.moments_about_center_of_mass(t, np.zeros(3)) is t, "already about the centre of mass"
