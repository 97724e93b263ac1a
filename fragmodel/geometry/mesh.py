"""Loading, validating and safely repairing fragment surface meshes.

A fragment surface must be a single closed (watertight), consistently wound, outward-oriented
triangle mesh with positive volume: only then are the divergence-theorem mass properties of
:mod:`fragmodel.geometry.mass` meaningful (they are garbage for an open surface).

Safe repairs (made and reported, one string each): merging duplicate vertices (indexed formats;
STL stores no connectivity, so merging its per-triangle corner copies is the format, not a
defect, and is not reported), dropping degenerate and duplicate faces and unreferenced
vertices, making the winding consistent, and inverting a mesh whose normals all point inward.

Refused with :class:`MeshError` (a ``ValueError``) naming the file and the defect: missing,
empty or unreadable files, unsupported extensions, files that hold no triangles (text, garbage
bytes, point clouds), non-finite, absurdly large or vanishingly small coordinates (a corrupt
file or a wrong unit), face indices out of range, holes or non-manifold edges (not
watertight), more than one body, zero volume, and an unknown length unit.

Not checked: self-intersections (an expensive test; a self-intersecting closed surface is
accepted and its mass properties are those of the signed volume).
"""

from __future__ import annotations

import io
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np
import trimesh

from .tolerances import DEFAULT_TOLERANCES, GeometryTolerances
from .units import LENGTH_UNITS, length_factor

__all__ = ["MeshError", "LoadedMesh", "load_mesh", "validate_mesh", "SUPPORTED_EXTENSIONS"]

SUPPORTED_EXTENSIONS = ("stl", "obj", "ply")


class MeshError(ValueError):
    """A refused mesh; the message names the file (or source) and what is wrong."""


@dataclass
class LoadedMesh:
    """A validated mesh read from a file.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Closed, outward-oriented surface in metres, in the file's own axes.
    repairs : list of str
        One human-readable line per repair made (empty if none).
    source : str
        The file the mesh came from.
    """

    mesh: trimesh.Trimesh
    repairs: list[str] = field(default_factory=list)
    source: str = ""


def _read_trimesh(fh: BinaryIO, ext: str, src: str) -> trimesh.Trimesh:
    """Read an open binary file with trimesh and return one Trimesh, or raise MeshError."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # parsers warn on odd bytes; we report our own error
            loaded = trimesh.load(fh, file_type=ext, process=False)
    except MeshError:
        raise
    except Exception as exc:  # trimesh raises many kinds (ValueError, KeyError, struct.error...)
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise MeshError(f"{src}: cannot be read as {ext.upper()} ({detail})") from None
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.geometry.values() if isinstance(g, trimesh.Trimesh) and len(g.faces)]
        if not geoms:
            raise MeshError(f"{src}: no triangles found: not a valid {ext.upper()} surface mesh")
        loaded = geoms[0] if len(geoms) == 1 else trimesh.util.concatenate(geoms)
    if isinstance(loaded, trimesh.PointCloud):
        raise MeshError(f"{src}: is a point cloud (vertices but no faces), not a surface mesh")
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{src}: not a triangle surface mesh (read as {type(loaded).__name__})")
    if len(loaded.faces) == 0:
        raise MeshError(f"{src}: no triangles found: not a valid {ext.upper()} surface mesh")
    return loaded


def _signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Signed enclosed volume (divergence theorem), positive for outward normals."""
    t = vertices[faces]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def _edge_counts(faces: np.ndarray) -> tuple[int, int]:
    """Numbers of boundary edges (used by one face) and non-manifold edges (by > 2 faces)."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int(np.sum(counts == 1)), int(np.sum(counts > 2))


def validate_mesh(
    mesh: trimesh.Trimesh,
    source: str = "mesh",
    *,
    merge_vertices: bool = True,
    report_merge: bool = True,
    tolerances: GeometryTolerances = DEFAULT_TOLERANCES,
) -> tuple[trimesh.Trimesh, list[str]]:
    """Check a surface mesh, make the safe repairs, refuse the rest.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Any triangle mesh (not modified; a repaired copy is returned).
    source : str
        Name used in error messages and repair lines (a file name).
    merge_vertices : bool
        Merge vertices closer than ``tolerances.merge_relative * D`` (D: bounding-box diagonal).
    report_merge : bool
        Report the merge as a repair (False for STL, whose format duplicates every corner).
    tolerances : GeometryTolerances

    Returns
    -------
    mesh : trimesh.Trimesh
        Closed, consistently wound, outward-oriented copy.
    repairs : list of str

    Raises
    ------
    MeshError
        Naming ``source`` and the defect.
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise MeshError(f"{source}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise MeshError(f"{source}: no vertices (vertices must have shape (n, 3), got {vertices.shape})")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise MeshError(f"{source}: no triangles (faces must have shape (m, 3), got {faces.shape})")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise MeshError(
            f"{source}: {int(bad.sum())} vertices have non-finite coordinates (NaN or inf), "
            f"first is vertex {first}: {vertices[first].tolist()}"
        )
    biggest = float(np.max(np.abs(vertices)))
    if biggest > tolerances.max_abs_coordinate:
        raise MeshError(
            f"{source}: coordinates too large (|x| up to {biggest:.3g}, limit "
            f"{tolerances.max_abs_coordinate:.0e}): corrupt file or wrong length unit"
        )
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"{source}: face indices out of range 0..{len(vertices) - 1}")

    repairs: list[str] = []
    m = trimesh.Trimesh(vertices=vertices.copy(), faces=faces.copy(), process=False)
    diag = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    if diag == 0.0:
        raise MeshError(f"{source}: all vertices coincide (zero size)")
    if diag < tolerances.min_size:
        raise MeshError(
            f"{source}: too small (bounding-box diagonal {diag:.3g}, limit {tolerances.min_size:.0e}): "
            "wrong length unit?"
        )

    if merge_vertices:
        n0 = len(m.vertices)
        digits = max(0, int(math.ceil(-math.log10(tolerances.merge_relative * diag))))
        m.merge_vertices(digits_vertex=digits, merge_tex=True, merge_norm=True)
        merged = n0 - len(m.vertices)
        if merged and report_merge:
            repairs.append(f"merged {merged} duplicate vertices ({n0} -> {len(m.vertices)})")

    keep = m.nondegenerate_faces(height=tolerances.degenerate_height_relative * diag)
    if not keep.all():
        n_bad = int((~keep).sum())
        m.update_faces(keep)
        repairs.append(f"dropped {n_bad} degenerate (zero-area) faces")
    if len(m.faces) == 0:
        raise MeshError(f"{source}: every triangle is degenerate (zero area)")

    uniq = np.zeros(len(m.faces), dtype=bool)
    uniq[m.unique_faces()] = True
    if not uniq.all():
        n_dup = int((~uniq).sum())
        m.update_faces(uniq)
        repairs.append(f"dropped {n_dup} duplicate faces")

    n_vert = len(m.vertices)
    m.remove_unreferenced_vertices()
    if len(m.vertices) != n_vert and report_merge:
        repairs.append(f"removed {n_vert - len(m.vertices)} unreferenced vertices")

    boundary, nonmanifold = _edge_counts(np.asarray(m.faces))
    if boundary or nonmanifold:
        parts = []
        if boundary:
            parts.append(f"{boundary} boundary edges (holes)")
        if nonmanifold:
            parts.append(f"{nonmanifold} non-manifold edges (shared by more than two faces)")
        raise MeshError(f"{source}: not watertight: {' and '.join(parts)}")

    n_comp = len(trimesh.graph.connected_components(m.face_adjacency, nodes=np.arange(len(m.faces))))
    if n_comp > 1:
        raise MeshError(
            f"{source}: {n_comp} separate bodies (disconnected surfaces); give one fragment per file"
        )

    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        if not m.is_winding_consistent:
            raise MeshError(
                f"{source}: inconsistent face winding that cannot be repaired (non-orientable surface)"
            )
        repairs.append("made face winding consistent")

    volume = _signed_volume(np.asarray(m.vertices), np.asarray(m.faces))
    if abs(volume) <= tolerances.volume_relative * diag**3:
        raise MeshError(
            f"{source}: zero volume (flat or collapsed closed surface, "
            f"|V| / D^3 = {abs(volume) / diag**3:.2g}, D = bounding-box diagonal)"
        )
    if volume < 0:
        m.invert()
        repairs.append("inverted all faces: normals pointed inward (signed volume was negative)")
        volume = -volume
    if not m.is_watertight or _signed_volume(np.asarray(m.vertices), np.asarray(m.faces)) <= 0:
        raise MeshError(f"{source}: failed validation after repair (not a closed outward surface)")
    return m, repairs


def _length_factor(src: str, length_unit: str) -> float:
    try:
        return length_factor(length_unit)
    except ValueError:
        raise MeshError(
            f"{src}: unknown length unit {length_unit!r}; use one of {', '.join(LENGTH_UNITS)}"
        ) from None


def _extension(src: str, suffix: str) -> str:
    """The format from a file name's suffix, or MeshError naming the supported ones."""
    ext = suffix.lower().lstrip(".")
    if ext not in SUPPORTED_EXTENSIONS:
        raise MeshError(
            f"{src}: unsupported mesh format {suffix or '(no extension)'!r}; "
            f"use one of {', '.join('.' + e for e in SUPPORTED_EXTENSIONS)}"
        )
    return ext


def load_mesh(
    path: str | os.PathLike,
    length_unit: str,
    *,
    tolerances: GeometryTolerances = DEFAULT_TOLERANCES,
) -> LoadedMesh:
    """Read, validate and repair a fragment surface; return it in metres.

    Parameters
    ----------
    path : str or path-like
        STL (binary or ASCII), OBJ or PLY file; the format is taken from the extension.
    length_unit : {"m", "cm", "mm", "in"}
        Unit of the file's coordinates (STL carries none, so the caller must say).
    tolerances : GeometryTolerances

    Returns
    -------
    LoadedMesh
        ``mesh`` in metres in the file's own axes, ``repairs`` made, ``source`` (the path).

    Raises
    ------
    MeshError
        For an unknown unit, a missing/empty/unreadable file, an unsupported extension, or a
        refused mesh (see the module docstring); the message names the file.
    """
    src = str(path)
    factor = _length_factor(src, length_unit)
    p = Path(path)
    if not p.exists():
        raise MeshError(f"{src}: file not found")
    if p.is_dir():
        raise MeshError(f"{src}: is a directory, not a mesh file")
    ext = _extension(src, p.suffix)
    if p.stat().st_size == 0:
        raise MeshError(f"{src}: empty file")
    with open(p, "rb") as fh:
        raw = _read_trimesh(fh, ext, src)
    return _loaded(raw, src, ext, factor, length_unit, tolerances)


def load_mesh_data(
    data: bytes,
    name: str,
    length_unit: str,
    *,
    tolerances: GeometryTolerances = DEFAULT_TOLERANCES,
) -> LoadedMesh:
    """:func:`load_mesh` for a mesh held in memory (an upload): ``name`` is its file name, which
    gives the format by its extension and names the mesh in every message; nothing is written
    to disk. Same checks, repairs and errors as :func:`load_mesh`."""
    src = str(name)
    factor = _length_factor(src, length_unit)
    ext = _extension(src, Path(src).suffix)
    if not data:
        raise MeshError(f"{src}: empty file")
    raw = _read_trimesh(io.BytesIO(data), ext, src)
    return _loaded(raw, src, ext, factor, length_unit, tolerances)


def _loaded(raw: trimesh.Trimesh, src: str, ext: str, factor: float, length_unit: str,
            tolerances: GeometryTolerances) -> LoadedMesh:
    """The checks after reading, shared by :func:`load_mesh` and :func:`load_mesh_data`."""
    vertices = np.asarray(raw.vertices, dtype=float)
    bad = ~np.isfinite(vertices).all(axis=1) if vertices.ndim == 2 else np.array([True])
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise MeshError(
            f"{src}: {int(bad.sum())} vertices have non-finite coordinates (NaN or inf), "
            f"first is vertex {first}"
        )
    scaled = trimesh.Trimesh(vertices=vertices * factor, faces=np.asarray(raw.faces), process=False)
    mesh, repairs = validate_mesh(scaled, src, report_merge=(ext != "stl"), tolerances=tolerances)
    mesh.metadata["source"] = src
    mesh.metadata["length_unit"] = str(length_unit).strip().lower()
    return LoadedMesh(mesh=mesh, repairs=repairs, source=src)
