"""Moments of a coefficient table about the fragment's centre of mass.

The flight integrates moments about the centre of mass (eq. 3.11 of the report), so a table whose
moments are about another point (a CSV from another solver, ``moment_center_m`` in the mesh's
axes) must be transferred before it is flown: ``M_cm = M_P + (r_P - r_cm) x F``. This is a
property of the table and the fragment together, so it lives here and every path that flies a
table calls :func:`table_for_fragment` (``fragmodel fly``/``study`` and the catalogue's import and
ensembles alike); computed tables are already about the centre of mass (a no-op for them).

A CSV without a ``# moment_center_m`` line means the mesh origin (0, 0, 0): the reader records
``flags["moment_center_defaulted"]``, and :func:`table_for_fragment` warns
(:class:`MomentCenterWarning`) when that origin is not the fragment's centre of mass.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

__all__ = ["moments_about_center_of_mass", "table_for_fragment", "moment_center_offset_m",
           "MomentCenterWarning", "MOMENT_CENTER_RTOL"]

#: A table's moment centre closer than this to the centre of mass (relative to L_r) is taken as
#: the centre of mass (rounding of a table written for this fragment).
MOMENT_CENTER_RTOL = 1e-9


class MomentCenterWarning(UserWarning):
    """A table's moment centre was not given (the mesh origin was assumed) and is not the centre
    of mass: its moments were transferred on that assumption."""


def moments_about_center_of_mass(table, center_of_mass_m):
    """The table with its moment coefficients taken about the centre of mass.

    A table whose ``moment_center_m`` (in the mesh's axes) is another point P gives
    ``C_M,cm = C_M,P + ((r_P - r_cm) / L_r) x C_F``; the rate derivatives transfer the same way
    (the relation is linear). Returns ``table`` itself when the points agree to
    ``MOMENT_CENTER_RTOL * L_r``; otherwise a copy with ``moment_center_m`` = the centre of mass
    and ``flags["moments_transferred_from_m"]`` = the old centre.

    Parameters
    ----------
    table : CoefficientTable
    center_of_mass_m : (3,) float, m, in the same (mesh) axes as ``table.moment_center_m``
    """
    com = np.asarray(center_of_mass_m, dtype=float).reshape(-1)
    if com.shape != (3,) or not np.all(np.isfinite(com)):
        raise ValueError(f"center_of_mass_m must be 3 finite numbers, got {center_of_mass_m!r}")
    arm = (np.asarray(table.moment_center_m, dtype=float) - com) / table.reference_length_m
    if np.max(np.abs(arm)) <= MOMENT_CENTER_RTOL:
        return table
    coef = table.coefficients.copy()
    coef[..., 3:6] += np.cross(arm, coef[..., 0:3])
    damping = None
    if table.damping is not None:
        damping = table.damping.copy()
        # (..., 6, 3): rows are coefficients, columns the body rates p, q, r
        damping[..., 3:6, :] += np.cross(arm, damping[..., 0:3, :], axisa=-1, axisb=-2, axisc=-2)
    flags = dict(table.flags)
    flags["moments_transferred_from_m"] = [float(x) for x in table.moment_center_m]
    return dataclasses.replace(table, coefficients=coef, damping=damping, moment_center_m=com.copy(),
                               flags=flags)


def moment_center_offset_m(table, center_of_mass_m) -> float:
    """Distance (m) from the table's moment centre to the centre of mass."""
    return float(np.linalg.norm(np.asarray(table.moment_center_m, dtype=float)
                                - np.asarray(center_of_mass_m, dtype=float)))


def table_for_fragment(table, fragment, *, warn: bool = True):
    """The table as the fragment flies it: moments about ``fragment``'s centre of mass.

    Parameters
    ----------
    table : CoefficientTable
    fragment : fragmodel.geometry.Fragment (its ``mass.center_of_mass_m``, mesh axes)
    warn : issue a :class:`MomentCenterWarning` when the table's moment centre was defaulted to
        the mesh origin (a CSV without a moment-centre line) and that is not the centre of mass
    """
    com = np.asarray(fragment.mass.center_of_mass_m, dtype=float)
    moved = moments_about_center_of_mass(table, com)
    if warn and moved is not table and table.flags.get("moment_center_defaulted"):
        warnings.warn(
            "the coefficient table gives no moment centre ('# moment_center_m' line), so its moments "
            f"are taken about the mesh origin, {moment_center_offset_m(table, com):.4g} m from the "
            f"fragment's centre of mass {np.round(com, 9).tolist()} m; they were transferred to the "
            "centre of mass on that assumption (add the line if the solver used another point)",
            MomentCenterWarning,
            stacklevel=2,
        )
    return moved
