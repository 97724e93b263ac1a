"""Analytic aerodynamic models, the stand-ins for a :class:`~fragmodel.aero.table.CoefficientTable`
that :func:`fragmodel.flight.fly_batch` also flies: :class:`ConstantDrag` (report Appendix C, the
1DOF model's drag), :class:`LinearCoefficients` (a smooth field with side forces and moments, for
verification) and :class:`NoAero` (vacuum: torque-free rotation, ballistic flight).

Plain frozen dataclasses in SI units; the flight kernels' arrays for them are built in
:mod:`fragmodel.flight.marshal`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ConstantDrag", "LinearCoefficients", "NoAero", "positive_number"]


def positive_number(value, name: str) -> float:
    """``value`` as a float if it is a positive finite number, else a ValueError naming ``name``
    (the check of every positive SI input of the flight models and configuration)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


@dataclass(frozen=True)
class ConstantDrag:
    """Orientation-independent drag (report Appendix C): ``F = -0.5 rho |u| C_D A u`` with
    ``u`` the velocity relative to the air; no side force, no moment.

    Attributes
    ----------
    cd : float, drag coefficient (>= 0)
    reference_area_m2 : float, m^2
    """

    cd: float
    reference_area_m2: float

    def __post_init__(self) -> None:
        cd = float(self.cd)
        if not (math.isfinite(cd) and cd >= 0):
            raise ValueError(f"cd must be a non-negative number, got {self.cd!r}")
        object.__setattr__(self, "cd", cd)
        object.__setattr__(self, "reference_area_m2",
                           positive_number(self.reference_area_m2, "reference_area_m2"))


@dataclass(frozen=True)
class LinearCoefficients:
    """Smooth analytic coefficient field, linear in the unit flight direction ``u`` (body axes):
    ``C_F = A u``, ``C_M = B u``. Used for verification: it has side forces and moments, is
    infinitely smooth (unlike an interpolated table) and rotates exactly (``A' = Q A Q^T``).
    The drag ``-u . C_F = -u^T A u`` is positive at every attitude when the symmetric part of
    ``A`` is negative definite.

    Attributes
    ----------
    force_matrix : (3, 3) float, A
    moment_matrix : (3, 3) float, B
    reference_area_m2 : float, m^2
    reference_length_m : float, m
    """

    force_matrix: np.ndarray
    moment_matrix: np.ndarray
    reference_area_m2: float
    reference_length_m: float

    def __post_init__(self) -> None:
        for name in ("force_matrix", "moment_matrix"):
            a = np.array(getattr(self, name), dtype=float)
            if a.shape != (3, 3) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be a finite (3, 3) matrix, got shape {a.shape}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "reference_area_m2",
                           positive_number(self.reference_area_m2, "reference_area_m2"))
        object.__setattr__(self, "reference_length_m",
                           positive_number(self.reference_length_m, "reference_length_m"))

    def evaluate(self, directions) -> np.ndarray:
        """Coefficients (n, 6) at body-axis flight directions (n, 3) (any length > 0)."""
        d = np.atleast_2d(np.asarray(directions, dtype=float))
        if d.ndim != 2 or d.shape[1] != 3:
            raise ValueError(f"directions must have shape (n, 3), got {d.shape}")
        u = d / np.linalg.norm(d, axis=1, keepdims=True)
        return np.concatenate([u @ self.force_matrix.T, u @ self.moment_matrix.T], axis=1)


@dataclass(frozen=True)
class NoAero:
    """No aerodynamic loads (torque-free rotation, ballistic flight in vacuum)."""

