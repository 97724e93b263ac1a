"""One tiny real 3D run of rhoCentralFoam (coarse cube, Mach 3, face-on), and a budget failure.

Skipped with the reason when OpenFOAM or gmsh is missing, except under CI=true where it fails
(CI installs OpenFOAM). About 15-25 s on one core of the 2-core test machine.
Long validation runs are opt-in: FRAGCAT_SLOW_CFD=1 (or bench/validate_cfd.py).
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from fragmodel.aero.newtonian import compute_coefficients
from fragmodel.aero.openfoam import (
    CFDFailure,
    MeshSettings,
    SolverSettings,
    mesh_fragment,
    missing_programs,
    run_orientation,
)
from fragmodel.frames import flight_direction
from fragmodel.geometry.shapes import cube

L = 0.03
TINY_MESH = MeshSettings(wall_spacing_lengths=0.25, farfield_spacing_lengths=1.2, surface="subdivide")
TINY_RUN = SolverSettings(startup_flow_times=2.0, settle_window_flow_times=2.0, min_flow_times=6.0,
                          settle_rel_tol=0.01, max_steps=4000, max_wall_s=100.0, poll_s=0.5)


@pytest.fixture(scope="module")
def cube_mesh(tmp_path_factory):
    missing = missing_programs()
    if missing:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but the OpenFOAM backend is not usable: missing {missing}")
        pytest.skip(f"OpenFOAM backend not installed: missing {missing}")
    return mesh_fragment(cube(L), L, TINY_MESH, tmp_path_factory.mktemp("mesh"))


@pytest.mark.timeout(180)
def test_tiny_cube_run_face_on(cube_mesh, tmp_path):
    r = run_orientation(cube_mesh, 0.0, 0.0, 3.0, L * L, L, TINY_RUN, tmp_path)
    d = flight_direction(0.0, 0.0)
    c = r.coefficients
    cd = -float(c[:3] @ d)
    assert r.settled and r.steps > 100 and r.cells > 1000
    # drag opposes the flight direction (the force on the body points along the free stream -d)
    assert cd > 1.0, f"drag coefficient {cd} should be positive and O(1); coefficients {c}"
    # a body symmetric about the xy and xz planes has no side force face-on; the coarse
    # tetrahedral mesh is not symmetric, which left 0.2-1 % of the drag in earlier runs
    assert abs(c[1]) < 0.03 * cd and abs(c[2]) < 0.03 * cd, f"side force {c[1:3]} vs drag {cd}"
    assert np.all(np.abs(c[3:]) < 0.05 * cd), f"moments {c[3:]} should vanish face-on"
    # Newtonian face-on: Cp_max(M3) + |Cp_b| = 1.75 + 0.11 = 1.86; CFD on this mesh gave 1.70-1.74.
    # Within 20 %: the mesh is far too coarse to ask more, but a sign or normalisation error
    # (a factor of 2, a missing square) would fall outside
    newt = compute_coefficients(cube(L), d[None], 3.0, L * L, L)[0]
    assert cd == pytest.approx(-newt[0], rel=0.2)
    lines = r.history_csv.decode().splitlines()
    assert lines[0] == "time_s,Cx,Cy,Cz,Cl,Cm,Cn" and len(lines) == r.steps + 1
    assert b"Re-reading object fvSchemes" in r.log, "the second-order switch was not picked up"
    assert r.flow_throughs >= TINY_RUN.min_flow_times and r.relative_change <= TINY_RUN.settle_rel_tol
    print(f"tiny run: {r.cells} cells, {r.steps} steps, {r.wall_s:.1f} s, Cd {cd:.4f}, C {np.round(c, 4)}")


@pytest.mark.timeout(60)
def test_budget_spent_unsettled_raises_with_the_log(cube_mesh, tmp_path):
    s = SolverSettings(max_steps=10, poll_s=0.5)
    with pytest.raises(CFDFailure) as info:
        run_orientation(cube_mesh, 0.0, 0.0, 3.0, L * L, L, s, tmp_path)
    exc = info.value
    assert exc.reason == "unsettled" and "10 steps" in exc.message
    assert exc.log_tail and exc.steps >= 10 and exc.history_csv.startswith(b"time_s,")


@pytest.mark.skipif(os.environ.get("FRAGCAT_SLOW_CFD") != "1", reason="opt-in: FRAGCAT_SLOW_CFD=1 (minutes)")
@pytest.mark.timeout(900)
def test_mirrored_free_stream_gives_mirrored_coefficients(cube_mesh, tmp_path):
    """Report section 3.2.3: the xy plane maps alpha -> -alpha; F_z, C_l and C_n flip.

    The tetrahedral mesh itself is not mirror-symmetric, so the agreement is to the mesh's
    asymmetry (a few per cent of the drag), not to rounding.
    """
    from fragmodel.aero.symmetry import reflection_matrix

    a = run_orientation(cube_mesh, 30.0, 10.0, 3.0, L * L, L, TINY_RUN, tmp_path / "a").coefficients
    b = run_orientation(cube_mesh, -30.0, 10.0, 3.0, L * L, L, TINY_RUN, tmp_path / "b").coefficients
    s = reflection_matrix([0, 0, 1])
    mirrored = np.concatenate([s @ a[:3], -s @ a[3:]])
    scale = np.linalg.norm(a[:3])
    assert np.max(np.abs(b - mirrored)) < 0.05 * scale, f"{b} vs mirrored {mirrored}"
    assert math.isfinite(scale)
