"""Fragments: create from a mesh upload or from mass properties, list/filter, update, delete.

The science (mesh validation and repair, mass properties, the minimum-volume box) is
``fragmodel.geometry``'s; this module stores what it computes.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy import asc, desc, func, select
from sqlalchemy.orm import Session

from services.catalog.blobs.store import BlobStore
from services.catalog.db import add_unless_hashed
from services.catalog.errors import Conflict, Invalid, NotFound, TooLarge
from services.catalog.fragments.meshcount import count_faces
from services.catalog.fragments.models import (
    MAX_TAGS,
    NAME_MAX_LENGTH,
    TAG_MAX_LENGTH,
    TAG_PATTERN,
    Fragment,
    FragmentTag,
)
from services.catalog.hashing import input_hash

# fragmodel (geometry: trimesh and scipy; aero: numba; ensemble) is imported inside the functions that
# use it, not here: this module is loaded when every API and worker process starts, and module-level
# science imports measured +3.6 s to `fragcat serve` answering /health (10.3 s instead of 6.7 s) and
# an embedded restart resuming its batches after 18-21 s instead of < 15 s
# (tests/services/test_runner_scale.py). `fragcat --help` loads none of it either way.
if TYPE_CHECKING:  # annotations only
    import trimesh

    from fragmodel.geometry import Fragment as ScienceFragment
    from fragmodel.geometry import LoadedMesh, MassProperties

MESH_MEDIA_TYPES = {"stl": "model/stl", "obj": "model/obj", "ply": "application/ply"}
SORTABLE = ("id", "name", "mass_kg", "characteristic_length_m", "created_at", "density_kg_m3")
_TAG_RE = re.compile(TAG_PATTERN)


@dataclass(frozen=True)
class MeshUpload:
    """An uploaded mesh file: its bytes, original file name and coordinate unit."""

    data: bytes
    filename: str
    length_unit: str
    density_kg_m3: float
    name: str | None = None
    material: str | None = None
    tags: tuple[str, ...] = ()
    notes: str | None = None
    #: the explicit override of the plausibility check (fragmodel.geometry.plausibility)
    allow_implausible: bool = False


@dataclass(frozen=True)
class MassPropertiesInput:
    """A fragment given by its mass properties (SI)."""

    name: str
    mass_kg: float
    inertia_kg_m2: list
    center_of_mass_m: list
    characteristic_length_m: float | None = None
    surface_area_m2: float | None = None
    volume_m3: float | None = None
    density_kg_m3: float | None = None
    material: str | None = None
    tags: tuple[str, ...] = ()
    notes: str | None = None
    allow_implausible: bool = False


def _check_tags(tags: Iterable[str]) -> list[str]:
    out = sorted({t.strip() for t in tags if t and t.strip()})
    if len(out) > MAX_TAGS:
        raise Invalid(f"at most {MAX_TAGS} tags, got {len(out)}", field="tags")
    for t in out:
        if len(t) > TAG_MAX_LENGTH or not _TAG_RE.match(t):
            raise Invalid(
                f"tag {t[:80]!r} is not allowed: use 1-{TAG_MAX_LENGTH} letters, digits or _ . : + -",
                field="tags",
            )
    return out


def check_plausible(
    *,
    mass_kg: float | None = None,
    characteristic_length_m: float | None = None,
    density_kg_m3: float | None = None,
    material: str | None = None,
    length_unit: str | None = None,
    allow_implausible: bool = False,
    field: str | None = None,
) -> None:
    """:func:`fragmodel.geometry.plausibility.check_fragment` as :class:`Invalid` (HTTP 422) naming
    the input to fix (``field``, else the quantity the check names: ``length_unit``,
    ``density_kg_m3``, ``mass_kg`` or ``characteristic_length_m``), the message suggesting the
    likely unit and the ``allow_implausible`` override."""
    from fragmodel.geometry.plausibility import ImplausibleFragment, check_fragment

    try:
        check_fragment(
            mass_kg=mass_kg,
            characteristic_length_m=characteristic_length_m,
            density_kg_m3=density_kg_m3,
            material=material,
            length_unit=length_unit,
            allow_implausible=allow_implausible,
        )
    except ImplausibleFragment as exc:
        raise Invalid(str(exc), field=field or exc.field) from None


def check_face_count(data: bytes, ext: str, filename: str, max_faces: int | None) -> int:
    """The faces the mesh file declares (:func:`~services.catalog.fragments.meshcount.count_faces`),
    refused with :class:`TooLarge` (HTTP 413) above ``max_faces`` (``FRAGCAT_MAX_MESH_FACES``)."""
    n = count_faces(data, ext)
    if max_faces is not None and n > max_faces:
        raise TooLarge(
            f"{filename or 'mesh'}: {n:,} faces, more than the limit of {max_faces:,} "
            "(FRAGCAT_MAX_MESH_FACES); decimate the mesh (a fragment needs a few thousand faces "
            "at most for its mass properties and aerodynamics)",
            field="mesh",
        )
    return n


def _safe_filename(filename: str) -> str:
    base = Path(filename or "upload").name
    base = re.sub(r"[^A-Za-z0-9_.+-]", "_", base)[:200]
    return base or "upload"


def load_mesh_bytes(data: bytes, filename: str, length_unit: str) -> LoadedMesh:
    """Validate a mesh given as bytes with ``fragmodel.geometry.load_mesh``.

    Returns the ``LoadedMesh``; a refused mesh raises :class:`Invalid` with the geometry package's
    message, naming the uploaded file.
    """

    from fragmodel.geometry import MeshError, load_mesh_data

    safe = _safe_filename(filename)
    try:  # from memory: nothing of the upload is written to disk
        return load_mesh_data(data, filename or safe, length_unit)
    except MeshError as exc:
        raise Invalid(str(exc), field="mesh") from None


def _aspect_ratios(mesh: trimesh.Trimesh) -> tuple[float | None, float | None]:
    """Length/width and length/thickness of the minimum-volume box (fragmodel.geometry)."""

    from fragmodel.geometry.mass import min_volume_bounding_box

    ext = np.asarray(min_volume_bounding_box(np.asarray(mesh.vertices))[0], dtype=float)
    if ext.shape != (3,) or not np.all(ext > 0):
        return None, None
    return float(ext[0] / ext[1]), float(ext[0] / ext[2])


def _columns_from_mass(mp: MassProperties) -> dict[str, Any]:
    moments = np.asarray(mp.principal_moments_kg_m2, dtype=float)
    return {
        "mass_kg": mp.mass_kg,
        "volume_m3": mp.volume_m3,
        "surface_area_m2": mp.surface_area_m2,
        "characteristic_length_m": mp.characteristic_length_m,
        "center_of_mass_m": np.asarray(mp.center_of_mass_m, dtype=float).tolist(),
        "inertia_kg_m2": np.asarray(mp.inertia_kg_m2, dtype=float).tolist(),
        "principal_moment_1_kg_m2": float(moments[0]),
        "principal_moment_2_kg_m2": float(moments[1]),
        "principal_moment_3_kg_m2": float(moments[2]),
    }


def _check_density(density_kg_m3: float | None, *, required: bool) -> None:
    if density_kg_m3 is None:
        if required:
            raise Invalid("density_kg_m3 is required with a mesh upload", field="density_kg_m3")
        return
    if not (np.isfinite(density_kg_m3) and density_kg_m3 > 0):
        raise Invalid(
            f"density_kg_m3 must be a finite positive number, got {density_kg_m3}", field="density_kg_m3"
        )


def _existing(session: Session, digest: str) -> Fragment | None:
    return session.scalar(select(Fragment).where(Fragment.input_hash == digest))


def _insert(session: Session, fragment: Fragment, tags: list[str]) -> tuple[Fragment, bool]:
    """Insert the fragment and its tags, or return the row a concurrent identical submission
    created (:func:`services.catalog.db.add_unless_hashed`: the unique input hash decides, in a
    savepoint). The tags (already distinct, :func:`_check_tags`) go in only with a new row."""
    row, created = add_unless_hashed(session, fragment, Fragment)
    if not created:
        return row, False
    for t in tags:
        session.add(FragmentTag(fragment_id=row.id, tag=t))
    session.flush()
    session.refresh(row)
    return row, True


def create_from_mesh(
    *, session: Session, blobs: BlobStore, upload: MeshUpload, max_faces: int | None = None
) -> tuple[Fragment, bool]:
    """Create a fragment from a mesh upload; ``(fragment, created)``.

    The same bytes, length unit and density return the existing fragment (``created`` False).

    Order, so that a refusal costs little and leaves nothing behind: the cheap checks (density and
    its material, tags, format, unit, the face count against ``max_faces``), the lookup of an
    existing fragment, then the geometry (validation, mass properties, box) with NO transaction
    open when the session had none before this call (the API's: a long computation must not hold
    a snapshot and a pooled connection "idle in transaction"), the plausibility of the result, and
    only then the blob bytes and the rows. A refused or failed upload writes no blob.
    """

    from fragmodel.geometry import mass_properties
    from fragmodel.geometry.mesh import SUPPORTED_EXTENSIONS
    from fragmodel.geometry.units import LENGTH_UNITS

    _check_density(upload.density_kg_m3, required=True)
    # a density slip (7.8 for steel's 7800) is refused before any geometry runs
    check_plausible(
        density_kg_m3=upload.density_kg_m3,
        material=upload.material,
        allow_implausible=upload.allow_implausible,
    )
    if not upload.data:
        raise Invalid(f"{upload.filename or 'mesh'}: empty file", field="mesh")
    tags = _check_tags(upload.tags)
    ext = Path(upload.filename or "").suffix.lower().lstrip(".")
    if ext not in SUPPORTED_EXTENSIONS:
        shown = ("." + ext) if ext else "(no extension)"
        raise Invalid(
            f"{upload.filename}: unsupported mesh format {shown!r}; "
            f"use one of {', '.join('.' + e for e in SUPPORTED_EXTENSIONS)}",
            field="mesh",
        )
    mesh_sha = hashlib.sha256(upload.data).hexdigest()
    unit = (upload.length_unit or "").strip().lower()
    if unit not in LENGTH_UNITS:
        raise Invalid(
            f"unknown length unit {upload.length_unit!r}; use one of {', '.join(LENGTH_UNITS)}",
            field="length_unit",
        )
    check_face_count(upload.data, ext, upload.filename, max_faces)
    digest = input_hash(
        "fragment/mesh", {"mesh_sha256": mesh_sha, "length_unit": unit, "density_kg_m3": upload.density_kg_m3}
    )
    began = not session.in_transaction()
    existing = _existing(session, digest)
    if existing is not None:
        # the same answer as for a first submission: an implausible fragment stored with the
        # override is returned again only with the override
        check_plausible(
            mass_kg=existing.mass_kg,
            characteristic_length_m=existing.characteristic_length_m,
            length_unit=unit,
            allow_implausible=upload.allow_implausible,
        )
        return existing, False
    if began:  # end the lookup's read-only transaction: none is held while the geometry runs
        session.commit()
    loaded = load_mesh_bytes(upload.data, upload.filename, unit)
    try:
        mp = mass_properties(loaded.mesh, upload.density_kg_m3)
    except ValueError as exc:
        raise Invalid(f"{upload.filename}: {exc}", field="mesh") from None
    check_plausible(
        mass_kg=mp.mass_kg,
        characteristic_length_m=mp.characteristic_length_m,
        length_unit=unit,
        allow_implausible=upload.allow_implausible,
    )
    ar_w, ar_t = _aspect_ratios(loaded.mesh)
    sha = blobs.put(
        session=session, data=upload.data, media_type=MESH_MEDIA_TYPES.get(ext, "application/octet-stream")
    )
    name = (upload.name or Path(upload.filename or "fragment").stem or "fragment")[:NAME_MAX_LENGTH]
    row = Fragment(
        name=name,
        material=upload.material,
        density_kg_m3=float(upload.density_kg_m3),
        source="mesh",
        input_hash=digest,
        mesh_sha256=sha,
        mesh_length_unit=unit,
        mesh_filename=_safe_filename(upload.filename),
        repairs=list(loaded.repairs),
        aspect_ratio_length_width=ar_w,
        aspect_ratio_length_thickness=ar_t,
        notes=upload.notes,
        **_columns_from_mass(mp),
    )
    return _insert(session, row, tags)


def create_from_mass_properties(
    *, session: Session, fragment_in: MassPropertiesInput
) -> tuple[Fragment, bool]:
    """Create a fragment from given mass properties; ``(fragment, created)``."""

    from fragmodel.geometry import Fragment as ScienceFragment

    _check_density(fragment_in.density_kg_m3, required=False)
    tags = _check_tags(fragment_in.tags)
    check_plausible(
        mass_kg=fragment_in.mass_kg,
        characteristic_length_m=fragment_in.characteristic_length_m,
        density_kg_m3=fragment_in.density_kg_m3,
        material=fragment_in.material,
        allow_implausible=fragment_in.allow_implausible,
    )
    try:
        science = ScienceFragment.from_mass_properties(
            mass_kg=fragment_in.mass_kg,
            inertia_kg_m2=fragment_in.inertia_kg_m2,
            center_of_mass_m=fragment_in.center_of_mass_m,
            characteristic_length_m=fragment_in.characteristic_length_m,
            surface_area_m2=fragment_in.surface_area_m2,
            volume_m3=fragment_in.volume_m3,
            name=fragment_in.name,
        )
    except ValueError as exc:
        raise Invalid(str(exc), field="mass_properties") from None
    mp = science.mass
    if not all(
        np.all(np.isfinite(np.asarray(v, dtype=float))) for v in (mp.inertia_kg_m2, mp.center_of_mass_m)
    ):
        raise Invalid("the mass properties overflow to non-finite values", field="mass_properties")
    digest = input_hash(
        "fragment/mass_properties",
        {
            "mass_kg": mp.mass_kg,
            "inertia_kg_m2": mp.inertia_kg_m2,
            "center_of_mass_m": mp.center_of_mass_m,
            "characteristic_length_m": mp.characteristic_length_m,
            "surface_area_m2": mp.surface_area_m2,
            "volume_m3": mp.volume_m3,
            "density_kg_m3": fragment_in.density_kg_m3,
        },
    )
    existing = _existing(session, digest)
    if existing is not None:
        return existing, False
    row = Fragment(
        name=fragment_in.name[:NAME_MAX_LENGTH],
        material=fragment_in.material,
        density_kg_m3=fragment_in.density_kg_m3,
        source="mass_properties",
        input_hash=digest,
        repairs=[],
        notes=fragment_in.notes,
        **_columns_from_mass(mp),
    )
    return _insert(session, row, tags)


def get_fragment(*, session: Session, fragment_id: int) -> Fragment:
    fragment = session.get(Fragment, fragment_id)
    if fragment is None:
        raise NotFound(f"fragment {fragment_id} not found")
    return fragment


def list_fragments(
    *,
    session: Session,
    mass_min_kg: float | None = None,
    mass_max_kg: float | None = None,
    length_min_m: float | None = None,
    length_max_m: float | None = None,
    tag: str | None = None,
    material: str | None = None,
    name: str | None = None,
    sort: str = "id",
    offset: int = 0,
    limit: int = 50,
) -> tuple[list[Fragment], int]:
    """Filtered, sorted page of fragments and the total count of the filter.

    ``sort`` is a column of :data:`SORTABLE`, prefixed with ``-`` for descending order.
    """
    key = sort[1:] if sort.startswith("-") else sort
    if key not in SORTABLE:
        raise Invalid(
            f"cannot sort by {sort!r}; use one of {', '.join(SORTABLE)} (prefix - to reverse)", field="sort"
        )
    conditions = []
    if mass_min_kg is not None:
        conditions.append(Fragment.mass_kg >= mass_min_kg)
    if mass_max_kg is not None:
        conditions.append(Fragment.mass_kg <= mass_max_kg)
    if length_min_m is not None:
        conditions.append(Fragment.characteristic_length_m >= length_min_m)
    if length_max_m is not None:
        conditions.append(Fragment.characteristic_length_m <= length_max_m)
    if material is not None:
        conditions.append(func.lower(Fragment.material) == material.lower())
    if name:
        escaped = name.lower().replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
        conditions.append(func.lower(Fragment.name).like(f"%{escaped}%", escape="\\"))
    if tag is not None:
        conditions.append(Fragment.id.in_(select(FragmentTag.fragment_id).where(FragmentTag.tag == tag)))
    count = session.scalar(select(func.count()).select_from(Fragment).where(*conditions))
    column = getattr(Fragment, key)
    order = desc(column) if sort.startswith("-") else asc(column)
    rows = session.scalars(
        select(Fragment).where(*conditions).order_by(order, Fragment.id).offset(offset).limit(limit)
    )
    return list(rows), int(count or 0)


def update_fragment(
    *,
    session: Session,
    fragment: Fragment,
    name: str | None = None,
    material: str | None = None,
    notes: str | None = None,
    tags: list[str] | None = None,
    allow_implausible: bool = False,
) -> Fragment:
    """Change the descriptive fields (never the physics: that would be a new fragment).

    A new ``material`` must agree with the stored density (the materials table of
    :mod:`fragmodel.geometry.plausibility`) unless ``allow_implausible``."""
    if material is not None and material != fragment.material:
        check_plausible(
            density_kg_m3=fragment.density_kg_m3,
            material=material,
            allow_implausible=allow_implausible,
            field="material",
        )
    if name is not None:
        fragment.name = name[:NAME_MAX_LENGTH]
    if material is not None:
        fragment.material = material
    if notes is not None:
        fragment.notes = notes
    if tags is not None:
        new = _check_tags(tags)
        fragment.tags = [FragmentTag(tag=t) for t in new]
    session.flush()
    session.refresh(fragment)
    return fragment


def delete_fragment(*, session: Session, fragment: Fragment, force: bool = False) -> None:
    """Delete a fragment; refused (Conflict) while aero databases or ensembles use it, unless
    ``force`` (then they are deleted with it)."""
    from services.catalog.aero.models import AeroDatabase
    from services.catalog.ensembles.models import Ensemble

    # Lock the children first (the order job handlers use: parent row, then job row), so a delete
    # waits for a running batch or chunk to commit instead of deadlocking with it.
    aero_ids = session.scalars(
        select(AeroDatabase.id)
        .where(AeroDatabase.fragment_id == fragment.id)
        .order_by(AeroDatabase.id)
        .with_for_update()
    ).all()
    ens_ids = session.scalars(
        select(Ensemble.id).where(Ensemble.fragment_id == fragment.id).order_by(Ensemble.id).with_for_update()
    ).all()
    n_aero, n_ens = len(aero_ids), len(ens_ids)
    if (n_aero or n_ens) and not force:
        raise Conflict(
            f"fragment {fragment.id} is used by {n_aero} aero database(s) and {n_ens} "
            "ensemble(s); delete those first (DELETE /ensembles/{id}, DELETE "
            f"/fragments/{fragment.id}/aero-databases/{{id}}) or pass force=true"
        )
    session.delete(fragment)
    session.flush()


def science_fragment(*, fragment: Fragment, blobs: BlobStore | None, mesh: bool = True) -> ScienceFragment:
    """The science fragment (``fragmodel.geometry.Fragment``) of a stored fragment row (mesh
    re-validated from its blob).

    ``mesh=False`` gives the stored mass properties only (no blob read, no mesh validation): enough
    for what does not need the surface, e.g. the canonical form of an ensemble spec.
    """

    from fragmodel.geometry import Fragment as ScienceFragment

    if fragment.source == "mesh" and mesh:
        sha, unit, density = fragment.mesh_sha256, fragment.mesh_length_unit, fragment.density_kg_m3
        if blobs is None or sha is None or unit is None or density is None:
            raise RuntimeError(
                f"fragment {fragment.id}: a mesh fragment needs the blob store and its stored mesh, "
                "length unit and density (or mesh=False for its mass properties)"
            )
        loaded = load_mesh_bytes(blobs.get(sha), fragment.mesh_filename or "mesh.stl", unit)
        return ScienceFragment.from_mesh(
            loaded.mesh, density, name=fragment.name, repairs=tuple(loaded.repairs)
        )
    return ScienceFragment.from_mass_properties(
        mass_kg=fragment.mass_kg,
        inertia_kg_m2=fragment.inertia_kg_m2,
        center_of_mass_m=fragment.center_of_mass_m,
        characteristic_length_m=fragment.characteristic_length_m,
        surface_area_m2=fragment.surface_area_m2,
        volume_m3=fragment.volume_m3,
        name=fragment.name,
    )
