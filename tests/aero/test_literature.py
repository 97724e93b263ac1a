"""Literature comparisons of the Newtonian surrogate, asserted (issue 9, item 20).

The numbers and their documented errors are those of docs/validation.md ("Aerodynamic
coefficients"), printed by ``bench/validate_aero.py``; these tests fail when a change moves the
surrogate away from them, so the docs' table and the code cannot drift apart silently. Each bar
says what it allows. Nothing is fitted to these cases.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fragmodel.aero.newtonian import base_pressure_coefficient, compute_coefficients, cp_max_rayleigh
from fragmodel.frames import flight_direction


def drag(c, d) -> np.ndarray:
    d = np.atleast_2d(np.asarray(d, float))
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return -np.sum(np.atleast_2d(c)[:, :3] * d, axis=1)


def test_long_cylinder_broadside_at_mach_1_7_against_bashkin():
    """L = 40 D, 256 sections, broadside: C_d per unit span on D. Literature 1.3962 (Bashkin et
    al. 2002, the report's ref. [10]; the report's CFD 1.402); documented surrogate 1.408, +0.9 %.
    Bars: the documented value to its 4 printed digits (5e-4), and within 1.5 % of the literature
    (the documented +0.9 % plus 0.6 %: dropping the base pressure, 0.346 of the 1.408, is -25 %)."""
    diameter, length = 0.006, 0.24
    cyl = trimesh.creation.cylinder(radius=diameter / 2, height=length, sections=256)
    d = np.array([[1.0, 0.0, 0.0]])
    cd = float(drag(compute_coefficients(cyl, d, 1.7, diameter * length, diameter), d)[0])
    smooth = 2 / 3 * cp_max_rayleigh(1.7) - base_pressure_coefficient(1.7)
    assert cd == pytest.approx(smooth, rel=2e-4), "256-gon vs the smooth-cylinder Newtonian value"
    assert cd == pytest.approx(1.408, abs=5e-4), f"docs/validation.md: 1.408, got {cd:.4f}"
    err = cd / 1.3962 - 1
    assert 0.0 < err < 0.015, f"documented +0.9 % vs Bashkin et al. 1.3962, got {100 * err:+.2f} %"


def test_cube_at_mach_3_against_cooper():
    """3 cm cube, Mach 3. Edge-on (alpha 45, beta 0) on its projected area sqrt(2) s^2: literature
    1.15 (Cooper 1996, the report's ref. [9]); documented surrogate 0.989, -14.0 % (the impact
    model's known low edge-on drag, see docs/validation.md). Face-on 1.867 and corner-on 0.696 on
    their projected areas; symmetric about alpha = 45 (the report's own accuracy check). Bars: the
    documented values to their 3 printed digits; the edge-on error within [-15 %, -13 %]."""
    s = 0.03
    cube = trimesh.creation.box((s, s, s))
    edge_d = flight_direction(np.deg2rad(45.0), 0.0)[None]
    edge = float(drag(compute_coefficients(cube, edge_d, 3.0, np.sqrt(2) * s * s, s), edge_d)[0])
    face = float(drag(compute_coefficients(cube, [[1, 0, 0]], 3.0, s * s, s), [[1, 0, 0]])[0])
    corner = float(drag(compute_coefficients(cube, [[1, 1, 1]], 3.0, np.sqrt(3) * s * s, s), [[1, 1, 1]])[0])
    assert edge == pytest.approx(0.989, abs=5e-4), f"docs: edge-on 0.989, got {edge:.4f}"
    assert face == pytest.approx(1.867, abs=5e-4), f"docs: face-on 1.867, got {face:.4f}"
    assert corner == pytest.approx(0.696, abs=5e-4), f"docs: corner-on 0.696, got {corner:.4f}"
    err = edge / 1.15 - 1
    assert -0.15 < err < -0.13, f"documented -14.0 % vs Cooper 1.15, got {100 * err:+.2f} %"
    a = np.deg2rad(np.arange(0.0, 91.0, 11.25))
    b = np.deg2rad(np.arange(0.0, 91.0, 22.5))
    aa, bb = np.meshgrid(a, b, indexing="ij")
    d = flight_direction(aa, bb).reshape(-1, 3)
    dm = flight_direction(np.pi / 2 - aa, bb).reshape(-1, 3)
    cd = drag(compute_coefficients(cube, d, 3.0, s * s, s), d)
    cd_mirror = drag(compute_coefficients(cube, dm, 3.0, s * s, s), dm)
    np.testing.assert_allclose(cd, cd_mirror, rtol=0, atol=1e-12, err_msg="C_D(alpha) = C_D(90 - alpha)")


@pytest.mark.parametrize("mach, documented", [(2.0, 1.077), (3.0, 0.988), (4.0, 0.957), (5.0, 0.943),
                                               (6.0, 0.936)])
def test_sphere_drag_against_the_supersonic_band(mach, documented):
    """Sphere (icosphere, 5120 faces), C_D on the frontal area: the band 0.92-1.03 of supersonic
    sphere drag (Hoerner 1965; Bailey & Hiatt 1972; Loth et al. 2021). Documented: inside from Mach
    3 to 6, +4.6 % above the band's top at Mach 2 (the uniform leeward base pressure overstates the
    suction; docs/validation.md). Bars: the documented values to 3 digits (the orientation spread is
    4e-5), and inside the band (Mach 3-6) or 4.6 +- 0.5 % above it (Mach 2)."""
    r = 0.005
    sph = trimesh.creation.icosphere(4, r)
    d = np.random.default_rng(0).normal(size=(20, 3))
    cd = float(drag(compute_coefficients(sph, d, mach, np.pi * r * r, 2 * r), d).mean())
    assert cd == pytest.approx(documented, abs=5e-4), f"docs: {documented} at Mach {mach}, got {cd:.4f}"
    if mach >= 3.0:
        assert 0.92 <= cd <= 1.03, f"Mach {mach}: {cd:.4f} outside the band 0.92-1.03"
    else:
        assert cd / 1.03 - 1 == pytest.approx(0.046, abs=0.005), f"Mach 2: {100 * (cd / 1.03 - 1):+.1f} %"
