"""Frames, angles, rotation matrices, quaternions and SO(3) sampling.

The one place for orientation conventions; everything else imports from here.

Conventions (report sections 2.1 and 3.3)
-----------------------------------------
* Inertial axes ``I``: origin at the start point, x downrange (initial flight direction), z up.
* Body axes ``b``: origin at the centre of mass, fixed to the fragment (the mesh's own axes,
  translated to the centre of mass; not principal axes in general).
* ``R`` (eq. 2.1/2.2) maps inertial components to body components: ``v_b = R @ v_I``.
  Its rows are the body unit vectors written in inertial components.
* ``C = R.T`` maps body components to inertial components: ``v_I = C @ v_b``. The attitude
  kinematics (eq. 3.16/3.17) hold for ``C``: ``dC/dt = C W`` with ``W = skew(omega_b)``.
  The printed eq. 3.16 uses the symbol R for this matrix; it is the transpose of eq. 2.2's R
  (a misprint in the report: with eq. 2.2's R the correct law is ``dR/dt = -W R``).
* Quaternions are ``[w, x, y, z]`` (scalar first), unit norm, and represent ``C`` (body to
  inertial): ``v_I = q * v_b * conj(q)``. Kinematics: ``dq/dt = 0.5 * q * [0, omega_b]``.
* Flight direction in body axes (eq. 3.1 with the sign of the travel direction, eq. 2.3):
  ``d = (cos a cos b, sin b, sin a cos b)`` where ``a`` is the angle of attack and ``b`` the
  Euler sideslip. Inverse: ``b = asin(d_y)``, ``a = atan2(d_z, d_x)``; ``a`` in (-pi, pi],
  ``b`` in [-pi/2, pi/2]. The free stream seen by the body flows along ``-d``.

All angles are radians unless a name ends in ``_deg``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "fibonacci_directions",
    "skew",
    "rotation_matrix_ypr",
    "ypr_from_rotation_matrix",
    "flight_direction",
    "alpha_beta_from_direction",
    "wind_to_body_matrix",
    "quat_multiply",
    "quat_conjugate",
    "quat_normalize",
    "quat_to_matrix",
    "matrix_to_quat",
    "random_quaternions",
    "random_rotation_matrices",
    "random_unit_vectors",
]


def _as_float_array(x, shape_tail: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.shape[a.ndim - len(shape_tail):] != shape_tail:
        raise ValueError(f"{name} must have shape (..., {', '.join(map(str, shape_tail))}), got {a.shape}")
    return a


def skew(w) -> np.ndarray:
    """Skew-symmetric matrix ``W`` with ``W @ v == cross(w, v)`` (eq. 3.17 for w = (p, q, r)).

    Parameters
    ----------
    w : (..., 3) float

    Returns
    -------
    (..., 3, 3) float
    """
    w = _as_float_array(w, (3,), "w")
    p, q, r = w[..., 0], w[..., 1], w[..., 2]
    z = np.zeros_like(p)
    return np.stack(
        [np.stack([z, -r, q], -1), np.stack([r, z, -p], -1), np.stack([-q, p, z], -1)], -2
    )


def rotation_matrix_ypr(yaw, pitch, roll) -> np.ndarray:
    """The report's R(Psi, Theta, Phi) of eq. 2.1: inertial to body components, ``v_b = R v_I``.

    Rotate the inertial axes about z by yaw, then about the new y by pitch, then about the new
    x by roll.

    Parameters
    ----------
    yaw, pitch, roll : float or (...,) float, radians

    Returns
    -------
    (..., 3, 3) float
    """
    ps, th, ph = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (yaw, pitch, roll)))
    cps, sps = np.cos(ps), np.sin(ps)
    cth, sth = np.cos(th), np.sin(th)
    cph, sph = np.cos(ph), np.sin(ph)
    one, zero = np.ones_like(ps), np.zeros_like(ps)
    rx = np.stack([np.stack([one, zero, zero], -1),
                   np.stack([zero, cph, sph], -1),
                   np.stack([zero, -sph, cph], -1)], -2)
    ry = np.stack([np.stack([cth, zero, -sth], -1),
                   np.stack([zero, one, zero], -1),
                   np.stack([sth, zero, cth], -1)], -2)
    rz = np.stack([np.stack([cps, sps, zero], -1),
                   np.stack([-sps, cps, zero], -1),
                   np.stack([zero, zero, one], -1)], -2)
    return rx @ ry @ rz


def ypr_from_rotation_matrix(r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`rotation_matrix_ypr`: (yaw, pitch, roll) in radians from ``R`` (3, 3).

    Pitch is in [-pi/2, pi/2]; at gimbal lock (|pitch| = pi/2, where only yaw - roll or yaw +
    roll is defined) roll is set to zero and yaw carries the whole rotation about the vertical.
    Row 0 of R is ``(cos th cos psi, cos th sin psi, -sin th)``; at the lock row 1 is
    ``(-sin(psi -+ phi), cos(psi -+ phi), 0)``, which gives yaw with roll = 0.
    """
    r = _as_float_array(r, (3, 3), "R")
    c_th = np.hypot(r[..., 0, 0], r[..., 0, 1])
    # atan2 keeps full precision near +-90 degrees, where asin(r02) does not
    pitch = np.arctan2(-r[..., 0, 2], c_th)
    lock = c_th < 1e-12
    yaw = np.where(lock, np.arctan2(-r[..., 1, 0], r[..., 1, 1]), np.arctan2(r[..., 0, 1], r[..., 0, 0]))
    roll = np.where(lock, 0.0, np.arctan2(r[..., 1, 2], r[..., 2, 2]))
    return yaw, pitch, roll


def flight_direction(alpha, beta) -> np.ndarray:
    """Unit flight direction in body axes, ``(cos a cos b, sin b, sin a cos b)`` (eq. 3.1).

    Parameters
    ----------
    alpha, beta : float or (...,) float, radians (angle of attack, Euler sideslip)

    Returns
    -------
    (..., 3) float
    """
    a, b = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
    cb = np.cos(b)
    return np.stack([np.cos(a) * cb, np.sin(b), np.sin(a) * cb], -1)


def alpha_beta_from_direction(d) -> tuple[np.ndarray, np.ndarray]:
    """Angle of attack and Euler sideslip (radians) of a body-axis flight direction.

    Parameters
    ----------
    d : (..., 3) float
        Velocity of the body relative to the air, in body axes (need not be unit length; must
        not be zero).

    Returns
    -------
    alpha : (...,) float in (-pi, pi]
    beta : (...,) float in [-pi/2, pi/2]
    """
    d = _as_float_array(d, (3,), "d")
    n = np.linalg.norm(d, axis=-1)
    if np.any(n == 0) or not np.all(np.isfinite(n)):
        raise ValueError("flight direction must be finite and non-zero")
    # atan2 of (d_y, horizontal length) keeps full precision near the poles, where asin does not.
    beta = np.arctan2(d[..., 1], np.hypot(d[..., 0], d[..., 2]))
    alpha = np.arctan2(d[..., 2], d[..., 0])
    return alpha, beta


def wind_to_body_matrix(alpha, beta) -> np.ndarray:
    """Matrix ``B`` of eq. 2.3 with ``v_b = B @ v_w`` (wind components to body components).

    Eq. 2.3 relates the basis vectors, ``x_b = B x_w`` with ``B = Ry(alpha) Rz(beta_E)`` as
    printed; exactly as for eq. 2.2 this gives ``v_b = B v_w`` for components. Column 0 is the
    flight direction ``x_w`` in body axes (eq. 3.1); columns 1 and 2 are the wind side axes
    used for the side-force coefficients ``C_y,V`` and ``C_z,V`` (Figure 4-2).

    Parameters
    ----------
    alpha, beta : float or (...,) float, radians

    Returns
    -------
    (..., 3, 3) float
    """
    a, b = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    zero, one = np.zeros_like(a), np.ones_like(a)
    ry = np.stack([np.stack([ca, zero, -sa], -1),
                   np.stack([zero, one, zero], -1),
                   np.stack([sa, zero, ca], -1)], -2)
    rz = np.stack([np.stack([cb, -sb, zero], -1),
                   np.stack([sb, cb, zero], -1),
                   np.stack([zero, zero, one], -1)], -2)
    return ry @ rz


# ----------------------------------------------------------------------------- quaternions

def quat_multiply(a, b) -> np.ndarray:
    """Hamilton product ``a * b`` of quaternions ``[w, x, y, z]``; shapes (..., 4)."""
    a = _as_float_array(a, (4,), "a")
    b = _as_float_array(b, (4,), "b")
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], -1)


def quat_conjugate(q) -> np.ndarray:
    """Conjugate (inverse for unit quaternions); shape (..., 4)."""
    q = _as_float_array(q, (4,), "q")
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q) -> np.ndarray:
    """Unit quaternion with non-negative scalar part; shape (..., 4)."""
    q = _as_float_array(q, (4,), "q")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0) or not np.all(np.isfinite(n)):
        raise ValueError("quaternion must be finite and non-zero")
    q = q / n
    return np.where(q[..., :1] < 0, -q, q)


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix ``C`` (body to inertial, ``v_I = C v_b``) of a unit quaternion.

    Parameters
    ----------
    q : (..., 4) float, ``[w, x, y, z]``; normalised here.

    Returns
    -------
    (..., 3, 3) float; the report's R of eq. 2.2 is its transpose.
    """
    q = quat_normalize(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(c) -> np.ndarray:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of a rotation matrix ``C`` (..., 3, 3).

    Uses Shepperd's method (largest-pivot branch) for numerical robustness.
    """
    c = _as_float_array(c, (3, 3), "C")
    flat = c.reshape(-1, 3, 3)
    out = np.empty((flat.shape[0], 4))
    for k, m in enumerate(flat):
        tr = np.trace(m)
        diag = np.array([tr, m[0, 0], m[1, 1], m[2, 2]])
        i = int(np.argmax(diag))
        if i == 0:
            s = 2.0 * np.sqrt(1.0 + tr)
            q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
        elif i == 1:
            s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
            q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
        elif i == 2:
            s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
            q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
        else:
            s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
            q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
        out[k] = q
    return quat_normalize(out).reshape(c.shape[:-2] + (4,))


# ----------------------------------------------------------------------------- sampling

def fibonacci_directions(k: int) -> np.ndarray:
    """``k`` unit vectors spread nearly evenly over the sphere (the Fibonacci lattice), ``(k, 3)``.

    Point i sits at height ``z = 1 - 2 (i + 1/2) / k`` and longitude ``pi (1 + sqrt 5) (i + 1/2)``
    (golden-angle steps): equal-area bands, no clustering at the poles. Used to place K
    flow-solver directions over the sphere of flight directions.
    """
    k = int(k)
    if k < 1:
        raise ValueError(f"k must be a positive integer, got {k}")
    i = np.arange(k) + 0.5
    z = 1.0 - 2.0 * i / k
    phi = np.pi * (1.0 + 5.0**0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def random_quaternions(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Uniformly distributed rotations (Haar measure on SO(3)) as unit quaternions.

    Normalised 4D standard normal vectors are uniform on S^3, and S^3 -> SO(3) is a
    measure-preserving double cover, so every orientation is equally likely (as the report
    samples initial orientations, section 5.1).

    Parameters
    ----------
    rng : numpy.random.Generator
    n : int or None
        Number of samples; None returns a single (4,) quaternion.

    Returns
    -------
    (n, 4) or (4,) float, ``[w, x, y, z]`` with w >= 0.
    """
    size = (1 if n is None else int(n), 4)
    q = rng.standard_normal(size)
    q = quat_normalize(q)
    return q[0] if n is None else q


def random_rotation_matrices(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Uniform random rotation matrices ``C`` (body to inertial); (n, 3, 3) or (3, 3)."""
    return quat_to_matrix(random_quaternions(rng, n))


def random_unit_vectors(rng: np.random.Generator, n: int | None = None) -> np.ndarray:
    """Unit vectors uniform on the sphere S^2; (n, 3) or (3,)."""
    size = (1 if n is None else int(n), 3)
    v = rng.standard_normal(size)
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v[0] if n is None else v
