"""Fragment geometry: meshes, validation and repair, mass properties, shapes.

Everything is SI inside (metres, kilograms, kg*m^2); units are stated only at the edges
(``load_mesh(path, length_unit)``, :mod:`fragmodel.geometry.units`).

Public names
------------
MeshError, LoadedMesh, load_mesh, validate_mesh
    Reading STL/OBJ/PLY, safe repairs (reported), refusals with a clear message.
MassProperties, mass_properties, principal_axes, characteristic_length, min_volume_bounding_box
    Uniform-density mass properties; inertia about the centre of mass in mesh axes with the
    report's sign convention (eq. 3.12: off-diagonals hold ``-∫ρxy dV``).
Fragment, example_fragment, example_fragment_path, report_table_5_1
    A fragment (name, mass properties, optional mesh); the bundled example fragment
    (``fragmodel/data/example_fragment.stl``, binary STL in millimetres, steel) and the
    report's Table 5-1 fragment.
GeometryTolerances, DEFAULT_TOLERANCES
    Every validation threshold, documented in one place.
shapes
    sphere, box, cube, cylinder, plate with analytic mass properties, synthetic_fragment.
"""

from . import shapes, units
from .fragment import (
    EXAMPLE_FRAGMENT_DENSITY_KG_M3,
    EXAMPLE_FRAGMENT_LENGTH_UNIT,
    STEEL_DENSITY_KG_M3,
    Fragment,
    example_fragment,
    example_fragment_path,
    report_table_5_1,
)
from .mass import (
    MassProperties,
    characteristic_length,
    check_inertia_tensor,
    mass_properties,
    min_volume_bounding_box,
    principal_axes,
)
from .mesh import SUPPORTED_EXTENSIONS, LoadedMesh, MeshError, load_mesh, load_mesh_data, validate_mesh
from .shapes import synthetic_fragment
from .tolerances import DEFAULT_TOLERANCES, GeometryTolerances

__all__ = [
    "MeshError",
    "LoadedMesh",
    "load_mesh",
    "load_mesh_data",
    "validate_mesh",
    "SUPPORTED_EXTENSIONS",
    "MassProperties",
    "mass_properties",
    "principal_axes",
    "characteristic_length",
    "min_volume_bounding_box",
    "check_inertia_tensor",
    "Fragment",
    "example_fragment",
    "example_fragment_path",
    "report_table_5_1",
    "EXAMPLE_FRAGMENT_LENGTH_UNIT",
    "EXAMPLE_FRAGMENT_DENSITY_KG_M3",
    "STEEL_DENSITY_KG_M3",
    "GeometryTolerances",
    "DEFAULT_TOLERANCES",
    "shapes",
    "units",
    "synthetic_fragment",
]
