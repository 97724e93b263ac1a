"""OpenFOAM backend without the solver: settings, free stream of eq. 3.1, case files, mesh archive.

The committed mesh ``data/cube_tiny_polymesh.tar.gz`` (a 3 cm cube, 883 cells) was written by
``mesh_fragment(cube(0.03), 0.03, MeshSettings(wall_spacing_lengths=0.5,
farfield_spacing_lengths=2.5), ...)``, so these tests need neither gmsh nor OpenFOAM; the mesh
test at the end needs both (skipped without them, failing under CI=true).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from fragmodel.aero.openfoam import (
    MeshSettings,
    SolverSettings,
    free_stream,
    mesh_info,
    missing_programs,
    write_case,
)
from fragmodel.aero.openfoam.case import _patch_normals, fv_schemes, read_boundary
from fragmodel.frames import flight_direction

DATA = Path(__file__).parent / "data"
ARCHIVE = (DATA / "cube_tiny_polymesh.tar.gz").read_bytes()
L = 0.03
A = L * L


def _files(case: Path) -> dict[str, bytes]:
    return {str(p.relative_to(case)): p.read_bytes() for p in sorted(case.rglob("*")) if p.is_file()}


def _mixed_fraction(text: str) -> np.ndarray:
    m = re.search(r"farfield\s*\{[^}]*valueFraction\s+nonuniform List<scalar> (\d+)\s*\(([^)]*)\)", text)
    assert m, "no mixed far-field valueFraction in the field file"
    vals = np.array(m.group(2).split(), dtype=float)
    assert vals.size == int(m.group(1))
    return vals


def _uniform_vector(text: str, key: str) -> np.ndarray:
    m = re.search(rf"{key}\s+uniform \(([^)]*)\)", text)
    return np.array(m.group(1).split(), dtype=float)


def test_free_stream_is_eq_3_1_and_table_3_1():
    s = SolverSettings()
    a_inf = math.sqrt(1.4 * 287.097 * 298.0)
    for alpha, beta in [(0, 0), (30, 0), (-120, 45), (90, -90), (179, 10)]:
        fs = free_stream(alpha, beta, 3.0, s)
        d = flight_direction(math.radians(alpha), math.radians(beta))
        # the free stream flows along -d (the report's -x_w), speed M sqrt(gamma R T)
        np.testing.assert_allclose(fs.velocity_m_s, -3.0 * a_inf * d, atol=1e-9,
                                   err_msg="free stream must be -M a d, d = eq. 3.1 direction")
        assert fs.speed_m_s == pytest.approx(3.0 * a_inf, rel=1e-14)
    fs = free_stream(0, 0, 1.7, s)
    assert fs.density_kg_m3 == pytest.approx(101325 / (287.097 * 298), rel=1e-14)
    assert fs.dynamic_pressure_pa == pytest.approx(0.5 * fs.density_kg_m3 * fs.speed_m_s**2, rel=1e-14)
    # Sutherland at 298 K: 1.458e-6 298^1.5 / (298 + 110.4) = 1.8369e-5 Pa s
    assert fs.viscosity_pa_s == pytest.approx(1.458e-6 * 298**1.5 / 408.4, rel=1e-14)


def test_write_case_is_deterministic_and_never_moves_the_mesh(tmp_path):
    s = SolverSettings(flow_model="kOmegaSST")
    c1 = write_case(ARCHIVE, 30.0, -20.0, 3.0, A, L, s, tmp_path / "one")
    c2 = write_case(ARCHIVE, 30.0, -20.0, 3.0, A, L, s, tmp_path / "two")
    f1, f2 = _files(c1), _files(c2)
    assert f1.keys() == f2.keys()
    for k in f1:
        assert f1[k] == f2[k], f"{k} differs between two write_case calls with the same inputs"
    c3 = write_case(ARCHIVE, -60.0, 10.0, 3.0, A, L, s, tmp_path / "three")
    f3 = _files(c3)
    for name in ("points", "faces", "owner", "neighbour"):
        key = f"constant/polyMesh/{name}"
        assert f3[key] == f1[key], f"{key} changed with the direction: the mesh must not be rotated"
    assert f3["0/U"] != f1["0/U"]
    for name in ("0/U", "0/p", "0/T", "0/k", "0/omega", "0/nut", "0/alphat", "system/controlDict",
                 "system/fvSchemes", "system/fvSolution", "system/setFieldsDict",
                 "constant/thermophysicalProperties", "constant/turbulenceProperties"):
        assert name in f1, f"{name} missing from the case"


@pytest.mark.parametrize("alpha,beta", [(0.0, 0.0), (45.0, 30.0), (-150.0, -60.0)])
def test_free_stream_direction_and_far_field_inflow_faces(tmp_path, alpha, beta):
    s = SolverSettings()
    case = write_case(ARCHIVE, alpha, beta, 2.5, A, L, s, tmp_path / "c")
    u_text = (case / "0" / "U").read_text()
    u = _uniform_vector(u_text, "internalField")
    d = flight_direction(math.radians(alpha), math.radians(beta))
    u_inf = 2.5 * math.sqrt(1.4 * 287.097 * 298.0)
    np.testing.assert_allclose(u, -u_inf * d, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(_uniform_vector(u_text, "refValue"), u, rtol=0, atol=0)
    frac = _mixed_fraction(u_text)
    normals = _patch_normals(case / "constant" / "polyMesh", "farfield")
    assert frac.shape == (normals.shape[0],)
    upstream = normals @ u < 0
    # fixed (free-stream) value exactly on the faces the flow enters by, zero gradient elsewhere
    np.testing.assert_array_equal(frac, upstream.astype(float))
    # on a sphere, the inflow faces are the upstream half: their mean normal points along +d
    mean_in = normals[upstream].mean(axis=0)
    assert mean_in @ d > 0.45, f"inflow faces' mean normal {mean_in} is not on the upstream side d={d}"
    assert 0.4 < frac.mean() < 0.6
    for name in ("p", "T"):
        np.testing.assert_array_equal(_mixed_fraction((case / "0" / name).read_text()), frac)
    # the wake at rest lies downstream of the centre of mass (along the flow, -d)
    sf = (case / "system" / "setFieldsDict").read_text()
    p2 = np.array(re.search(r"p2\s+\(([^)]*)\)", sf).group(1).split(), dtype=float)
    assert p2 @ (-d) > 0 and np.linalg.norm(np.cross(p2, d)) < 1e-9 * np.linalg.norm(p2)


def test_case_uses_the_table_3_1_gas_and_the_body_patches(tmp_path):
    case = write_case(ARCHIVE, 0.0, 0.0, 3.0, A, L, SolverSettings(), tmp_path / "c")
    thermo = (case / "constant" / "thermophysicalProperties").read_text()
    assert "transport       sutherland;" in thermo and "As 1.458e-06; Ts 110.4;" in thermo
    cp = float(re.search(r"Cp ([0-9.e+-]+);", thermo).group(1))
    mw = float(re.search(r"molWeight ([0-9.e+-]+);", thermo).group(1))
    assert cp == pytest.approx(1.4 * 287.097 / 0.4, rel=1e-14)
    assert 8314.47 / mw == pytest.approx(287.097, rel=1e-14)
    assert read_boundary(case / "constant" / "polyMesh")["wall"]["type"] == "wall"
    u = (case / "0" / "U").read_text()
    assert re.search(r"wall\s*\{\s*type noSlip;", u)
    inv = write_case(ARCHIVE, 0.0, 0.0, 3.0, A, L, SolverSettings(flow_model="inviscid"), tmp_path / "inv")
    assert re.search(r"wall\s*\{\s*type slip;", (inv / "0" / "U").read_text())
    assert "mu 0;" in (inv / "constant" / "thermophysicalProperties").read_text()
    ctrl = (case / "system" / "controlDict").read_text()
    assert "CofR            (0 0 0);" in ctrl and "pRef            101325.0;" in ctrl
    # the start-up is first order; the run loop switches to the settings' limiter later
    assert "reconstruct(rho) upwind;" in (case / "system" / "fvSchemes").read_text()


def test_bad_inputs_are_refused(tmp_path):
    s = SolverSettings()
    with pytest.raises(ValueError, match="mach"):
        write_case(ARCHIVE, 0, 0, 0.8, A, L, s, tmp_path / "a")
    with pytest.raises(ValueError, match="beta_deg"):
        write_case(ARCHIVE, 0, 95, 3.0, A, L, s, tmp_path / "b")
    with pytest.raises(ValueError, match="reference_area_m2"):
        write_case(ARCHIVE, 0, 0, 3.0, -1.0, L, s, tmp_path / "c")
    with pytest.raises(ValueError, match="tar.gz"):
        write_case(b"not a mesh", 0, 0, 3.0, A, L, s, tmp_path / "d")
    write_case(ARCHIVE, 0, 0, 3.0, A, L, s, tmp_path / "e")
    with pytest.raises(FileExistsError):
        write_case(ARCHIVE, 0, 0, 3.0, A, L, s, tmp_path / "e")
    with pytest.raises(ValueError, match="flow_model"):
        SolverSettings(flow_model="kEpsilon")
    with pytest.raises(ValueError, match="unknown solver setting"):
        SolverSettings.from_dict({"max_courant": 0.2, "cfl": 1})
    with pytest.raises(ValueError, match="unknown mesh preset"):
        MeshSettings.preset("ultra")


def test_safer_settings_are_more_dissipative_and_slower():
    s = SolverSettings(reconstruction="vanLeer", max_courant=0.3, startup_flow_times=3.0, wake_at_rest=False)
    t = s.safer()
    assert t.max_courant == pytest.approx(0.15)
    assert t.reconstruction == "upwind" and t.wake_at_rest and t.max_steps == 2 * s.max_steps
    assert "reconstruct(rho) upwind;" in fv_schemes(t, first_order=False)
    assert SolverSettings.from_dict(t.to_dict()) == t


def test_mesh_presets_and_archive_metadata():
    coarse, medium, fine = (MeshSettings.preset(p) for p in ("coarse", "medium", "fine"))
    radii = {coarse.farfield_radius_lengths, medium.farfield_radius_lengths, fine.farfield_radius_lengths}
    assert radii == {4.5}
    assert coarse.wall_spacing_lengths > medium.wall_spacing_lengths > fine.wall_spacing_lengths
    assert coarse.prism_layers == 0 < medium.prism_layers < fine.prism_layers
    info = mesh_info(ARCHIVE)
    assert info["cells"] == 883 and info["farfield_radius_m"] == pytest.approx(4.5 * L)


def _need_mesh_programs():
    missing = [m for m in missing_programs() if m != "rhoCentralFoam"]
    if missing:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI=true but the mesh programs are missing: {missing}")
        pytest.skip(f"gmsh/OpenFOAM not installed: missing {missing}")


def test_mesh_fragment_is_deterministic(tmp_path):
    _need_mesh_programs()
    from fragmodel.aero.openfoam import mesh_fragment
    from fragmodel.geometry.shapes import sphere

    ms = MeshSettings(wall_spacing_lengths=0.3, farfield_spacing_lengths=2.0)
    a = mesh_fragment(sphere(0.015, 2), 0.03, ms, tmp_path / "a")
    b = mesh_fragment(sphere(0.015, 2), 0.03, ms, tmp_path / "b")
    assert a == b, "the same body and settings must give the same mesh archive bytes"
    info = mesh_info(a)
    assert info["cells"] > 100 and info["settings"] == ms.to_dict()
    with pytest.raises(ValueError, match="half the far-field radius"):
        mesh_fragment(sphere(0.015, 2), 0.005, ms, tmp_path / "c")
    lay = mesh_info(mesh_fragment(sphere(0.015, 2), 0.03,
                                  MeshSettings(wall_spacing_lengths=0.3, farfield_spacing_lengths=2.0,
                                               prism_layers=3), tmp_path / "d"))
    # three prisms on every wall triangle, tetrahedra outside them
    assert lay["cells"] > 3 * lay["body_surface_faces"]
    assert lay["first_layer_m"] == pytest.approx(0.03 / 300)


def test_failure_classification_from_real_log_lines():
    from fragmodel.aero.openfoam.run import _classify

    banner = "trapFpe: Floating point exception trapping enabled (FOAM_SIGFPE).\nTime = 1e-05\n"
    assert _classify(banner)[0] == "solver_error"  # the banner is not a failure
    # the stack trace of the diverged coarse-cube run (vanLeer, Gauss linear gradients)
    trace = banner + ("#0  Foam::error::printStack(Foam::Ostream&) at ??:?\n"
                      "#1  Foam::sigFpe::sigHandler(int) at ??:?\n")
    assert _classify(trace)[0] == "diverged"
    neg = banner + "--> FOAM FATAL ERROR: \nNegative initial temperature T0: -12.3\n"
    assert _classify(neg)[0] == "negative_temperature"


def test_provider_plans_a_table_without_running_anything():
    from fragmodel.aero import build
    from fragmodel.aero.openfoam.provider import OpenFOAMOptions, register
    from fragmodel.geometry.shapes import cube

    register()
    try:
        plan, _ = build.plan_table(cube(L), [3.0], 22.5, method="openfoam",
                                   options={"mesh": "coarse", "solver": {"max_courant": 0.2}})
        # a cube: three grid-aligned mirror planes cut the 16 x 9 grid to its first octant,
        # alpha 0..90 (5 values) x beta 0..67.5 (4 values) + the pole = 21 runs instead of 114
        assert plan.planes == ["yz", "xz", "xy"] and plan.reduction().n_compute == 21
        assert plan.options["solver"]["max_courant"] == 0.2 and plan.options["mesh"] == "coarse"
        with pytest.raises(ValueError, match="unknown openfoam option"):
            build.plan_table(cube(L), [3.0], 22.5, method="openfoam", options={"cells": 10})
        with pytest.raises(ValueError, match="unknown mesh preset"):
            OpenFOAMOptions.from_dict({"mesh": "huge"})
    finally:
        build._PROVIDERS.pop("openfoam", None)
