"""Frames and orientation conventions (fragmodel/frames.py) against the report's equations."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from fragmodel import frames

SEED = 20240613
N = 20000
# KS tests at a fixed seed are deterministic; 1e-3 flags a real deviation, and the control
# test below shows this sample size detects a classic non-uniform sampler with p << 1e-3.
P_MIN = 1e-3


def _rx(ph):
    c, s = np.cos(ph), np.sin(ph)
    return np.array([[1, 0, 0], [0, c, s], [0, -s, c]])


def _ry(th):
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])


def _rz(ps):
    c, s = np.cos(ps), np.sin(ps)
    return np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])


# ----------------------------------------------------------------------------- SO(3) sampling

def _axis_and_angle_stats(c):
    x_body_in_inertial = c[:, :, 0]  # C maps body to inertial: column 0 is the body x axis
    z = x_body_in_inertial[:, 2]
    az = np.arctan2(x_body_in_inertial[:, 1], x_body_in_inertial[:, 0])
    p_z = stats.kstest(z, stats.uniform(loc=-1, scale=2).cdf).pvalue
    p_az = stats.kstest(az, stats.uniform(loc=-np.pi, scale=2 * np.pi).cdf).pvalue
    return p_z, p_az


def test_random_orientations_uniform_on_so3():
    rng = np.random.default_rng(SEED)
    q = frames.random_quaternions(rng, N)
    assert q.shape == (N, 4) and np.allclose(np.linalg.norm(q, axis=1), 1.0) and np.all(q[:, 0] >= 0)
    c = frames.quat_to_matrix(q)
    p_z, p_az = _axis_and_angle_stats(c)
    assert p_z > P_MIN, f"body x axis: z component must be U(-1, 1) (Archimedes), KS p = {p_z:.2g}"
    assert p_az > P_MIN, f"body x axis: azimuth must be U(-pi, pi), KS p = {p_az:.2g}"
    # rotation angle theta of a Haar-random rotation has density (1 - cos theta) / pi on [0, pi]
    theta = 2 * np.arccos(np.clip(q[:, 0], -1, 1))
    p_th = stats.kstest(theta, lambda t: (t - np.sin(t)) / np.pi).pvalue
    assert p_th > P_MIN, f"rotation angle must follow (1 - cos t)/pi, KS p = {p_th:.2g}"
    # and an axis other than x (C's column 2, the body z axis)
    p_z2 = stats.kstest(c[:, 2, 2], stats.uniform(loc=-1, scale=2).cdf).pvalue
    assert p_z2 > P_MIN


def test_statistical_test_detects_non_uniform_sampling():
    """Control: uniform yaw, pitch, roll is NOT uniform on SO(3); the same tests must see it."""
    rng = np.random.default_rng(SEED)
    ypr = rng.uniform(-np.pi, np.pi, (N, 3)) * [1, 0.5, 1]
    r = frames.rotation_matrix_ypr(ypr[:, 0], ypr[:, 1], ypr[:, 2])
    c = np.swapaxes(r, -1, -2)
    p_z, _ = _axis_and_angle_stats(c)
    assert p_z < 1e-6, "uniform Euler angles cluster the body axis at the poles"


def test_random_helpers_shapes_and_reproducibility():
    a = frames.random_quaternions(np.random.default_rng(1))
    b = frames.random_quaternions(np.random.default_rng(1))
    assert a.shape == (4,) and np.array_equal(a, b)
    u = frames.random_unit_vectors(np.random.default_rng(2), 5000)
    assert np.allclose(np.linalg.norm(u, axis=1), 1)
    assert stats.kstest(u[:, 2], stats.uniform(loc=-1, scale=2).cdf).pvalue > P_MIN
    m = frames.random_rotation_matrices(np.random.default_rng(3), 10)
    assert m.shape == (10, 3, 3)


# ----------------------------------------------------------------------------- eq. 2.1 / 2.2

def test_ypr_matrix_is_eq_2_1_product():
    rng = np.random.default_rng(4)
    for yaw, pitch, roll in rng.uniform(-3, 3, (25, 3)):
        expected = _rx(roll) @ _ry(pitch) @ _rz(yaw)
        got = frames.rotation_matrix_ypr(yaw, pitch, roll)
        assert np.allclose(got, expected, atol=1e-15), "R = Rx(roll) Ry(pitch) Rz(yaw) (eq. 2.1)"
        assert np.allclose(got @ got.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(got) == pytest.approx(1.0, abs=1e-14)


def test_ypr_rows_are_body_axes_in_inertial_components():
    psi = 0.3
    r = frames.rotation_matrix_ypr(psi, 0.0, 0.0)
    # rotating the inertial axes about z by +psi: body x = (cos psi, sin psi, 0) in inertial axes
    assert np.allclose(r[0], [np.cos(psi), np.sin(psi), 0.0])
    v_inertial = np.array([np.cos(psi), np.sin(psi), 0.0])
    assert np.allclose(r @ v_inertial, [1, 0, 0]), "v_b = R v_I"
    # positive pitch tilts the body x axis nose up? eq. 2.1: body x = (cos th, 0, -sin th)
    r = frames.rotation_matrix_ypr(0.0, 0.2, 0.0)
    assert np.allclose(r[0], [np.cos(0.2), 0, -np.sin(0.2)])


def test_ypr_round_trip():
    rng = np.random.default_rng(5)
    yaw = rng.uniform(-np.pi, np.pi, 200)
    pitch = rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, 200)
    roll = rng.uniform(-np.pi, np.pi, 200)
    r = frames.rotation_matrix_ypr(yaw, pitch, roll)
    y2, p2, r2 = frames.ypr_from_rotation_matrix(r)
    assert np.allclose(frames.rotation_matrix_ypr(y2, p2, r2), r, atol=1e-12)
    assert np.allclose(p2, pitch, atol=1e-10)
    assert np.allclose(np.angle(np.exp(1j * (y2 - yaw))), 0, atol=1e-10)


def test_ypr_at_gimbal_lock_reproduces_the_matrix_with_roll_zero():
    """Pitch exactly +-90 degrees with exact zeros in R (a matrix from integer entries, not from
    cos(pi/2) = 6e-17): yaw and roll are not separately defined; the inverse must still give a
    triple that reproduces R. Before the fix atan2(0, 0) = 0 gave yaw = roll = 0 (wrong R)."""
    ry = {+1: np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),
          -1: np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])}
    for sgn, m_pitch in ry.items():
        for psi, phi in ((0.7, 0.2), (-2.0, 1.1), (np.pi / 2, 0.0)):
            rz = np.array([[np.cos(psi), np.sin(psi), 0], [-np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
            rx = np.array([[1, 0, 0], [0, np.cos(phi), np.sin(phi)], [0, -np.sin(phi), np.cos(phi)]])
            m = rx @ m_pitch @ rz
            m[0] = np.rint(m[0])  # exact (0, 0, -+1) as a matrix from elsewhere would hold
            y, p, r = frames.ypr_from_rotation_matrix(m)
            assert p == pytest.approx(sgn * np.pi / 2, abs=1e-15) and r == 0.0
            np.testing.assert_allclose(frames.rotation_matrix_ypr(y, p, r), m, atol=1e-15)


# ----------------------------------------------------------------------------- eq. 2.3 / 3.1

def test_flight_direction_eq_3_1_and_wind_matrix_eq_2_3():
    rng = np.random.default_rng(6)
    for a, b in zip(rng.uniform(-np.pi, np.pi, 30), rng.uniform(-np.pi / 2, np.pi / 2, 30), strict=True):
        d = frames.flight_direction(a, b)
        assert np.allclose(d, [np.cos(a) * np.cos(b), np.sin(b), np.sin(a) * np.cos(b)])
        # eq. 2.3 as printed: basis relation x_b = Ry(alpha) Rz(beta) x_w with these matrices
        ry = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
        rz = np.array([[np.cos(b), -np.sin(b), 0], [np.sin(b), np.cos(b), 0], [0, 0, 1]])
        w = frames.wind_to_body_matrix(a, b)
        assert np.allclose(w, ry @ rz, atol=1e-15)
        assert np.allclose(w[:, 0], d, atol=1e-15), "column 0 of B is the flight direction x_w"
        assert np.allclose(w.T @ w, np.eye(3), atol=1e-14) and np.linalg.det(w) == pytest.approx(1.0)


def test_eq_3_1_signs():
    """Positive alpha puts the velocity along +z_b; positive beta along +y_b."""
    assert frames.flight_direction(0.1, 0.0)[2] > 0
    assert frames.flight_direction(0.0, 0.1)[1] > 0
    a, b = frames.alpha_beta_from_direction([1.0, 0.0, 0.5])
    assert a > 0 and b == 0
    a, b = frames.alpha_beta_from_direction([1.0, -0.5, 0.0])
    assert b < 0 and a == 0
    a, _ = frames.alpha_beta_from_direction([-1.0, 0.0, 0.0])
    assert a == pytest.approx(np.pi), "flying backwards: alpha = pi"


def test_alpha_beta_round_trip_including_seam_and_poles():
    alpha = np.concatenate([np.linspace(-np.pi, np.pi, 73)[1:], [np.pi, np.nextafter(-np.pi, 0)]])
    beta = np.concatenate([np.linspace(-np.pi / 2, np.pi / 2, 37)[1:-1], [-1e-12, 1e-12]])
    aa, bb = np.meshgrid(alpha, beta)
    d = frames.flight_direction(aa, bb)
    a2, b2 = frames.alpha_beta_from_direction(d * 3.7)  # length must not matter
    assert np.all((a2 > -np.pi) & (a2 <= np.pi)) and np.all(np.abs(b2) <= np.pi / 2)
    assert np.allclose(b2, bb, atol=1e-12)
    assert np.allclose(np.angle(np.exp(1j * (a2 - aa))), 0, atol=1e-12), "alpha equal modulo 2 pi at the seam"
    assert np.allclose(frames.flight_direction(a2, b2), d, atol=1e-12)
    # poles: alpha is arbitrary, the direction is not
    for sign in (1, -1):
        a3, b3 = frames.alpha_beta_from_direction([0.0, sign * 2.0, 0.0])
        assert b3 == pytest.approx(sign * np.pi / 2)
        assert np.allclose(frames.flight_direction(a3, b3), [0, sign, 0], atol=1e-12)
        near = frames.flight_direction(0.7, sign * (np.pi / 2 - 1e-9))
        a4, b4 = frames.alpha_beta_from_direction(near)
        assert a4 == pytest.approx(0.7, abs=1e-6), "alpha still defined 1e-9 rad from the pole"
        # beta = asin(d_y) is ill-conditioned at |d_y| -> 1: error up to sqrt(2 eps) ~ 2.1e-8 rad
        assert np.allclose(frames.flight_direction(a4, b4), near, atol=3e-8)


def test_alpha_beta_rejects_zero_and_bad_shape():
    with pytest.raises(ValueError, match="non-zero"):
        frames.alpha_beta_from_direction([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        frames.alpha_beta_from_direction([1.0, 0.0])


# ----------------------------------------------------------------------------- quaternions

def test_quaternion_matrix_round_trip():
    rng = np.random.default_rng(7)
    q = frames.random_quaternions(rng, 500)
    c = frames.quat_to_matrix(q)
    assert np.allclose(c @ np.swapaxes(c, -1, -2), np.eye(3), atol=1e-14)
    assert np.allclose(np.linalg.det(c), 1.0, atol=1e-14)
    assert np.allclose(frames.matrix_to_quat(c), q, atol=1e-12), "w >= 0 fixes the sign"
    # the branches of Shepperd's method: half turns about x, y, z (w = 0) and the identity
    for qq in ([0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0], [0, 0.6, 0.8, 0]):
        qq = np.array(qq, dtype=float)
        back = frames.matrix_to_quat(frames.quat_to_matrix(qq))
        assert np.allclose(frames.quat_to_matrix(back), frames.quat_to_matrix(qq), atol=1e-14)


def test_quaternion_rotates_as_q_v_qconj():
    rng = np.random.default_rng(8)
    q = frames.random_quaternions(rng, 50)
    v = rng.standard_normal((50, 3))
    qv = np.concatenate([np.zeros((50, 1)), v], axis=1)
    rotated = frames.quat_multiply(frames.quat_multiply(q, qv), frames.quat_conjugate(q))[:, 1:]
    assert np.allclose(rotated, np.einsum("nij,nj->ni", frames.quat_to_matrix(q), v), atol=1e-13)


def test_quaternion_matches_ypr_convention():
    """quat_to_matrix(q) is C = R^T: C maps body components to inertial ones."""
    yaw, pitch, roll = 0.4, -0.3, 1.1
    r = frames.rotation_matrix_ypr(yaw, pitch, roll)
    q = frames.matrix_to_quat(r.T)
    assert np.allclose(frames.quat_to_matrix(q), r.T, atol=1e-14)


def test_quaternion_kinematics_match_poisson_equation():
    """dq/dt = 0.5 q * [0, omega_b]  <=>  dC/dt = C W (eq. 3.16 with C = R^T, W of eq. 3.17)."""
    rng = np.random.default_rng(9)
    q = frames.random_quaternions(rng)
    omega = np.array([3.0, -1.0, 2.0])
    qdot = 0.5 * frames.quat_multiply(q, np.concatenate([[0.0], omega]))
    h = 1e-6
    cdot = (frames.quat_to_matrix(q + h * qdot) - frames.quat_to_matrix(q - h * qdot)) / (2 * h)
    expected = frames.quat_to_matrix(q) @ frames.skew(omega)
    assert np.allclose(cdot, expected, atol=1e-8), "central difference O(h^2) ~ 1e-12 plus rounding 1e-10"


def test_skew_is_cross_product():
    rng = np.random.default_rng(10)
    w, v = rng.standard_normal((2, 3))
    assert np.allclose(frames.skew(w) @ v, np.cross(w, v))
    p, q, r = w
    assert np.allclose(frames.skew(w), [[0, -r, q], [r, 0, -p], [-q, p, 0]]), "eq. 3.17"


def test_fibonacci_directions_are_unit_and_spread_evenly():
    from fragmodel.frames import fibonacci_directions

    d = fibonacci_directions(400)
    assert d.shape == (400, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, rtol=0, atol=1e-15)
    # equal-area bands: z is uniform in (-1, 1) by construction, so every z-band of width 0.2
    # holds 1/10 of the points, and the lattice's centroid is at the centre to O(1/k)
    counts = np.histogram(d[:, 2], bins=10, range=(-1, 1))[0]
    assert set(counts) == {40}, counts
    assert np.linalg.norm(d.mean(axis=0)) < 5.0 / 400
    with pytest.raises(ValueError, match="positive"):
        fibonacci_directions(0)
