"""Fragment schemas: FragmentCreate (JSON mass properties), FragmentUpload (the text fields of the
multipart mesh upload), FragmentUpdate, FragmentPublic, FragmentsPublic.

The descriptive fields (name, material, tags, notes) have ONE definition, the annotated types below
built from the limits of :mod:`services.catalog.fragments.models` (the columns' lengths), used by the
JSON body, the multipart form (validated as :class:`FragmentUpload`) and its OpenAPI schema alike.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from services.catalog.fragments.models import (
    MATERIAL_MAX_LENGTH,
    MAX_TAGS,
    NAME_MAX_LENGTH,
    NOTES_MAX_LENGTH,
    TAG_MAX_LENGTH,
    TAG_PATTERN,
)

Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=NAME_MAX_LENGTH)]
Tag = Annotated[
    str,
    StringConstraints(strip_whitespace=True, min_length=1, max_length=TAG_MAX_LENGTH, pattern=TAG_PATTERN),
]
Material = Annotated[str, StringConstraints(max_length=MATERIAL_MAX_LENGTH)]
Tags = Annotated[list[Tag], Field(max_length=MAX_TAGS)]
Notes = Annotated[str, StringConstraints(max_length=NOTES_MAX_LENGTH)]
AllowImplausible = Annotated[
    bool,
    Field(
        description="explicit override of the plausibility check: without it a fragment outside "
        "1 mg..1 t, 0.1 mm..5 m, 500..25,000 kg/m^3, or whose density does not match its named "
        "material (steel 7800 kg/m^3, ...), is refused with 422 naming the field and the likely "
        "unit slip (a mm mesh sent as m, g/cm^3 typed as kg/m^3)"
    ),
]
LENGTH_UNITS = ("m", "cm", "mm", "in")
#: Domain bounds, far beyond any fragment (grams to tonnes, millimetres to kilometres), that keep
#: the arithmetic finite (squares and sums of 1e308 overflow).
Positive = Annotated[float, Field(gt=0, le=1e12, allow_inf_nan=False)]
Finite = Annotated[float, Field(ge=-1e12, le=1e12, allow_inf_nan=False)]


class FragmentCreate(BaseModel):
    """A fragment given by its mass properties (SI units), sent as JSON to ``POST /fragments``."""

    model_config = ConfigDict(extra="forbid")

    name: Name
    mass_kg: Positive
    inertia_kg_m2: Annotated[
        list[Annotated[list[Finite], Field(min_length=3, max_length=3)]],
        Field(
            min_length=3,
            max_length=3,
            description="3x3 about the centre of mass, body axes, kg m^2; "
            "off-diagonals hold -integral(rho x y dV) (report eq. 3.12)",
        ),
    ]
    center_of_mass_m: Annotated[list[Finite], Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    characteristic_length_m: Positive | None = None
    surface_area_m2: Positive | None = None
    volume_m3: Positive | None = None
    density_kg_m3: Positive | None = None
    material: Material | None = None
    tags: Tags = []
    notes: Notes | None = None
    allow_implausible: AllowImplausible = False


class FragmentUpload(BaseModel):
    """The text fields of the multipart mesh upload (``POST /fragments:upload``; the ``mesh`` file
    is the form's other part). ``tags`` arrive comma-separated and are validated as a list."""

    model_config = ConfigDict(extra="ignore")

    length_unit: Annotated[str, StringConstraints(strip_whitespace=True, to_lower=True, max_length=8)]
    density_kg_m3: Positive
    name: Name | None = None
    material: Material | None = None
    tags: Tags = []
    notes: Notes | None = None
    allow_implausible: AllowImplausible = False


def upload_form_schema() -> dict[str, Any]:
    """The OpenAPI schema of the multipart upload form, from the same limits as :class:`FragmentUpload`."""
    return {
        "type": "object",
        "required": ["mesh", "length_unit", "density_kg_m3"],
        "properties": {
            "mesh": {
                "type": "string",
                "format": "binary",
                "description": "STL (binary or ASCII), OBJ or PLY surface; closed, one body; at most "
                "FRAGCAT_MAX_MESH_FACES faces (default 200,000; 413 above)",
            },
            "length_unit": {
                "type": "string",
                "enum": list(LENGTH_UNITS),
                "description": "unit of the file's coordinates",
            },
            "density_kg_m3": {
                "type": "number",
                "exclusiveMinimum": 0,
                "description": "uniform density, kg/m^3 (steel 7800, not 7.8)",
            },
            "name": {"type": "string", "maxLength": NAME_MAX_LENGTH},
            "material": {"type": "string", "maxLength": MATERIAL_MAX_LENGTH},
            "tags": {
                "type": "string",
                "maxLength": MAX_TAGS * (TAG_MAX_LENGTH + 1),
                "description": f"comma-separated tags: at most {MAX_TAGS}, each 1-{TAG_MAX_LENGTH} "
                "letters, digits or _ . : + -",
            },
            "notes": {"type": "string", "maxLength": NOTES_MAX_LENGTH},
            "allow_implausible": {
                "type": "boolean",
                "default": False,
                "description": FragmentUpload.model_fields["allow_implausible"].description,
            },
        },
    }


class FragmentUpdate(BaseModel):
    """Descriptive fields only; the physics of a fragment never changes (upload a new one)."""

    model_config = ConfigDict(extra="forbid")

    name: Name | None = None
    material: Material | None = None
    tags: Tags | None = None
    notes: Notes | None = None
    allow_implausible: Annotated[
        bool, Field(description="accept a material whose table density does not match the stored density")
    ] = False


class FragmentPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    material: str | None
    tags: list[str]
    source: str = Field(description="mesh or mass_properties")
    density_kg_m3: float | None
    mesh_sha256: str | None
    mesh_length_unit: str | None
    mesh_filename: str | None
    mesh_url: str | None
    repairs: list[str]
    mass_kg: float
    volume_m3: float | None
    surface_area_m2: float | None
    characteristic_length_m: float | None
    center_of_mass_m: list[float]
    inertia_kg_m2: list[list[float]]
    principal_moments_kg_m2: list[float]
    aspect_ratio_length_width: float | None
    aspect_ratio_length_thickness: float | None
    notes: str | None
    input_hash: str
    created_at: datetime

    @classmethod
    def of(cls, row) -> FragmentPublic:
        return cls(
            id=row.id,
            name=row.name,
            material=row.material,
            tags=[t.tag for t in row.tags],
            source=row.source,
            density_kg_m3=row.density_kg_m3,
            mesh_sha256=row.mesh_sha256,
            mesh_length_unit=row.mesh_length_unit,
            mesh_filename=row.mesh_filename,
            mesh_url=f"/fragments/{row.id}/mesh" if row.mesh_sha256 else None,
            repairs=list(row.repairs or []),
            mass_kg=row.mass_kg,
            volume_m3=row.volume_m3,
            surface_area_m2=row.surface_area_m2,
            characteristic_length_m=row.characteristic_length_m,
            center_of_mass_m=row.center_of_mass_m,
            inertia_kg_m2=row.inertia_kg_m2,
            principal_moments_kg_m2=[
                row.principal_moment_1_kg_m2,
                row.principal_moment_2_kg_m2,
                row.principal_moment_3_kg_m2,
            ],
            aspect_ratio_length_width=row.aspect_ratio_length_width,
            aspect_ratio_length_thickness=row.aspect_ratio_length_thickness,
            notes=row.notes,
            input_hash=row.input_hash,
            created_at=row.created_at,
        )


class FragmentsPublic(BaseModel):
    data: list[FragmentPublic]
    count: int = Field(description="rows matching the filters (all pages)")
    offset: int
    limit: int
