"""Frame conventions: rotated body axes give the same trajectory; drag opposes the motion; the
compiled right-hand side equals an independent Python one (frames.py, table.evaluate)."""

from __future__ import annotations

import numpy as np
import pytest

from fragmodel.aero.table import CoefficientTable
from fragmodel.flight import (
    Body,
    EnvironmentConfig,
    FlightConfig,
    InitialState,
    LinearCoefficients,
    StopConditions,
    fly,
)
from fragmodel.flight import kernels as K
from fragmodel.flight.marshal import prepare
from fragmodel.flight.reference import python_rhs
from fragmodel.frames import matrix_to_quat, quat_multiply, random_quaternions, random_rotation_matrices

from .conftest import linear_field, table_5_1_inertia, table_from_field

Q0 = random_quaternions(np.random.default_rng(21))
W0 = np.array([400.0, -700.0, 900.0])


def _fly(body, aero, q0, w0, stations=(20.0, 40.0)):
    cfg = FlightConfig(stops=StopConditions(horizontal_speed_m_s=1500.0), drift_stations_m=stations)
    return fly(body, aero, InitialState(velocity_m_s=(2500.0, 0, 0), quaternion=q0, omega_body_rad_s=w0), cfg)


def _rotated_inputs(q_rot):
    """Body axes b' = Q b: I' = Q I Q^T, omega' = Q omega, attitude C' = C Q^T (q0 * q(Q^T))."""
    inertia = table_5_1_inertia()
    body_r = Body(0.045, q_rot @ inertia @ q_rot.T)
    q0_r = quat_multiply(Q0, matrix_to_quat(q_rot.T))
    return body_r, q0_r, q_rot @ W0


def _assert_same(r1, r2, rtol, what):
    np.testing.assert_allclose(r2.position_m, r1.position_m, rtol=rtol, atol=rtol * r1.distance_m,
                               err_msg=f"{what}: position")
    np.testing.assert_allclose(r2.velocity_m_s, r1.velocity_m_s, rtol=rtol, atol=rtol * 2500,
                               err_msg=f"{what}: velocity")
    np.testing.assert_allclose(r2.station_drift_m, r1.station_drift_m, rtol=1e3 * rtol, atol=rtol * 40,
                               err_msg=f"{what}: drift at stations")
    assert r2.time_s == pytest.approx(r1.time_s, rel=rtol)


def test_rotated_body_analytic_field_same_trajectory():
    """Any rotation Q, field rotated exactly (A' = Q A Q^T): identical up to rounding, amplified
    by the tumbling over ~1e4 steps (bar 1e-9 relative)."""
    field = linear_field()
    q_rot = random_rotation_matrices(np.random.default_rng(4))
    body_r, q0_r, w0_r = _rotated_inputs(q_rot)
    field_r = LinearCoefficients(q_rot @ field.force_matrix @ q_rot.T, q_rot @ field.moment_matrix @ q_rot.T,
                                 field.reference_area_m2, field.reference_length_m)
    r1 = _fly(Body(0.045, table_5_1_inertia()), field, Q0, W0)
    r2 = _fly(body_r, field_r, q0_r, w0_r)
    assert r1.stop_reason == r2.stop_reason == "horizontal_speed"
    assert r1.lateral_drift_m > 1e-3, "the test flight must drift (side forces act)"
    _assert_same(r1, r2, 1e-9, "rotated body, analytic field")
    np.testing.assert_allclose(r2.omega_body_rad_s, q_rot @ r1.omega_body_rad_s, rtol=1e-8, atol=1e-6)


def test_rotated_body_resampled_table_same_trajectory():
    """Q = rotation about body y by 35 deg maps the 5 deg grid onto itself (alpha shifts by 35 deg),
    so the resampled table C'(d) = Q C(Q^T d) (moments likewise) is exact at every node and, since
    bilinear interpolation commutes with the node shift, everywhere: same trajectory to 1e-8."""
    table = table_from_field(linear_field())
    phi = np.deg2rad(35.0)
    q_rot = np.array([[np.cos(phi), 0, np.sin(phi)], [0, 1, 0], [-np.sin(phi), 0, np.cos(phi)]])
    nodes = table.directions().reshape(-1, 3)
    coef = table.evaluate(nodes @ q_rot)  # C(Q^T d) for each node d (rows: d^T Q = (Q^T d)^T)
    coef_r = np.concatenate([coef[:, :3] @ q_rot.T, coef[:, 3:] @ q_rot.T], axis=1)
    table_r = CoefficientTable(table.mach, table.alpha_deg, table.beta_deg,
                               coef_r.reshape(table.coefficients.shape), table.reference_area_m2,
                               table.reference_length_m)
    body_r, q0_r, w0_r = _rotated_inputs(q_rot)
    r1 = _fly(Body(0.045, table_5_1_inertia()), table, Q0, W0)
    r2 = _fly(body_r, table_r, q0_r, w0_r)
    _assert_same(r1, r2, 1e-8, "rotated body, resampled table")


def _kernel_rhs(body, aero, config, y):
    inputs = prepare(body, aero, config, 1, None)
    m = inputs.members
    out = np.zeros(13)
    cbuf = np.zeros(inputs.aero.coef.shape[3])
    K.derivatives(y, out, m.mass[0], m.inertia[0], m.inv_inertia[0], m.area[0], m.length[0], inputs.aero,
                  cbuf, inputs.environment)
    return out


def _mach_table():
    """Mach-dependent table (two Mach values, drag 1.0 and 1.6) from the analytic field."""
    t1 = table_from_field(linear_field(drag=1.0), mach=(3.0,))
    t2 = table_from_field(linear_field(drag=1.6), mach=(3.0,))
    coef = np.concatenate([t1.coefficients, t2.coefficients], axis=0)
    return CoefficientTable([2.0, 8.0], t1.alpha_deg, t1.beta_deg, coef, t1.reference_area_m2,
                            t1.reference_length_m)


@pytest.mark.parametrize("atmosphere", ["constant", "standard"])
def test_kernel_rhs_equals_python_rhs_and_drag_opposes_motion(atmosphere):
    """At 200 random attitudes, rates, velocities, altitudes and a wind: the compiled derivative
    equals the independent Python one (frames.quat_to_matrix, table.evaluate at Mach = U/a) to
    rounding, and the aerodynamic force has a negative component along the relative wind."""
    rng = np.random.default_rng(8)
    body = Body(0.045, table_5_1_inertia())
    table = _mach_table()
    wind = (15.0, -7.0, 3.0)
    for k in range(200):
        env = EnvironmentConfig(atmosphere=atmosphere, start_altitude_m=float(rng.uniform(0, 20000)),
                                wind_m_s=wind)
        cfg = FlightConfig(stops=StopConditions(time_s=1.0), environment=env)
        y = np.zeros(13)
        y[:3] = rng.normal(scale=100.0, size=3)
        u = rng.normal(size=3)
        y[3:6] = np.array(wind) + rng.uniform(800.0, 2300.0) * u / np.linalg.norm(u)  # Mach 2.3-7.8
        y[6:10] = random_quaternions(rng)
        y[10:13] = rng.normal(scale=2000.0, size=3)
        f_kernel = _kernel_rhs(body, table, cfg, y)
        f_python = python_rhs(body, table, cfg)(0.0, y)
        np.testing.assert_allclose(f_kernel, f_python, rtol=1e-9, atol=1e-9 * np.abs(f_python).max(),
                                   err_msg=f"sample {k}: compiled vs Python right-hand side")
        v_rel = y[3:6] - np.array(wind)
        assert f_kernel[3:6] @ v_rel < 0, f"sample {k}: drag must oppose the motion relative to the air"


def test_drag_opposes_motion_at_every_node_direction():
    """RocketPy issue #932 style: with the body at each of the table's node directions the
    acceleration points against the velocity (tested through the compiled path)."""
    body = Body(0.045, table_5_1_inertia())
    table = table_from_field(linear_field(), step_deg=15.0)
    cfg = FlightConfig(stops=StopConditions(time_s=1.0))
    for d in table.directions().reshape(-1, 3):
        # Attitude with C d = x_I; velocity along x_I.
        helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e2 = np.cross(helper, d)
        e2 /= np.linalg.norm(e2)
        q = matrix_to_quat(np.stack([d, e2, np.cross(d, e2)]))
        y = np.zeros(13)
        y[3] = 2000.0
        y[6:10] = q
        f = _kernel_rhs(body, table, cfg, y)
        assert f[3] < 0, f"direction {d}: the force along the flight direction is a drag"


def test_rotated_mesh_end_to_end_same_flight():
    """The issue's frame test taken literally: the example fragment's *mesh* rotated by Q (45 deg
    about body y, which maps the 15 degree grid onto itself), its mass properties and Newtonian
    table recomputed from the rotated mesh, and the initial attitude and rate transformed
    (q0 * q(Q^T), Q omega0), flies the same 10 ms (~25 m) of tumbling flight.

    Bars: the mass properties rotate exactly (1e-12); the surrogate table is equivariant only to
    the resolution of its occlusion raster (measured: coefficients differ by up to 0.75 % of the
    largest |C|), so the velocity change, the angular velocity and the lateral displacement
    agree to 2 %, 5 % and 5 % (measured at most 0.6 %, 1.8 %, 1.7 %). A frame error is far
    outside: with the attitude left untransformed the velocity change differs by 8-37 %."""
    from fragmodel.aero.build import build_table
    from fragmodel.geometry import Fragment, example_fragment

    frag = example_fragment()
    phi = np.deg2rad(45.0)
    q_rot = np.array([[np.cos(phi), 0, np.sin(phi)], [0, 1, 0], [-np.sin(phi), 0, np.cos(phi)]])
    mesh = frag.mesh.copy()
    tf = np.eye(4)
    tf[:3, :3] = q_rot
    mesh.apply_transform(tf)
    frag_r = Fragment.from_mesh(mesh, frag.density_kg_m3, "rotated")
    scale = np.abs(frag.mass.inertia_kg_m2).max()
    np.testing.assert_allclose(frag_r.mass.inertia_kg_m2, q_rot @ frag.mass.inertia_kg_m2 @ q_rot.T,
                               rtol=0, atol=1e-12 * scale, err_msg="I' = Q I Q^T from the rotated mesh")
    table = build_table(frag, [3.0], 15.0, symmetry="none")
    table_r = build_table(frag_r, [3.0], 15.0, symmetry="none", reference_area_m2=table.reference_area_m2,
                          reference_length_m=table.reference_length_m)
    cfg = FlightConfig(stops=StopConditions(time_s=0.01))
    v0 = np.array([2500.0, 0.0, 0.0])
    for seed in range(4):
        q0 = random_quaternions(np.random.default_rng(seed))
        r1 = fly(Body.from_fragment(frag), table, InitialState(velocity_m_s=v0, quaternion=q0,
                                                                omega_body_rad_s=W0), cfg)
        r2 = fly(Body.from_fragment(frag_r), table_r,
                 InitialState(velocity_m_s=v0, quaternion=quat_multiply(q0, matrix_to_quat(q_rot.T)),
                              omega_body_rad_s=q_rot @ W0), cfg)
        dv1, dv2 = r1.velocity_m_s - v0, r2.velocity_m_s - v0
        assert np.linalg.norm(dv2 - dv1) < 0.02 * np.linalg.norm(dv1), f"seed {seed}: velocity change"
        w1 = q_rot @ r1.omega_body_rad_s
        assert np.linalg.norm(r2.omega_body_rad_s - w1) < 0.05 * np.linalg.norm(w1), f"seed {seed}: omega"
        lat1, lat2 = r1.position_m[1:], r2.position_m[1:]
        assert np.linalg.norm(lat2 - lat1) < 0.05 * np.linalg.norm(lat1), f"seed {seed}: lateral drift"
