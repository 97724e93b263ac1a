"""The 13-float state vector of a fragment and the stop reasons, named in one place.

State layout (SI, report eq. 3.9-3.17)::

    [ x, y, z,            position of the centre of mass, inertial axes, m
      vx, vy, vz,         velocity, inertial axes, m/s
      qw, qx, qy, qz,     attitude quaternion body -> inertial (frames.py convention)
      p, q, r ]           angular velocity, body axes, rad/s

The attitude is a unit quaternion rather than the report's 9-component rotation matrix
(eq. 3.16): four states instead of nine, and re-normalisation after each step is one exact,
cheap division that keeps the attitude on SO(3), whereas a drifting matrix needs a
re-orthonormalisation (polar decomposition or Gram-Schmidt) that is costlier and biased.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "STATE_SIZE",
    "POSITION",
    "VELOCITY",
    "QUATERNION",
    "OMEGA",
    "IX", "IY", "IZ", "IVX", "IVY", "IVZ", "IQW", "IQX", "IQY", "IQZ", "IP", "IQ", "IR",
    "STATE_GROUPS",
    "STOP_REASONS",
    "InitialState",
    "pack_states",
]

STATE_SIZE = 13
IX, IY, IZ = 0, 1, 2
IVX, IVY, IVZ = 3, 4, 5
IQW, IQX, IQY, IQZ = 6, 7, 8, 9
IP, IQ, IR = 10, 11, 12

POSITION = slice(IX, IZ + 1)
VELOCITY = slice(IVX, IVZ + 1)
QUATERNION = slice(IQW, IQZ + 1)
OMEGA = slice(IP, IR + 1)
# The four groups by name (SI unit in the name): per-group integrator tolerances use these keys.
STATE_GROUPS = {"position_m": POSITION, "velocity_m_s": VELOCITY, "quaternion": QUATERNION,
                "omega_rad_s": OMEGA}

# Stop reason codes written by the kernels (index into STOP_REASONS).
RUNNING = 0
STOP_HORIZONTAL_SPEED = 1
STOP_SPEED = 2
STOP_DISTANCE = 3
STOP_GROUND = 4
STOP_TIME = 5
STOP_MAX_STEPS = 6
STOP_FAILED = 7
STOP_REASONS = ("running", "horizontal_speed", "speed", "distance", "ground", "time",
                "max_steps", "failed")


@dataclass(frozen=True)
class InitialState:
    """Initial state of one trajectory.

    Attributes
    ----------
    position_m : (3,) float, inertial axes, m (the report recommends the origin)
    velocity_m_s : (3,) float, inertial axes, m/s
    quaternion : (4,) float, ``[w, x, y, z]`` body -> inertial (normalised here)
    omega_body_rad_s : (3,) float, body axes, rad/s
    """

    position_m: np.ndarray | tuple[float, ...] = (0.0, 0.0, 0.0)
    velocity_m_s: np.ndarray | tuple[float, ...] = (0.0, 0.0, 0.0)
    quaternion: np.ndarray | tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)
    omega_body_rad_s: np.ndarray | tuple[float, ...] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name, n in (("position_m", 3), ("velocity_m_s", 3), ("quaternion", 4),
                        ("omega_body_rad_s", 3)):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n,):
                raise ValueError(f"initial {name} must have shape ({n},), got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"initial {name} must be finite, got {a.tolist()}")
            if name == "quaternion":
                nq = np.linalg.norm(a)
                if nq == 0:
                    raise ValueError("initial quaternion must be non-zero")
                a = a / nq
            object.__setattr__(self, name, a)

    def to_array(self) -> np.ndarray:
        """The (13,) state vector."""
        y = np.empty(STATE_SIZE)
        y[POSITION] = self.position_m
        y[VELOCITY] = self.velocity_m_s
        y[QUATERNION] = self.quaternion
        y[OMEGA] = self.omega_body_rad_s
        return y

    @classmethod
    def from_array(cls, y) -> InitialState:
        y = np.asarray(y, dtype=float)
        if y.shape != (STATE_SIZE,):
            raise ValueError(f"state must have shape ({STATE_SIZE},), got {y.shape}")
        return cls(y[POSITION], y[VELOCITY], y[QUATERNION], y[OMEGA])


def pack_states(initial_states) -> np.ndarray:
    """Validate and copy (n, 13) initial states; quaternions normalised.

    Raises ValueError naming the first bad row.
    """
    y = np.array(initial_states, dtype=float, copy=True)
    if y.ndim == 1 and y.shape[0] == STATE_SIZE:
        y = y[None, :]
    if y.ndim != 2 or y.shape[1] != STATE_SIZE:
        raise ValueError(f"initial_states must have shape (n, {STATE_SIZE}) "
                         f"[position(3), velocity(3), quaternion(4), omega(3)], got {y.shape}")
    bad = ~np.all(np.isfinite(y), axis=1)
    if np.any(bad):
        raise ValueError(f"initial_states row {int(np.argmax(bad))} is not finite")
    nq = np.linalg.norm(y[:, QUATERNION], axis=1)
    if np.any(nq == 0):
        raise ValueError(f"initial_states row {int(np.argmax(nq == 0))} has a zero quaternion")
    y[:, QUATERNION] /= nq[:, None]
    return y
