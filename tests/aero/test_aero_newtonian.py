"""The Newtonian panel surrogate against exact results."""

import numpy as np
import pytest
import trimesh

from fragmodel.aero.derived import sphere_weights
from fragmodel.aero.newtonian import (
    NewtonianOptions,
    PanelMesh,
    base_pressure_coefficient,
    compute_coefficients,
    compute_damping,
    cp_max_rayleigh,
    lit_fractions,
    skin_friction_coefficient,
)
from fragmodel.aero.table import direction_grid
from fragmodel.frames import flight_direction

from .helpers import centred, l_shape

MACH = 3.0


def grid_directions(step):
    a, b = direction_grid(step)
    aa, bb = np.meshgrid(np.deg2rad(a), np.deg2rad(b), indexing="ij")
    return flight_direction(aa, bb).reshape(-1, 3), a.size, b


def sphere_mean_drag(mesh, step, mach=MACH, options=None):
    d, na, b = grid_directions(step)
    c = compute_coefficients(mesh, d, mach, mesh.area / 4, 1.0, options)
    cd = -np.sum(c[:, :3] * d, axis=1).reshape(na, b.size)
    return float(np.sum(cd * sphere_weights(b, na)) / (4 * np.pi))


def test_rayleigh_pitot_known_values():
    # hypersonic limit of modified Newtonian for gamma = 1.4 is 1.839 (Anderson); normal-shock
    # tables give p02/p1 = 12.061 at Mach 3 -> Cp_max = (12.061 - 1) / 6.3 = 1.7557
    assert cp_max_rayleigh(1e6) == pytest.approx(1.8394, abs=1e-4), "M -> infinity limit 1.839"
    assert cp_max_rayleigh(3.0) == pytest.approx((12.061 - 1) / 6.3, rel=2e-4), "normal-shock table, 4 digits"
    # at Mach 1 the pitot pressure is the isentropic stagnation pressure: ((1.2)^3.5 - 1) / 0.7
    assert cp_max_rayleigh(1.0) == pytest.approx((1.2 ** 3.5 - 1) / 0.7, rel=1e-12)
    assert base_pressure_coefficient(2.0) == pytest.approx(-0.25)
    with pytest.raises(ValueError, match="Mach >= 1"):
        cp_max_rayleigh(0.5)


@pytest.mark.parametrize("name", ["sphere", "cube", "box", "random_hull"])
def test_orientation_averaged_drag_identity(name):
    """Closed convex body, A_r = S/4: mean C_D = Cp_max/2 + |Cp_b| exactly (Cauchy).

    Per panel, the sphere mean of Cp (n.d)(n.d) is Cp_max/8 - Cp_b/4 for every normal, so the
    identity holds for the mesh as well as for the smooth body. The tolerance is the quadrature
    error of the 2.5-degree grid for integrands with a kink along a great circle (|n.d| and
    max(0, n.d)^3): measured up to 7e-5 relative for these meshes (falling as h^2: 2.7e-4 at 5
    degrees, 1.3e-3 at 11.25), asserted at 2e-4.
    """
    rng = np.random.default_rng(7)
    mesh = {
        "sphere": trimesh.creation.icosphere(3, 0.01),
        "cube": trimesh.creation.box((0.03, 0.03, 0.03)),
        "box": trimesh.creation.box((0.05, 0.02, 0.01)),
        "random_hull": trimesh.convex.convex_hull(rng.normal(size=(40, 3)) * [0.03, 0.02, 0.01]),
    }[name]
    mesh = centred(mesh)
    exact = cp_max_rayleigh(MACH) / 2 - base_pressure_coefficient(MACH)
    got = sphere_mean_drag(mesh, 2.5)
    assert got == pytest.approx(exact, rel=2e-4), f"{name}: mean C_D {got} vs Cp_max/2 + |Cp_b| = {exact}"


def test_cube_face_edge_corner_exact():
    """Cube, A_r = s^2: face-on C_D = Cp_max + |Cp_b|; edge-on (Cp_max/sqrt2 + sqrt2 |Cp_b|);
    corner-on (Cp_max/sqrt3 + sqrt3 |Cp_b|): projected areas 1, sqrt2, sqrt3 times s^2."""
    s = 0.03
    cube = trimesh.creation.box((s, s, s))
    cpm, cpb = cp_max_rayleigh(MACH), -base_pressure_coefficient(MACH)
    d = np.array([[1, 0, 0], [1, 0, 1], [1, 1, 1]], float)
    c = compute_coefficients(cube, d, MACH, s * s, s)
    cd = -np.sum(c[:, :3] * d / np.linalg.norm(d, axis=1)[:, None], axis=1)
    expected = [cpm + cpb, cpm / np.sqrt(2) + np.sqrt(2) * cpb, cpm / np.sqrt(3) + np.sqrt(3) * cpb]
    np.testing.assert_allclose(cd, expected, rtol=1e-12, err_msg="exact panel sums on a cube")
    # side forces vanish in symmetric orientations; moments vanish about the centre
    np.testing.assert_allclose(c[:, 3:], 0.0, atol=1e-15)


def test_drag_opposes_motion_everywhere_on_a_nonconvex_fragment():
    from fragmodel.geometry import example_fragment

    frag = example_fragment()
    body = frag.body_mesh()
    d, _, _ = grid_directions(11.25)
    c = compute_coefficients(body, d, MACH, body.area / 4, frag.mass.characteristic_length_m)
    cd = -np.sum(c[:, :3] * d, axis=1)
    assert np.all(cd > 0), f"drag must oppose the motion at every (alpha, beta); min C_D = {cd.min()}"


def test_restoring_moment_when_centre_of_pressure_is_behind_centre_of_mass():
    """A rod with its centre of mass 20 % of its length ahead of its centroid: at any flight
    direction within 60 degrees of the nose the moment turns the nose towards the flight
    direction, M . (x_b x d) > 0 (for alpha > 0 this is C_m < 0; for beta > 0, C_n > 0)."""
    rod = trimesh.creation.box((0.10, 0.01, 0.01))
    rod.apply_translation([-0.02, 0, 0])  # body origin (centre of mass) at +0.02 from centroid
    d, _, _ = grid_directions(5.0)
    near = d[(d[:, 0] > np.cos(np.deg2rad(60))) & (d[:, 0] < 0.9999)]
    c = compute_coefficients(rod, near, MACH, rod.area / 4, 0.1)
    turn = np.cross(np.array([1.0, 0, 0]), near)
    assert np.all(np.sum(c[:, 3:] * turn, axis=1) > 0), "the moment must restore the nose"
    c1 = compute_coefficients(rod, flight_direction(np.deg2rad([10.0, 0.0]), np.deg2rad([0.0, 10.0])),
                              MACH, rod.area / 4, 0.1)
    assert c1[0, 4] < 0 and c1[1, 5] > 0, "C_m < 0 at alpha = +10 deg, C_n > 0 at beta = +10 deg"


def test_occlusion_l_shape_shadow_area_analytic():
    """L-shaped body, flow from the upper left at 30 degrees from vertical: the vertical arm
    (height 3, rising 2 above the horizontal arm) shadows 2 tan(30 deg) of the horizontal arm's
    top (width 1 m). Tolerance: the shadow edge is resolved to one z-buffer pixel along its 1 m
    length."""
    mesh = l_shape(0.25)
    zmin = mesh.bounds[0, 2]
    body = centred(mesh)
    pm = PanelMesh.from_trimesh(body)
    assert not pm.convex
    th = np.deg2rad(30.0)
    d = np.array([[-np.sin(th), 0.0, np.cos(th)]])
    for ov in (0.5, 3.0, 8.0):  # 0.5: pixels larger than the triangles (centroid fallback)
        lit = lit_fractions(body, d, {"zbuffer_oversample": ov})[0]
        zc = pm.centroids[:, 2] - body.bounds[0, 2] + zmin
        top = (pm.normals[:, 2] > 0.999) & (np.abs(zc - 1.0) < 1e-9)
        shadow = float(np.sum(pm.areas[top] * (1 - lit[top])))
        pixel = pm.median_edge_m / ov
        assert shadow == pytest.approx(2 * np.tan(th), abs=pixel * 1.0), f"oversample {ov}"
        others = (pm.normals @ d[0] > 1e-9) & ~top
        assert np.all(lit[others] == 1.0), "no other windward face is hidden"
    # and the force follows: shadowed area carries Cp_b instead of Cp_max cos^2
    c_occ = compute_coefficients(body, d, MACH, 1.0, 1.0, {"occlusion": "always", "zbuffer_oversample": 8})
    c_none = compute_coefficients(body, d, MACH, 1.0, 1.0, {"occlusion": "never"})
    lit = lit_fractions(body, d, {"zbuffer_oversample": 8})[0]
    dcp = cp_max_rayleigh(MACH) * np.cos(th) ** 2 - base_pressure_coefficient(MACH)
    expected_dcz = float(np.sum(pm.areas[top] * (1 - lit[top]))) * dcp  # -(-Cp n_z A): less push-down
    assert c_occ[0, 2] - c_none[0, 2] == pytest.approx(expected_dcz, rel=1e-9)
    # the default (occlusion="auto") shadows a non-convex body: the L is not convex
    c_auto = compute_coefficients(body, d, MACH, 1.0, 1.0, {"zbuffer_oversample": 8})
    np.testing.assert_array_equal(c_auto, c_occ)
    assert abs(c_auto[0, 2] - c_none[0, 2]) > 0.1, "auto must not skip the z-buffer on a non-convex mesh"


def test_subpixel_fallback_shadows_nothing_on_a_convex_mesh():
    """Pixels three times the edge length: almost every triangle is tested at its centroid."""
    mesh = trimesh.creation.icosphere(4, 0.01)
    d = np.random.default_rng(0).normal(size=(50, 3))
    lit = lit_fractions(mesh, d, {"zbuffer_oversample": 0.3})
    wind = d @ PanelMesh.from_trimesh(mesh).normals.T / np.linalg.norm(d, axis=1)[:, None] > 1e-9
    assert np.all(lit[wind] == 1.0) and np.all(lit[~wind] == 0.0)


def test_occlusion_on_convex_mesh_changes_nothing():
    mesh = trimesh.creation.icosphere(3, 0.01)
    d, _, _ = grid_directions(15.0)
    a = compute_coefficients(mesh, d, MACH, 1e-4, 0.02, {"occlusion": "always"})
    b = compute_coefficients(mesh, d, MACH, 1e-4, 0.02, {"occlusion": "never"})
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-13, err_msg="a convex body shadows nothing")


def test_pitch_damping_of_a_plate_matches_strip_theory():
    """Thin plate Lx x w face-on (d = +z), pitch rate q: strip theory with Cp = Cp_max (1 - q x/U)^2
    on the windward face gives dCm/dq_hat = -2 Cp_max w Lx^3 / (12 A_r L_r^2) (negative: damping).
    The edge-midpoint quadrature is exact for this quadratic integrand on flat triangles, so the
    match is to rounding of the central difference (1e-9 relative)."""
    lx, w, t = 0.04, 0.02, 0.001
    plate = trimesh.creation.box((lx, w, t))
    plate = trimesh.Trimesh(*trimesh.remesh.subdivide(plate.vertices, plate.faces))  # any triangulation
    ar, lr = lx * w, lx
    dmp = compute_damping(plate, np.array([[0.0, 0.0, 1.0]]), MACH, ar, lr)[0]
    expected = -2 * cp_max_rayleigh(MACH) * w * lx ** 3 / 12 / (ar * lr ** 2)
    assert dmp[4, 1] < 0, "pitch damping opposes the rotation"
    assert dmp[4, 1] == pytest.approx(expected, rel=1e-9), "strip theory, exact for the panel model"
    # rod broadside (d = +z), yaw rate about its own long axis does nothing to Cm
    assert abs(dmp[4, 0]) < 1e-9 * abs(expected)


def test_roll_pitch_and_yaw_damping_of_an_inclined_plate_match_strip_theory():
    """Independent of the finite difference: a thin box Lx x w x t (x, y, z) at 30 degrees
    incidence, d = (cos 30, 0, sin 30), so two faces are windward: the top (n = +z, n.d = sin 30)
    and the leading edge face (n = +x at x = Lx/2, n.d = cos 30). With v = d + w_hat x r / L_r,
    Cp = Cp_max (n.v)^2, so dCp/dw_k = 2 Cp_max (n.d) n.(e_k x r) / L_r, and with r x (-Cp n dA):

      roll  (top only: n.(e_x x r) = y,  Cl = -y Cp dA / (A_r L_r)):
            dCl/dp = -2 Cp_max sin30 Lx w^3 / 12 / (A_r L_r^2)
      pitch (top: n.(e_y x r) = -x, Cm = x Cp ...; edge: n.(e_y x r) = z, Cm = -z Cp ...):
            dCm/dq = -2 Cp_max (sin30 w Lx^3 + cos30 w t^3) / 12 / (A_r L_r^2)
      yaw   (edge only: n.(e_z x r) = -y, Cn = y Cp ...):
            dCn/dr = -2 Cp_max cos30 t w^3 / 12 / (A_r L_r^2)

    every cross derivative and every force derivative vanishes by the plate's symmetry (odd
    integrands), and leeward faces (base pressure) do not depend on the rates. The yaw case
    exercises the rate terms the face-on pitch case above cannot (w_z), the roll case w_x.
    Exact for the panel model (edge-midpoint rule, quadratic integrand), so 1e-9 relative."""
    lx, w, t = 0.04, 0.02, 0.004
    plate = trimesh.creation.box((lx, w, t))
    plate = trimesh.Trimesh(*trimesh.remesh.subdivide(plate.vertices, plate.faces))
    ar, lr = lx * w, lx
    delta = np.deg2rad(30.0)
    d = np.array([[np.cos(delta), 0.0, np.sin(delta)]])
    dmp = compute_damping(plate, d, MACH, ar, lr)[0]
    k = 2 * cp_max_rayleigh(MACH) / 12 / (ar * lr ** 2)
    expected = np.zeros((6, 3))
    expected[3, 0] = -k * np.sin(delta) * lx * w ** 3
    expected[4, 1] = -k * (np.sin(delta) * w * lx ** 3 + np.cos(delta) * w * t ** 3)
    expected[5, 2] = -k * np.cos(delta) * t * w ** 3
    for (c, j), name in {(3, 0): "dCl/dp (roll)", (4, 1): "dCm/dq (pitch)", (5, 2): "dCn/dr (yaw)"}.items():
        assert dmp[c, j] == pytest.approx(expected[c, j], rel=1e-9), f"{name}: strip theory"
        assert dmp[c, j] < 0, f"{name} damps"
    scale = np.abs(expected).max()
    np.testing.assert_allclose(dmp, expected, rtol=0, atol=1e-9 * scale,
                               err_msg="cross and force derivatives vanish by symmetry")


def test_rate_model_is_consistent_with_its_derivatives():
    from fragmodel.geometry import example_fragment

    frag = example_fragment()
    body = frag.body_mesh()
    L = frag.mass.characteristic_length_m
    d = np.array([[0.6, 0.3, 0.74]])
    w = np.array([0.004, -0.003, 0.002])
    c0 = compute_coefficients(body, d, MACH, body.area / 4, L)
    c1 = compute_coefficients(body, d, MACH, body.area / 4, L, {"body_rates_hat": tuple(w)})
    dmp = compute_damping(body, d, MACH, body.area / 4, L)[0]
    lin = c0[0] + dmp @ w
    # second-order remainder ~ Cp_max |w|^2 (r/L)^2 plus panels switching sides: well under 1e-3
    np.testing.assert_allclose(c1[0], lin, atol=2e-4, err_msg="C(w) = C(0) + D w + O(w^2)")


def test_skin_friction_coefficient_matches_a_hand_computed_eckert_chain():
    """Mach 3, L = 4 cm, report Table 3-1 gas, worked by hand (4 digits): U = 1038 m/s.
    Turbulent: r = Pr^(1/3) = 0.896, T_aw = 778.6 K, T* = 662.6 K, mu* = 3.217e-5 Pa s,
    rho* = 0.5327 kg/m^3, Re* = 6.876e5, Cf* = 0.074 Re*^-0.2 = 0.005034, Cf = Cf* T/T* = 0.002264.
    Laminar: r = Pr^(1/2), T* = 647.8 K, Re* = 7.135e5, Cf* = 1.328/sqrt(Re*) = 0.001572,
    Cf = 0.000723. Tolerance 1e-3: the 4-digit rounding of the hand chain."""
    o = NewtonianOptions(skin_friction=True)
    assert skin_friction_coefficient(MACH, 0.04, o) == pytest.approx(0.002264, rel=1e-3)
    lam = NewtonianOptions(skin_friction=True, boundary_layer="laminar")
    assert skin_friction_coefficient(MACH, 0.04, lam) == pytest.approx(0.000723, rel=1e-3)


def test_skin_friction_adds_drag_and_matches_flat_plate_value():
    o = NewtonianOptions(skin_friction=True)
    cf = skin_friction_coefficient(MACH, 0.04, o)
    # turbulent flat plate at Re ~ 2e6 is Cf ~ 0.0037 incompressible; Eckert at Mach 3 lowers it
    assert 0.001 < cf < 0.0037
    plate = trimesh.creation.box((0.04, 0.02, 0.001))
    d = np.array([[1.0, 0.0, 1e-3]])  # almost edge-on: friction on both big faces dominates the change
    c_f = compute_coefficients(plate, d, MACH, 0.04 * 0.02, 0.04, o)
    c_0 = compute_coefficients(plate, d, MACH, 0.04 * 0.02, 0.04)
    # only the lit windward face (top, n.d = 1e-3) gets friction: Cf * |v_t| * A / A_r
    assert -(c_f[0, 0] - c_0[0, 0]) == pytest.approx(cf * 1.0, rel=1e-3)


def test_bad_inputs_are_refused_with_clear_messages():
    cube = trimesh.creation.box((1, 1, 1))
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        compute_coefficients(cube, np.zeros((3, 2)), MACH, 1, 1)
    with pytest.raises(ValueError, match="Mach >= 1.2"):
        compute_coefficients(cube, np.ones((1, 3)), 0.9, 1, 1)
    open_mesh = trimesh.Trimesh(cube.vertices, cube.faces[:-1])
    with pytest.raises(ValueError, match="watertight"):
        compute_coefficients(open_mesh, np.ones((1, 3)), MACH, 1, 1)
    with pytest.raises(ValueError, match="unknown Newtonian option"):
        compute_coefficients(cube, np.ones((1, 3)), MACH, 1, 1, {"occlusoin": "never"})


def mean_presented_area(mesh, step):
    """Sphere mean of the front-most projected area, from the occlusion z-buffer (m^2)."""
    d, na, b = grid_directions(step)
    pm = PanelMesh.from_trimesh(mesh)
    lit = lit_fractions(mesh, d, {"zbuffer_oversample": 3.0})
    proj = (lit * pm.areas[None] * np.clip(d @ pm.normals.T, 0.0, None)).sum(axis=1).reshape(na, b.size)
    return float(np.sum(proj * sphere_weights(b, na)) / (4 * np.pi))


def test_cauchy_mean_projected_area_is_s_over_4_for_convex_and_less_for_non_convex():
    """Cauchy: a convex body's mean projected area is S/4 (the default A_r). Measured through the
    z-buffer (an independent route: lit fractions, not the drag identity); the quadrature error
    of the 5-degree grid for the kinked integrand max(0, n.d) is 2.7e-4 relative, asserted 5e-4.
    A non-convex body presents less than both S/4 and its hull's S_hull/4 (build.py's A_r note)."""
    rng = np.random.default_rng(3)
    for mesh in (centred(trimesh.creation.icosphere(2, 0.01)),
                 centred(trimesh.convex.convex_hull(rng.normal(size=(30, 3)) * [0.03, 0.02, 0.01]))):
        assert mean_presented_area(mesh, 5.0) == pytest.approx(mesh.area / 4, rel=5e-4)
    body = centred(l_shape(0.25))
    a_p = mean_presented_area(body, 5.0)
    assert a_p < body.area / 4 < body.convex_hull.area / 4, (a_p, body.area / 4, body.convex_hull.area / 4)
    assert a_p == pytest.approx(5.35, abs=0.02), "the figure quoted in fragmodel.aero.build"
