"""The force parser on real solver output and the settling arithmetic.

``data/openfoam_cube_m3/{force,moment}.dat``: the first 100 steps of the ``forces`` function
object of rhoCentralFoam (OpenFOAM v1912, Debian) on a 3 cm cube at Mach 3 face-on (alpha =
beta = 0, flow along -x), coarse gmsh mesh (13,749 cells), as written by the case of
:func:`fragmodel.aero.openfoam.write_case`; files cut after 100 rows, otherwise untouched.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from fragmodel.aero.openfoam import parse_force_coeffs, parse_force_file, read_force_history
from fragmodel.aero.openfoam.forces import coefficients_from_loads, history_to_csv, windowed_means

DATA = Path(__file__).parent / "data" / "openfoam_cube_m3"
FORCE = (DATA / "force.dat").read_bytes()
MOMENT = (DATA / "moment.dat").read_bytes()
L = 0.03
RHO = 101325 / (287.097 * 298)
U = 3 * math.sqrt(1.4 * 287.097 * 298)
Q = 0.5 * RHO * U * U


def test_parses_every_row_of_real_output():
    t, f = parse_force_file(FORCE)
    assert t.shape == (100,) and f.shape == (100, 3)
    # the first data row, read by eye from the file
    assert t[0] == 1.182185607e-07
    np.testing.assert_array_equal(f[0], [-6.77407356e+00, -4.99613486e-01, -3.60783107e-01])
    assert np.all(np.diff(t) > 0)
    tm, m = parse_force_file(MOMENT)
    np.testing.assert_array_equal(tm, t)
    np.testing.assert_array_equal(m[0], [3.10824005e-03, -6.97750328e-04, -2.40449218e-04])


def test_total_is_pressure_plus_viscous_in_the_real_file():
    rows = [ln for ln in FORCE.decode().splitlines() if not ln.startswith("#")]
    vecs = [np.array(part.split(")")[0].split(), float) for part in rows[50].split("(")[1:]]
    total, pressure, viscous = vecs
    np.testing.assert_allclose(total, pressure + viscous, rtol=1e-8, atol=1e-12)
    t, f = parse_force_file(FORCE)
    np.testing.assert_array_equal(f[50], total)


def test_coefficients_are_normalised_like_the_surrogate():
    t, c = parse_force_coeffs(FORCE, MOMENT, Q, L * L, L)
    _, f = parse_force_file(FORCE)
    _, m = parse_force_file(MOMENT)
    np.testing.assert_allclose(c[:, :3], f / (Q * L * L), rtol=1e-15)
    np.testing.assert_allclose(c[:, 3:], m / (Q * L * L * L), rtol=1e-15)
    # the flow is along -x: the force on the body is along the flow (drag opposes the flight
    # direction +x), growing as the bow shock forms in these first steps
    assert np.all(c[5:, 0] < 0) and c[-1, 0] < c[10, 0]


def test_truncated_last_row_is_ignored_and_garbage_is_refused():
    cut = FORCE[: FORCE.rindex(b"\n", 0, len(FORCE) - 1) + 30]
    t, f = parse_force_file(cut)
    assert t.size == 99
    bad = FORCE.replace(b"(-1.36273013e+01", b"(oops", 1)
    with pytest.raises(ValueError, match="row 2"):
        parse_force_file(bad)


def test_history_of_a_restarted_run_is_continuous(tmp_path):
    root = tmp_path / "postProcessing" / "forces"
    (root / "0").mkdir(parents=True)
    shutil.copy(DATA / "force.dat", root / "0")
    shutil.copy(DATA / "moment.dat", root / "0")
    t0, _ = parse_force_file(FORCE)
    restart = t0[59]
    (root / repr(float(restart))).mkdir()
    lines = [ln for ln in FORCE.decode().splitlines() if not ln.startswith("#")][60:]
    mlines = [ln for ln in MOMENT.decode().splitlines() if not ln.startswith("#")][60:]
    (root / repr(float(restart)) / "force.dat").write_text("# restarted\n" + "\n".join(lines) + "\n")
    (root / repr(float(restart)) / "moment.dat").write_text("# restarted\n" + "\n".join(mlines) + "\n")
    t, f, m = read_force_history(tmp_path)
    np.testing.assert_array_equal(t, t0)
    assert f.shape == (100, 3) and m.shape == (100, 3)


def test_windowed_means_are_exact_for_piecewise_constant_data():
    t = np.linspace(0.0, 4.0, 401)
    c = np.zeros((t.size, 6))
    c[:, 0] = np.where(t <= 3.0, 1.0, 2.0)  # the value at row k holds over (t[k-1], t[k]]
    m1, m2 = windowed_means(t, c, 1.0)
    assert m1[0] == pytest.approx(1.0, abs=1e-12) and m2[0] == pytest.approx(2.0, abs=1e-12)
    c[:, 1] = t  # a ramp: the mean over (3, 4] of the right-end values is 3.5 + dt/2
    m1, m2 = windowed_means(t, c, 1.0)
    assert m2[1] == pytest.approx(3.5 + 0.005, abs=1e-12)
    nan1, nan2 = windowed_means(t[:50], c[:50], 1.0)
    assert np.all(np.isnan(nan1)) and np.all(np.isnan(nan2))


def test_history_csv_round_trip():
    t, c = parse_force_coeffs(FORCE, MOMENT, Q, L * L, L)
    text = history_to_csv(t, c).decode().splitlines()
    assert text[0] == "time_s,Cx,Cy,Cz,Cl,Cm,Cn" and len(text) == 101
    back = np.array([ln.split(",") for ln in text[1:]], float)
    np.testing.assert_allclose(back[:, 1:], c, rtol=1e-7, atol=1e-12)
    with pytest.raises(ValueError, match="positive"):
        coefficients_from_loads(np.zeros((1, 3)), np.zeros((1, 3)), 0.0, 1.0, 1.0)
