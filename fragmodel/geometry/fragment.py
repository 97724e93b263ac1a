"""The ``Fragment``: a name, mass properties and (optionally) the surface mesh.

Also the two reference fragments of this project: the bundled example mesh
(:func:`example_fragment`) and the report's Table 5-1 mass properties
(:func:`report_table_5_1`).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from .mass import MassProperties, mass_properties
from .mesh import load_mesh, validate_mesh
from .plausibility import MATERIALS
from .units import to_kg, to_kg_m2

__all__ = [
    "Fragment",
    "example_fragment",
    "example_fragment_path",
    "report_table_5_1",
    "EXAMPLE_FRAGMENT_LENGTH_UNIT",
    "EXAMPLE_FRAGMENT_DENSITY_KG_M3",
    "STEEL_DENSITY_KG_M3",
]

STEEL_DENSITY_KG_M3 = MATERIALS["steel"]
#: the bundled STL's coordinates are millimetres
EXAMPLE_FRAGMENT_LENGTH_UNIT = "mm"
EXAMPLE_FRAGMENT_DENSITY_KG_M3 = STEEL_DENSITY_KG_M3


@dataclass(frozen=True, eq=False)
class Fragment:
    """A fragment: mass properties in body axes and, when known, its surface.

    Attributes
    ----------
    name : str
    mass : MassProperties
        SI; inertia about the centre of mass in the mesh's own axes (eq. 3.12 convention).
    density_kg_m3 : float or None
        Uniform density used for ``mass`` (None when the mass properties were given directly).
    mesh : trimesh.Trimesh or None
        Closed surface in metres, in its own axes (not translated to the centre of mass).
    repairs : tuple of str
        Repairs made when the mesh was loaded.
    """

    name: str
    mass: MassProperties
    density_kg_m3: float | None = None
    mesh: trimesh.Trimesh | None = None
    repairs: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self):
        if not isinstance(self.mass, MassProperties):
            raise ValueError(f"mass must be a MassProperties, got {type(self.mass).__name__}")
        object.__setattr__(self, "repairs", tuple(str(r) for r in self.repairs))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, density_kg_m3: float, name: str = "fragment",
                  repairs: tuple[str, ...] = ()) -> Fragment:
        """Fragment of a mesh in metres with uniform density (kg/m^3).

        The mesh is validated (and repaired, repairs recorded) exactly as a loaded file is.
        """
        fixed, made = validate_mesh(mesh, name)
        return cls(name=name, mass=mass_properties(fixed, density_kg_m3),
                   density_kg_m3=float(density_kg_m3), mesh=fixed, repairs=tuple(repairs) + tuple(made))

    @classmethod
    def from_mesh_file(cls, path: str | os.PathLike, length_unit: str, density_kg_m3: float,
                       name: str | None = None) -> Fragment:
        """Load, validate and repair a mesh file (see :func:`load_mesh`) and compute its mass
        properties with uniform density ``density_kg_m3`` (kg/m^3). ``name`` defaults to the
        file's stem."""
        loaded = load_mesh(path, length_unit)
        return cls(name=name or Path(path).stem, mass=mass_properties(loaded.mesh, density_kg_m3),
                   density_kg_m3=float(density_kg_m3), mesh=loaded.mesh, repairs=tuple(loaded.repairs))

    @classmethod
    def from_mass_properties(cls, mass_kg: float, inertia_kg_m2, center_of_mass_m=(0.0, 0.0, 0.0),
                             characteristic_length_m: float | None = None,
                             surface_area_m2: float | None = None, name: str = "fragment",
                             volume_m3: float | None = None) -> Fragment:
        """Fragment given by its mass properties alone (no mesh), SI units.

        Parameters
        ----------
        mass_kg : float
        inertia_kg_m2 : (3, 3) float
            About the centre of mass, body axes; off-diagonals hold ``-∫ρxy dV`` (eq. 3.12).
            Checked: symmetric, positive definite, triangle inequality.
        center_of_mass_m : (3,) float
        characteristic_length_m, surface_area_m2, volume_m3 : float or None
        """
        mp = MassProperties(mass_kg=mass_kg, center_of_mass_m=center_of_mass_m, inertia_kg_m2=inertia_kg_m2,
                            volume_m3=volume_m3, surface_area_m2=surface_area_m2,
                            characteristic_length_m=characteristic_length_m)
        return cls(name=name, mass=mp)

    @classmethod
    def from_units(cls, mass: float, mass_unit: str, moments, products, inertia_unit: str,
                   characteristic_length_m: float | None = None, name: str = "fragment") -> Fragment:
        """Fragment from a table of moments and products in the given units (e.g. g, g*cm^2).

        Parameters
        ----------
        mass : float, in ``mass_unit`` ("g" or "kg")
        moments : (3,) float
            ``I_xx, I_yy, I_zz`` in ``inertia_unit``.
        products : (3,) float
            ``I_xy, I_yz, I_xz`` in ``inertia_unit``, as *tensor entries* of eq. 3.12 (i.e.
            ``I_xy = -∫ρxy dV``).
        inertia_unit : str
            "g*cm^2" or "kg*m^2" (variants such as "g·cm^2" accepted).
        """
        mom = np.asarray(moments, dtype=float)
        prod = np.asarray(products, dtype=float)
        if mom.shape != (3,) or prod.shape != (3,):
            raise ValueError(f"moments and products must have shape (3,), got {mom.shape} and {prod.shape}")
        ixx, iyy, izz = to_kg_m2(mom, inertia_unit)
        ixy, iyz, ixz = to_kg_m2(prod, inertia_unit)
        tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        return cls.from_mass_properties(to_kg(mass, mass_unit), tensor,
                                        characteristic_length_m=characteristic_length_m, name=name)

    # ------------------------------------------------------------------ derived
    def body_mesh(self) -> trimesh.Trimesh:
        """Copy of the mesh translated so the centre of mass is the origin (body axes), metres."""
        if self.mesh is None:
            raise ValueError(f"fragment {self.name!r} has no mesh (defined by mass properties only)")
        m = self.mesh.copy()
        m.apply_translation(-self.mass.center_of_mass_m)
        return m

    def scaled(self, s: float) -> Fragment:
        """Geometrically similar fragment, lengths times ``s`` about the mesh origin (same density).

        Mass s^3, inertia s^5, area s^2, length s (the report's size study, section 5.4).
        """
        mesh = None
        if self.mesh is not None:
            mesh = self.mesh.copy()
            mesh.apply_scale(float(s))
        return Fragment(name=self.name, mass=self.mass.scaled(s), density_kg_m3=self.density_kg_m3,
                        mesh=mesh, repairs=self.repairs)

    def to_dict(self) -> dict:
        """JSON-ready summary: mass-property keys of the CLI plus name, density, watertight, repairs."""
        d = self.mass.to_dict()
        d.update(name=self.name, density_kg_m3=self.density_kg_m3,
                 watertight=None if self.mesh is None else bool(self.mesh.is_watertight),
                 repairs=list(self.repairs))
        return d


def example_fragment_path() -> Path:
    """Path of the bundled example fragment, ``fragmodel/data/example_fragment.stl``.

    Binary STL in **millimetres** (:data:`EXAMPLE_FRAGMENT_LENGTH_UNIT`); made once by
    ``synthetic_fragment(seed=EXAMPLE_SEED, ...)`` (see :mod:`fragmodel.geometry.shapes`).
    """
    # next to the package sources (shipped as package data); a plain path rather than
    # importlib.resources, which fails when an old editable install maps fragmodel as a
    # namespace package
    return Path(__file__).resolve().parent.parent / "data" / "example_fragment.stl"


@functools.lru_cache(maxsize=1)
def _example_fragment_cached() -> Fragment:
    return Fragment.from_mesh_file(example_fragment_path(), EXAMPLE_FRAGMENT_LENGTH_UNIT,
                                   EXAMPLE_FRAGMENT_DENSITY_KG_M3, name="example-fragment")


def example_fragment() -> Fragment:
    """The bundled example fragment, resembling the report's (section 5, Figure 2-1).

    Steel (7800 kg/m^3), characteristic length 4.4 cm, mass 45.0 g, irregular with no
    symmetry plane; its mesh axes are not principal axes, and its tensor in mesh axes is close
    to the report's Table 5-1 (I_xx, I_yy, I_zz = 26.0, 78.1, 56.7 g*cm^2; I_xy, I_yz, I_xz =
    3.65, 2.70, 10.8 g*cm^2). Read from :func:`example_fragment_path` (binary STL in
    **millimetres**), validated, once per process; each call returns its own copy of the mesh.
    """
    cached = _example_fragment_cached()
    assert cached.mesh is not None  # made from its mesh
    return dataclasses.replace(cached, mesh=cached.mesh.copy())


def report_table_5_1() -> Fragment:
    """The report's test fragment, defined by its mass properties (Table 5-1), in SI units.

    m = 45.0 g; I_xx 25.0, I_yy 79.2, I_zz 57.8, I_xy 3.74, I_yz 2.61, I_xz 11.5 g*cm^2;
    L = 4.4 cm (section 5); centre of mass at the body origin.

    The table's products are taken as the **tensor entries** of eq. 3.12, i.e.
    ``I_xy = -∫ρxy dV = +3.74 g*cm^2``: the table uses exactly the symbols ``I_xy, I_yz,
    I_xz`` that eq. 3.12 defines as the entries of the matrix (``[[I_xx, I_xy, I_xz], ...] =
    ∫ρ[[y²+z², -xy, -xz], ...]``), and the 6DOF code consumes that matrix. (CAD tools that
    print "products of inertia" often print ``+∫xy`` instead; the report gives no sign hint
    beyond eq. 3.12.) Both readings give valid tensors; the principal moments differ by <1%
    (80.0, 60.7, 21.2 vs 79.6, 61.3, 21.0 g*cm^2).
    """
    return Fragment.from_units(45.0, "g", (25.0, 79.2, 57.8), (3.74, 2.61, 11.5), "g*cm^2",
                               characteristic_length_m=0.044, name="report-table-5-1")
