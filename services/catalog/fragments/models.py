"""Fragments: a mesh (blob) or directly given mass properties, with filterable mass columns."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import JSON, CheckConstraint, Float, ForeignKey, String, Text, func
from sqlalchemy.orm import Mapped, mapped_column, relationship

from services.catalog.db import Base, UTCDateTime

#: Limits of a fragment's descriptive fields: the one definition used by the columns below, the JSON
#: body (``FragmentCreate``, ``FragmentUpdate``), the multipart upload form and the service's checks.
NAME_MAX_LENGTH = 200
MATERIAL_MAX_LENGTH = 100
TAG_MAX_LENGTH = 64
TAG_PATTERN = r"^[A-Za-z0-9_.:+-]+$"
MAX_TAGS = 50
NOTES_MAX_LENGTH = 10_000


class Fragment(Base):
    """One catalogued fragment.

    ``source`` is ``mesh`` (``mesh_sha256`` names the uploaded file's blob, ``mesh_length_unit``
    the unit its coordinates were given in) or ``mass_properties`` (no mesh). ``input_hash`` is the
    canonical hash of what defines the fragment physically (mesh hash and unit, density, or the
    given mass properties): submitting it again returns this row.
    """

    __tablename__ = "fragments"
    __table_args__ = (
        CheckConstraint("source IN ('mesh', 'mass_properties')", name="source"),
        CheckConstraint("mass_kg > 0", name="mass_positive"),
        CheckConstraint("density_kg_m3 IS NULL OR density_kg_m3 > 0", name="density_positive"),
        {"sqlite_autoincrement": True},  # ids are never reused (migration 0002)
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(NAME_MAX_LENGTH), index=True)
    material: Mapped[str | None] = mapped_column(String(MATERIAL_MAX_LENGTH), index=True)
    density_kg_m3: Mapped[float | None] = mapped_column(Float)
    source: Mapped[str] = mapped_column(String(20))
    input_hash: Mapped[str] = mapped_column(String(64), unique=True)
    mesh_sha256: Mapped[str | None] = mapped_column(ForeignKey("blobs.sha256"))
    mesh_length_unit: Mapped[str | None] = mapped_column(String(8))
    mesh_filename: Mapped[str | None] = mapped_column(String(255))
    repairs: Mapped[list] = mapped_column(JSON, default=list)
    mass_kg: Mapped[float] = mapped_column(Float, index=True)
    volume_m3: Mapped[float | None] = mapped_column(Float)
    surface_area_m2: Mapped[float | None] = mapped_column(Float)
    characteristic_length_m: Mapped[float | None] = mapped_column(Float, index=True)
    center_of_mass_m: Mapped[list] = mapped_column(JSON)  # 3 floats, mesh axes
    inertia_kg_m2: Mapped[list] = mapped_column(JSON)  # 3x3 about the centre of mass, body axes
    principal_moment_1_kg_m2: Mapped[float] = mapped_column(Float)  # largest
    principal_moment_2_kg_m2: Mapped[float] = mapped_column(Float)
    principal_moment_3_kg_m2: Mapped[float] = mapped_column(Float)  # smallest
    aspect_ratio_length_width: Mapped[float | None] = mapped_column(Float)
    aspect_ratio_length_thickness: Mapped[float | None] = mapped_column(Float)
    notes: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime(), server_default=func.now(), index=True)
    #: the name of the API key that created it (None: stored before migration 0007)
    owner_key: Mapped[str | None] = mapped_column(String(100))

    tags: Mapped[list[FragmentTag]] = relationship(
        back_populates="fragment", cascade="all, delete-orphan", lazy="selectin", order_by="FragmentTag.tag"
    )


class FragmentTag(Base):
    __tablename__ = "fragment_tags"

    fragment_id: Mapped[int] = mapped_column(ForeignKey("fragments.id", ondelete="CASCADE"), primary_key=True)
    tag: Mapped[str] = mapped_column(String(TAG_MAX_LENGTH), primary_key=True, index=True)

    fragment: Mapped[Fragment] = relationship(back_populates="tags")
