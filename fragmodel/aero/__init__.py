"""Aerodynamic coefficient tables and providers (report sections 3.2, 4 and Appendix C.1).

* :class:`CoefficientTable` (``table``): the six coefficients over the whole sphere of flow
  directions and Mach; files (.npz + JSON, CSV); the compiled interpolation (``interp``).
* ``derived``: wind-axis coefficients, sphere-averaged, minimum and maximum drag.
* ``symmetry``: mirror planes and grid filling (eq. 3.5-3.8).
* ``newtonian``: the fast supersonic panel surrogate; ``build``: provider registry,
  :func:`build_table`, chunk plans and :func:`assemble_table`.
* ``analytic``: the analytic stand-ins for a table that the flight kernels also fly
  (:class:`ConstantDrag`, :class:`LinearCoefficients`, :class:`NoAero`).
* ``moments``: a table's moments moved to the fragment's centre of mass (:func:`table_for_fragment`).
"""

from fragmodel.aero.analytic import ConstantDrag, LinearCoefficients, NoAero
from fragmodel.aero.build import assemble_table, build_table, plan_table, providers, register_provider
from fragmodel.aero.moments import MomentCenterWarning, moments_about_center_of_mass, table_for_fragment
from fragmodel.aero.table import COEFFICIENT_NAMES, CoefficientTable, MachClampWarning, direction_grid

__all__ = ["CoefficientTable", "COEFFICIENT_NAMES", "MachClampWarning", "direction_grid", "build_table",
           "assemble_table", "plan_table", "providers", "register_provider", "moments_about_center_of_mass",
           "table_for_fragment", "MomentCenterWarning", "ConstantDrag", "LinearCoefficients", "NoAero"]
