"""Symmetry filling, table building, chunked assembly, subsonic extension."""

import json

import numpy as np
import pytest
import trimesh

from fragmodel.aero.build import assemble_table, build_table, compute_chunk, get_provider, plan_table
from fragmodel.aero.derived import wind_axis_coefficients
from fragmodel.aero.newtonian import compute_coefficients
from fragmodel.aero.subsonic import subsonic_scale
from fragmodel.aero.symmetry import SymmetryReduction, detect_mirror_planes, reflection_matrix

from .helpers import centred, l_shape


@pytest.mark.parametrize("extents", [(0.03, 0.03, 0.03), (0.05, 0.02, 0.01)], ids=["cube", "box"])
def test_symmetry_filled_table_equals_full_computation(extents):
    """The Newtonian surrogate is exactly mirror-symmetric for a symmetric mesh (panels parallel
    to the flow are classified by a tolerance, rates use a symmetric quadrature), so the filled
    table equals the full one to rounding (1e-12 of the largest coefficient)."""
    mesh = trimesh.creation.box(extents)
    opts = {"rate_damping": True}
    filled = build_table(mesh, 3.0, 11.25, symmetry="auto", options=opts)
    full = build_table(mesh, 3.0, 11.25, symmetry="none", options=opts)
    assert filled.flags["symmetry_planes"] == ["yz", "xz", "xy"]
    red = SymmetryReduction(32, 17, ["yz", "xz", "xy"])
    # an eighth of the sphere: 9 alpha x 9 beta nodes, the pole row counted once
    assert red.n_compute == 9 * 9 - 8
    scale = np.abs(full.coefficients).max()
    np.testing.assert_allclose(filled.coefficients, full.coefficients, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(filled.damping, full.damping, rtol=0, atol=1e-9 * np.abs(full.damping).max())


def test_mirror_rules_are_eq_3_5_to_3_8():
    """F(S d) = S F(d) (normal component flips, eq. 3.5/3.6); M(S d) = -S M(d) (normal component
    stays, tangential flips, eq. 3.7/3.8), checked on a mesh mirror-symmetric about a plane
    only (a wedge-like asymmetric body in x, symmetric in y)."""
    rng = np.random.default_rng(2)
    pts = rng.normal(size=(30, 3)) * [0.03, 0.02, 0.01]
    pts = np.concatenate([pts, pts * [1, -1, 1]])
    mesh = centred(trimesh.convex.convex_hull(pts))
    found = detect_mirror_planes(mesh, 0.05)
    assert found["grid"] == ["xz"]
    n = np.array([0.0, 1.0, 0.0])
    s = reflection_matrix(n)
    d = rng.normal(size=(20, 3))
    c = compute_coefficients(mesh, d, 3.0, 1e-3, 0.05)
    cm = compute_coefficients(mesh, d @ s.T, 3.0, 1e-3, 0.05)
    t = np.array([0.6, 0.0, 0.8])
    # mesh vertices are mirrored to ~1e-18 but the hull triangulation may differ: rounding only
    atol = 1e-12 * np.abs(c).max()
    np.testing.assert_allclose(cm[:, :3] @ n, -(c[:, :3] @ n), atol=atol)   # eq. 3.5
    np.testing.assert_allclose(cm[:, :3] @ t, c[:, :3] @ t, atol=atol)      # eq. 3.6
    np.testing.assert_allclose(cm[:, 3:] @ n, c[:, 3:] @ n, atol=atol)      # eq. 3.7
    np.testing.assert_allclose(cm[:, 3:] @ t, -(c[:, 3:] @ t), atol=atol)   # eq. 3.8


def test_symmetry_detection():
    cube = trimesh.creation.box((1, 1, 1))
    found = detect_mirror_planes(cube, 1.0)
    assert found["grid"] == ["yz", "xz", "xy"]
    body = centred(l_shape(0.5))
    assert detect_mirror_planes(body, 3.0)["grid"] == ["xz"], "the L is symmetric only about its mid y plane"
    rng = np.random.default_rng(4)
    blob = centred(trimesh.convex.convex_hull(rng.normal(size=(50, 3))))
    assert detect_mirror_planes(blob, 3.0) == {"grid": [], "other": []}
    # a box turned 30 degrees about z: its mirror planes are not grid-aligned, reported only
    rot = trimesh.transformations.rotation_matrix(np.deg2rad(30), [0, 0, 1])
    turned = trimesh.creation.box((3, 2, 1))
    turned.apply_transform(rot)
    found = detect_mirror_planes(turned, 3.0)
    assert found["grid"] == ["xy"] and len(found["other"]) == 2


def test_chunked_plan_and_assemble_equal_build_table():
    mesh = centred(l_shape(0.5))
    plan, body = plan_table(mesh, [2.0, 4.0], 15.0)
    prov = get_provider("newtonian")
    prepared = prov.prepare(body)
    k = plan.directions().shape[0]
    res = np.zeros((2, k, 6))
    for im, m in enumerate(plan.compute_mach):
        for s in range(0, k, 50):  # chunks of 50 directions, any order
            res[im, s:s + 50] = compute_chunk(plan, prepared, m, s, min(k, s + 50))[0]
    a = assemble_table(type(plan).from_dict(json.loads(json.dumps(plan.to_dict()))), res)
    b = build_table(mesh, [2.0, 4.0], 15.0)
    np.testing.assert_array_equal(a.coefficients, b.coefficients)
    with pytest.raises(ValueError, match="results must have shape"):
        assemble_table(plan, res[:, :-1])


def test_reference_defaults_and_overrides():
    box = trimesh.creation.box((0.03, 0.02, 0.01))
    t = build_table(box, 3.0, 30.0)
    assert t.reference_area_m2 == pytest.approx(box.area / 4)
    assert t.reference_length_m == pytest.approx(0.03), "characteristic length: longest side of the min box"
    u = build_table(box, 3.0, 30.0, reference_area_m2=1e-4, reference_length_m=0.01)
    np.testing.assert_allclose(u.coefficients[..., :3], t.coefficients[..., :3] * t.reference_area_m2 / 1e-4)
    np.testing.assert_allclose(u.coefficients[..., 3:], t.coefficients[..., 3:] * t.reference_area_m2 * 0.03
                               / (1e-4 * 0.01), atol=1e-15)
    with pytest.raises(ValueError, match="unknown coefficient method 'cfd'"):
        build_table(box, 3.0, 30.0, method="cfd")
    with pytest.raises(ValueError, match="must divide 90"):
        build_table(box, 3.0, 7.0)


def test_fragment_input_uses_its_centre_of_mass_and_length():
    from fragmodel.geometry import example_fragment

    frag = example_fragment()
    t = build_table(frag, 3.0, 30.0)
    np.testing.assert_allclose(t.moment_center_m, frag.mass.center_of_mass_m)
    assert t.reference_length_m == frag.mass.characteristic_length_m
    assert t.fragment["name"] == frag.name and t.flags["symmetry_planes"] == []
    cd = -np.einsum("ijk,ijk->ij", t.coefficients[0, ..., :3], t.directions())
    assert np.all(cd > 0)
    # frame check: the wind-axis x force (frames.wind_to_body_matrix) is minus the drag
    np.testing.assert_allclose(-wind_axis_coefficients(t, 0)[..., 0], cd, rtol=1e-12, atol=1e-15)


def test_subsonic_mach_is_scaled_and_flagged():
    box = trimesh.creation.box((0.03, 0.02, 0.01))
    t = build_table(box, [0.5, 0.9, 2.0], 30.0)
    assert t.flags["subsonic_extrapolated_mach"] == [0.5, 0.9]
    assert t.flags["subsonic_reference_mach"] == 2.0
    # the source curve's values (sphere drag at Mach 0.5, 0.9 and 2.0: 0.50, 0.78, 1.01; Hoerner
    # 1965 / Bailey & Hiatt 1972 as transcribed in fragmodel.aero.subsonic), written out here so a
    # changed curve or a wrong reference Mach fails instead of agreeing with itself
    for k, ratio in enumerate((0.50 / 1.01, 0.78 / 1.01)):
        np.testing.assert_allclose(t.coefficients[k], ratio * t.coefficients[2], rtol=1e-12, atol=1e-15)
    assert subsonic_scale(0.5, 2.0) < subsonic_scale(0.9, 2.0) < 1.0, "blunt-body drag falls below Mach 1"
    only_sub = build_table(box, 0.8, 30.0)
    assert only_sub.flags["subsonic_reference_mach"] == 1.2 and only_sub.mach.tolist() == [0.8]


def test_subsonic_drag_law_has_the_values_of_its_source_curve():
    """Sphere drag coefficient vs Mach at high subcritical Reynolds number (Hoerner, Fluid-Dynamic
    Drag, 1965; Bailey & Hiatt, AIAA J. 10, 1972), read off the curve to about +-0.03: flat 0.47
    to Mach 0.3, the transonic rise through 0.53 (0.6), 0.66 (0.8), 0.92 (1.0), about 1.0 from
    Mach 1.2 (1.01 at 1.2, 1.02 at 1.5, 1.01 at 2.0); linear between, constant above Mach 2."""
    from fragmodel.aero.subsonic import blunt_body_drag

    curve = {0.0: 0.47, 0.3: 0.47, 0.5: 0.50, 0.6: 0.53, 0.7: 0.58, 0.8: 0.66, 0.9: 0.78, 1.0: 0.92,
             1.1: 0.98, 1.2: 1.01, 1.5: 1.02, 2.0: 1.01, 4.0: 1.01}
    for m, cd in curve.items():
        assert float(blunt_body_drag(m)) == pytest.approx(cd, abs=1e-12), f"K({m})"
    assert float(blunt_body_drag(0.95)) == pytest.approx((0.78 + 0.92) / 2, abs=1e-12), "linear between"
    assert subsonic_scale(0.8, 1.2) == pytest.approx(0.66 / 1.01, rel=1e-12)


def test_progress_is_reported_and_registry_accepts_new_providers():
    from fragmodel.aero.build import Provider, providers, register_provider

    calls = []
    box = trimesh.creation.box((0.03, 0.02, 0.01))
    build_table(box, [2.0, 3.0], 15.0, symmetry="none", progress=lambda d, t: calls.append((d, t)),
                chunk_size=100)
    assert calls[-1][0] == calls[-1][1] == 2 * (24 * 13 - 2 * 23)  # 15 deg grid, each pole once
    assert all(a[0] < b[0] for a, b in zip(calls, calls[1:], strict=False))

    def constant(body, directions, mach, ar, lr, options):
        return np.tile([-1.0, 0, 0, 0, 0, 0], (len(directions), 1))

    register_provider(Provider(name="test-constant", min_mach=0.0, compute=constant, prepare=lambda m: m,
                               parse_options=lambda o: type("O", (), {"to_dict": lambda self: {}})(),
                               symmetric=False))
    try:
        assert "test-constant" in providers()
        t = build_table(box, 0.5, 30.0, method="test-constant")
        assert t.method == "test-constant" and "subsonic_extrapolated_mach" not in t.flags
        assert t.flags["symmetry_planes"] == [] and "not exactly mirror-symmetric" in t.flags["symmetry"]
        np.testing.assert_array_equal(t.coefficients[..., 0], -1.0)
    finally:
        from fragmodel.aero import build as _b

        _b._PROVIDERS.pop("test-constant")


def test_symmetry_fill_of_an_occluded_body_agrees_with_full_computation_to_the_shadow_resolution():
    """For a non-convex symmetric body the z-buffer shadow is only symmetric to its pixel size
    (the pixel grid turns with the flow direction), so filling by symmetry and computing every
    direction differ by at most one pixel-wide strip of shadow edge per shadow: force change
    <= pixel * (edge length) * (Cp_max + |Cp_b|) / A_r. The L's shadow edges run along y (1 m)."""
    from fragmodel.aero.newtonian import PanelMesh, base_pressure_coefficient, cp_max_rayleigh

    mesh = centred(l_shape(0.25))
    filled = build_table(mesh, 3.0, 15.0, symmetry="auto")
    full = build_table(mesh, 3.0, 15.0, symmetry="none")
    assert filled.flags["symmetry_planes"] == ["xz"]
    pm = PanelMesh.from_trimesh(mesh)
    pixel = pm.median_edge_m / 3.0  # default zbuffer_oversample
    bound = 2 * pixel * 1.0 * (cp_max_rayleigh(3.0) - base_pressure_coefficient(3.0)) / full.reference_area_m2
    diff = np.abs(filled.coefficients[..., :3] - full.coefficients[..., :3]).max()
    assert 0 < diff <= bound, f"force difference {diff} vs the two-strip shadow bound {bound}"
