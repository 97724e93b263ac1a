"""OpenFOAM flow-solver backend (``method = "openfoam"``): one rhoCentralFoam run per orientation.

Pipeline (report section 3.2 and Appendices A-B, with open tools):

1. :func:`mesh_fragment` once per fragment: gmsh tetrahedra (optional prism layers) between the
   body and a spherical far field of 4.5 L_r, converted by gmshToFoam, returned as a
   deterministic tar.gz of the polyMesh (a blob reused by every orientation and Mach number).
2. :func:`run_orientation` per (alpha, beta_E, Mach): :func:`write_case` (free stream rotated by
   eq. 3.1, never the mesh; gas of Table 3-1), rhoCentralFoam until the force coefficients
   settle, coefficients normalised exactly as :func:`fragmodel.aero.newtonian.compute_coefficients`.
   Failures raise :class:`CFDFailure`; :meth:`SolverSettings.safer` gives the one retry's settings.
3. :mod:`fragmodel.aero.correction` fits a correction of the Newtonian surrogate to the CFD
   directions and completes the table.

Pure science: no web, database or queue code; OpenFOAM programs are run as child processes.
:func:`missing_programs` names what is not installed.
"""

from fragmodel.aero.openfoam.case import FreeStream, SolverSettings, free_stream, write_case
from fragmodel.aero.openfoam.forces import parse_force_coeffs, parse_force_file, read_force_history
from fragmodel.aero.openfoam.mesh import MeshSettings, mesh_fragment, mesh_info
from fragmodel.aero.openfoam.programs import missing_programs
from fragmodel.aero.openfoam.run import (
           CFDFailure,
           OrientationResult,
           run_orientation,
           run_orientation_with_retry,
)

__all__ = ["missing_programs", "MeshSettings", "mesh_fragment", "mesh_info", "SolverSettings", "FreeStream",
           "free_stream", "write_case", "run_orientation", "run_orientation_with_retry", "OrientationResult",
           "CFDFailure", "parse_force_coeffs", "parse_force_file", "read_force_history"]
