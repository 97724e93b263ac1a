"""The OpenFOAM backend as a :class:`fragmodel.aero.build.Provider` (``method = "openfoam"``).

Not registered on import (importing this package must not change the provider registry);
whoever wires the method in calls :func:`register` once::

    from fragmodel.aero.openfoam.provider import register
    register()
    plan, body = plan_table(fragment, mach=[3.0], step_deg=22.5, method="openfoam",
                            options={"mesh": "coarse", "solver": {"max_wall_s": 1800}})

``compute`` runs the directions one after another in temporary directories (with the one
retry of :meth:`SolverSettings.safer`): fine for a handful of directions or a chunk job; the
catalogue's aero queue should rather run one orientation per job with
:func:`fragmodel.aero.openfoam.run_orientation_with_retry` on a stored mesh archive.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fragmodel.aero.openfoam.case import SolverSettings
from fragmodel.aero.openfoam.mesh import MeshSettings, mesh_fragment
from fragmodel.aero.openfoam.programs import missing_programs
from fragmodel.aero.openfoam.run import run_orientation_with_retry
from fragmodel.frames import alpha_beta_from_direction

__all__ = ["OpenFOAMOptions", "PreparedBody", "openfoam_provider", "register"]


@dataclass(frozen=True)
class OpenFOAMOptions:
    """``mesh``: a preset name or a :class:`MeshSettings` dict; ``solver``: :class:`SolverSettings` fields."""

    mesh: str | dict = "coarse"
    solver: dict = field(default_factory=dict)

    def mesh_settings(self) -> MeshSettings:
        if isinstance(self.mesh, str):
            return MeshSettings.preset(self.mesh)
        return MeshSettings(**self.mesh)

    def solver_settings(self) -> SolverSettings:
        return SolverSettings.from_dict(self.solver)

    def to_dict(self) -> dict:
        return {"mesh": self.mesh if isinstance(self.mesh, str) else dict(self.mesh),
                "solver": self.solver_settings().to_dict()}

    @classmethod
    def from_dict(cls, d) -> OpenFOAMOptions:
        if d is None:
            return cls()
        if isinstance(d, cls):
            return d
        unknown = sorted(set(d) - {"mesh", "solver"})
        if unknown:
            raise ValueError(f"unknown openfoam option(s) {unknown}; known: ['mesh', 'solver']")
        o = cls(mesh=d.get("mesh", "coarse"), solver=dict(d.get("solver") or {}))
        o.mesh_settings()  # validate now, not in the middle of a job
        o.solver_settings()
        return o


@dataclass
class PreparedBody:
    """A body and, once meshed, its mesh archive (meshing needs L_r, known at the first compute)."""

    body: object
    archives: dict = field(default_factory=dict)


def _compute(prepared: PreparedBody, directions, mach, reference_area_m2, reference_length_m,
             options: OpenFOAMOptions) -> np.ndarray:
    missing = missing_programs()
    if missing:
        raise RuntimeError(f"method 'openfoam' needs {', '.join(missing)}")
    key = (float(reference_length_m), repr(options.mesh))
    d = np.atleast_2d(np.asarray(directions, dtype=float))
    out = np.empty((d.shape[0], 6))
    with tempfile.TemporaryDirectory(prefix="fragmodel_openfoam_") as tmp:
        if key not in prepared.archives:
            prepared.archives[key] = mesh_fragment(prepared.body, reference_length_m,
                                                   options.mesh_settings(), Path(tmp) / "mesh")
        archive = prepared.archives[key]
        for i, di in enumerate(d):
            a, b = (math.degrees(float(x)) for x in alpha_beta_from_direction(di))
            r, _ = run_orientation_with_retry(archive, a, b, float(mach), reference_area_m2,
                                              reference_length_m, options.solver_settings(),
                                              Path(tmp) / f"o{i}")
            out[i] = r.coefficients
    return out


def openfoam_provider():
    """The Provider record (``min_mach`` 1.2 like the surrogate: below it the table builder's
    subsonic scaling applies; ``symmetric``: the physics is mirror-symmetric for a symmetric
    body, so section 3.2.3's reduction is used although the tetrahedral mesh itself is not
    exactly symmetric)."""
    from fragmodel.aero.build import Provider

    return Provider(name="openfoam", min_mach=1.2, compute=_compute, prepare=PreparedBody,
                    parse_options=OpenFOAMOptions.from_dict, compute_damping=None, symmetric=True)


def register() -> None:
    """Register ``method = "openfoam"`` with :func:`fragmodel.aero.build.register_provider`."""
    from fragmodel.aero.build import register_provider

    register_provider(openfoam_provider())
