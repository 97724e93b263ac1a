"""The rigid body of a flight: mass and inertia tensor about the centre of mass (SI)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fragmodel.aero.analytic import positive_number

__all__ = ["Body"]


@dataclass(frozen=True)
class Body:
    """Rigid body: mass and inertia tensor about the centre of mass in body axes.

    Attributes
    ----------
    mass_kg : float, kg
    inertia_kg_m2 : (3, 3) float, kg m^2, symmetric positive definite; off-diagonal entries are
        the tensor's (``-integral x y dm``, eq. 3.12), so body axes need not be principal.
    """

    mass_kg: float
    inertia_kg_m2: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_kg", positive_number(self.mass_kg, "mass_kg"))
        inertia = np.array(self.inertia_kg_m2, dtype=float)
        if inertia.shape != (3, 3):
            raise ValueError(f"inertia_kg_m2 must have shape (3, 3), got {inertia.shape}")
        if not np.all(np.isfinite(inertia)):
            raise ValueError("inertia_kg_m2 must be finite")
        scale = np.max(np.abs(inertia))
        if scale == 0 or not np.allclose(inertia, inertia.T, rtol=0, atol=1e-9 * scale):
            raise ValueError(f"inertia_kg_m2 must be a symmetric non-zero matrix, got {inertia.tolist()}")
        inertia = 0.5 * (inertia + inertia.T)
        moments = np.linalg.eigvalsh(inertia)
        if moments[0] <= 0:
            raise ValueError("inertia_kg_m2 must be positive definite "
                             f"(principal moments {moments.tolist()})")
        if moments[0] + moments[1] < moments[2] * (1 - 1e-9):
            raise ValueError("inertia_kg_m2 violates the triangle inequality of a rigid body "
                             f"(principal moments {moments.tolist()})")
        inertia.setflags(write=False)
        object.__setattr__(self, "inertia_kg_m2", inertia)

    @property
    def inverse_inertia(self) -> np.ndarray:
        """(3, 3) float, 1/(kg m^2)."""
        return np.linalg.inv(self.inertia_kg_m2)

    @classmethod
    def from_mass_properties(cls, mass) -> Body:
        """From a :class:`fragmodel.geometry.MassProperties` (or anything with ``mass_kg`` and
        ``inertia_kg_m2``)."""
        return cls(mass.mass_kg, mass.inertia_kg_m2)

    @classmethod
    def from_fragment(cls, fragment) -> Body:
        """From a :class:`fragmodel.geometry.Fragment`."""
        return cls.from_mass_properties(fragment.mass)

