"""Mesh once per fragment: the body surface inside a spherical far field, tetrahedra in between
(optional prism layers on the wall), converted to an OpenFOAM polyMesh and archived.

Procedure (after the report's Appendix A, with gmsh in place of Pointwise)
-------------------------------------------------------------------------
1. The body surface (metres, centre of mass at the origin) is re-triangulated by gmsh at the
   wall spacing (``surface="remesh"``: patches split at sharp edges, reparametrized, meshed
   again; the volume is checked to 2 %), or subdivided uniformly (every triangle into four,
   conforming) until no edge is longer than the wall spacing (``"subdivide"``, also the
   fallback). Remeshing matters for scanned or generated fragments: their sliver triangles
   make sliver cells whose size, not the setting, fixes the explicit solver's time step (the
   example fragment's input gave 7e-10 s, 60,000 steps per flow-through). Smoothing a scanned
   surface further is the caller's business, as in the report's step 1.
2. The far field is an icosphere of radius ``farfield_radius_lengths * L_r`` (4.5 L_r, report
   section 3.2.1 and Appendix A step 2), subdivided until its edges are no longer than the
   far-field spacing.
3. Optional prism (wedge) layers are extruded outward from the wall along the surface normals
   (gmsh's ``extrudeBoundaryLayer``; Appendix A step 3), a geometric progression from
   ``first_layer_lengths * L_r`` with ratio ``layer_growth``.
4. gmsh's 3D Delaunay fills the gap with tetrahedra whose size grows from the wall spacing to
   the far-field spacing (interpolated from the surface mesh sizes); one thread, so the mesh
   is a deterministic function of the inputs.
5. ``gmshToFoam`` converts; patches ``wall`` (type wall) and ``farfield`` (type patch).

The returned archive is a gzip'd tar of ``constant/polyMesh/{boundary,faces,neighbour,owner,
points}`` and ``mesh.json`` (settings, counts, reference length), with fixed member order,
times and owners so that the same inputs give the same bytes.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import math
import re
import tarfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from fragmodel.aero.openfoam.programs import run_program

__all__ = ["MeshSettings", "mesh_fragment", "pack_polymesh", "unpack_polymesh", "mesh_info",
           "POLYMESH_FILES"]

POLYMESH_FILES = ("boundary", "faces", "neighbour", "owner", "points")
WALL_PATCH = "wall"
FARFIELD_PATCH = "farfield"


@dataclass(frozen=True)
class MeshSettings:
    """Resolution of the volume mesh, in units of the reference length L_r.

    Attributes
    ----------
    farfield_radius_lengths : float, far-field sphere radius / L_r (report: ~4.5)
    wall_spacing_lengths : float, largest surface edge on the body / L_r
    farfield_spacing_lengths : float, largest edge on the far-field sphere / L_r (Appendix A:
        no more than 4 times the body spacing in the report's meshes; the coarse preset is
        looser to stay small)
    prism_layers : int, number of wedge layers on the wall (0: tetrahedra only)
    first_layer_lengths : float, first layer height / L_r
    layer_growth : float, ratio of successive layer heights
    surface : "remesh" (gmsh re-triangulates the body at the wall spacing: no slivers from the
        input, whose tiny cells would set a tiny time step) or "subdivide" (the input
        triangulation refined; exact facets)

    Presets (:meth:`preset`; L_r = 3 cm gives the report's Table 4-1 cube for "fine"):

    ========  ========  ==========  ==========  ======  ============  =============================
    preset    radius    wall        far field   layers  first layer   cells (measured)
    ========  ========  ==========  ==========  ======  ============  =============================
    coarse    4.5       1/5         1           0       -             10.7k sphere, 12-14k cube,
                                                                      13.1k example fragment
    medium    4.5       1/20        1/4         5       1/300         509k example fragment
    fine      4.5       1/60        1/15        20      1/300         not meshed here (millions)
    ========  ========  ==========  ==========  ======  ============  =============================

    Prism layers are extruded along the surface normals; on concave or sharp-edged bodies
    neighbouring layers can collide, which gmsh reports as "Could not recover boundary mesh"
    (seen once on the example fragment with the earlier subdivided surface).
    """

    farfield_radius_lengths: float = 4.5
    wall_spacing_lengths: float = 0.2
    farfield_spacing_lengths: float = 1.0
    prism_layers: int = 0
    first_layer_lengths: float = 1.0 / 300.0
    layer_growth: float = 1.2
    surface: str = "remesh"

    def __post_init__(self) -> None:
        for name in ("farfield_radius_lengths", "wall_spacing_lengths", "farfield_spacing_lengths",
                     "first_layer_lengths"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"MeshSettings.{name} must be a positive number, "
                                 f"got {getattr(self, name)!r}")
        if self.farfield_radius_lengths < 1.5:
            raise ValueError(f"MeshSettings.farfield_radius_lengths must be >= 1.5 (the body must fit well "
                             f"inside the far field), got {self.farfield_radius_lengths}")
        if not (isinstance(self.prism_layers, int) and 0 <= self.prism_layers <= 50):
            raise ValueError(f"MeshSettings.prism_layers must be an integer in 0..50, "
                             f"got {self.prism_layers!r}")
        if self.surface not in ("remesh", "subdivide"):
            raise ValueError(f"MeshSettings.surface must be 'remesh' or 'subdivide', got {self.surface!r}")
        if not 1.0 <= float(self.layer_growth) <= 3.0:
            raise ValueError(f"MeshSettings.layer_growth must be in [1, 3], got {self.layer_growth}")

    @classmethod
    def preset(cls, name: str) -> MeshSettings:
        """``"coarse"`` (tests, ~10^4 cells), ``"medium"``, ``"fine"`` (report-like resolution)."""
        presets = {
            "coarse": cls(wall_spacing_lengths=0.2, farfield_spacing_lengths=1.0, prism_layers=0),
            "medium": cls(wall_spacing_lengths=1 / 20, farfield_spacing_lengths=0.25, prism_layers=5),
            "fine": cls(wall_spacing_lengths=1 / 60, farfield_spacing_lengths=1 / 15, prism_layers=20),
        }
        try:
            return presets[name]
        except KeyError:
            raise ValueError(f"unknown mesh preset {name!r}; use one of {sorted(presets)}") from None

    def to_dict(self) -> dict:
        return asdict(self)


# ----------------------------------------------------------------------------- archive

def _tar_bytes(files: dict[str, bytes]) -> bytes:
    """A gzip'd tar of ``files`` (name -> content) with fixed order, times and owners."""
    raw = io.BytesIO()
    with tarfile.open(fileobj=raw, mode="w", format=tarfile.USTAR_FORMAT) as tar:
        for name in sorted(files):
            data = files[name]
            info = tarfile.TarInfo(name)
            info.size, info.mtime, info.mode, info.uid, info.gid = len(data), 0, 0o644, 0, 0
            info.uname = info.gname = ""
            tar.addfile(info, io.BytesIO(data))
    out = io.BytesIO()
    with gzip.GzipFile(fileobj=out, mode="wb", mtime=0, compresslevel=6) as gz:
        gz.write(raw.getvalue())
    return out.getvalue()


def pack_polymesh(case_dir: Path, info: dict) -> bytes:
    """Archive ``case_dir/constant/polyMesh`` (the five mesh files) plus ``mesh.json`` = ``info``."""
    poly = Path(case_dir) / "constant" / "polyMesh"
    files = {}
    for name in POLYMESH_FILES:
        p = poly / name
        if not p.is_file():
            raise FileNotFoundError(f"{p}: polyMesh file missing")
        files[f"constant/polyMesh/{name}"] = p.read_bytes()
    files["mesh.json"] = json.dumps(info, sort_keys=True, indent=1).encode()
    return _tar_bytes(files)


def unpack_polymesh(mesh_archive: bytes, case_dir: Path) -> dict:
    """Extract a mesh archive into ``case_dir`` (``constant/polyMesh``); returns ``mesh.json``.

    Raises ValueError when the bytes are not a mesh archive written by :func:`pack_polymesh`.
    """
    try:
        tar = tarfile.open(fileobj=io.BytesIO(mesh_archive), mode="r:gz")
    except (tarfile.TarError, OSError, EOFError) as exc:
        raise ValueError(f"mesh archive is not a tar.gz file: {exc}") from None
    with tar:
        names = tar.getnames()
        need = [f"constant/polyMesh/{n}" for n in POLYMESH_FILES] + ["mesh.json"]
        missing = [n for n in need if n not in names]
        if missing:
            raise ValueError(f"mesh archive lacks {missing}")
        poly = Path(case_dir) / "constant" / "polyMesh"
        poly.mkdir(parents=True, exist_ok=True)
        for name in POLYMESH_FILES:
            (poly / name).write_bytes(_member(tar, f"constant/polyMesh/{name}"))
        return json.loads(_member(tar, "mesh.json"))


def _member(tar: tarfile.TarFile, name: str) -> bytes:
    """The bytes of a regular file in the archive (KeyError if it is absent or not a file)."""
    f = tar.extractfile(name)
    if f is None:
        raise KeyError(f"{name} is not a regular file in the mesh archive")
    return f.read()


def mesh_info(mesh_archive: bytes) -> dict:
    """``mesh.json`` of an archive (settings, cells, patches, reference length) without extracting."""
    try:
        with tarfile.open(fileobj=io.BytesIO(mesh_archive), mode="r:gz") as tar:
            return json.loads(_member(tar, "mesh.json"))
    except (tarfile.TarError, OSError, EOFError, KeyError) as exc:
        raise ValueError(f"not a mesh archive: {exc}") from None


def polymesh_counts(poly_dir: Path) -> dict:
    """``nPoints, nCells, nFaces, nInternalFaces`` from the owner file's header note."""
    head = (Path(poly_dir) / "owner").read_bytes()[:4000].decode("ascii", "replace")
    m = re.search(r'note\s+"nPoints:\s*(\d+)\s+nCells:\s*(\d+)\s+nFaces:\s*(\d+)\s+'
                  r'nInternalFaces:\s*(\d+)', head)
    if not m:
        raise ValueError(f"{poly_dir}/owner: no 'note' with the mesh counts in its header")
    return dict(zip(("points", "cells", "faces", "internal_faces"), map(int, m.groups()), strict=True))


def _mark_wall(poly_dir: Path) -> None:
    """gmshToFoam writes every patch as type ``patch``: make the body a ``wall``."""
    p = Path(poly_dir) / "boundary"
    text = p.read_text()
    new, n = re.subn(rf"(\b{WALL_PATCH}\s*\{{\s*type\s+)patch;(\s*physicalType\s+)patch;",
                     r"\1wall;\2wall;", text)
    if n != 1:
        new, n = re.subn(rf"(\b{WALL_PATCH}\s*\{{\s*type\s+)patch;", r"\1wall;", text)
    if n != 1:
        raise ValueError(f"{p}: could not find the '{WALL_PATCH}' patch to mark as a wall")
    p.write_text(new)


# ----------------------------------------------------------------------------- meshing

#: Feature angles (degrees) tried in turn by the surface remeshing: gmsh cannot reparametrize
#: every classification of a faceted fragment ("Wrong topology of boundary mesh").
REMESH_ANGLES_DEG = (60.0, 25.0, 40.0, 15.0)


def _subdivide(body_mesh, h: float):
    # uniform midpoint subdivision of every face keeps the surface conforming (splitting only
    # the long faces, as trimesh's subdivide_to_size does, leaves hanging nodes that gmsh
    # refuses: "a segment and a facet intersect")
    import trimesh

    v, f = np.asarray(body_mesh.vertices, float), np.asarray(body_mesh.faces)
    for _ in range(8):
        edges = v[f[:, [1, 2, 0]]] - v[f]
        if np.max(np.linalg.norm(edges, axis=2)) <= h:
            break
        v, f = trimesh.remesh.subdivide(v, f)
    return trimesh.Trimesh(v, f, process=True)


def _gmsh_initialize(gmsh) -> None:
    """``gmsh.initialize`` without its side effect on the whole process: it resets SIGPIPE to
    the default action (terminate), so any later write to a closed pipe or socket killed the
    process instead of raising BrokenPipeError -- seen as pytest dying (exit 141) when a test
    killed a process-pool child after the mesh tests, and a worker would die the same way on a
    dropped connection. Python ignores SIGPIPE; put that back, process-wide and from any thread
    (``signal.signal`` only works in the main thread, libc's ``signal`` anywhere)."""
    import ctypes
    import signal

    gmsh.initialize(readConfigFiles=False, interruptible=False)  # no SIGINT handler: works in any thread
    libc = ctypes.CDLL(None, use_errno=True)
    libc.signal.restype = ctypes.c_void_p
    libc.signal.argtypes = (ctypes.c_int, ctypes.c_void_p)
    libc.signal(int(signal.SIGPIPE), ctypes.c_void_p(1))  # SIG_IGN


def _remesh(body_mesh, h: float, angle_deg: float):
    """gmsh: classify the faceted surface into patches at sharp edges (> angle), reparametrize
    them, and mesh them again with triangles of size h (0.5 h to h). Returns a trimesh."""
    import gmsh
    import trimesh

    _gmsh_initialize(gmsh)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("surface")
        gmsh.model.addDiscreteEntity(2, 1)
        gmsh.model.mesh.addNodes(2, 1, (np.arange(len(body_mesh.vertices)) + 1).tolist(),
                                 np.asarray(body_mesh.vertices, float).ravel().tolist())
        gmsh.model.mesh.addElementsByType(1, 2, [], (np.asarray(body_mesh.faces).ravel() + 1).tolist())
        gmsh.model.mesh.classifySurfaces(math.radians(angle_deg), True, True, math.pi)
        gmsh.model.mesh.createGeometry()
        gmsh.model.geo.synchronize()
        gmsh.option.setNumber("Mesh.MeshSizeMax", h)
        gmsh.option.setNumber("Mesh.MeshSizeMin", 0.5 * h)
        gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
        gmsh.option.setNumber("Mesh.RandomSeed", 1)
        gmsh.model.mesh.generate(2)
        tags, coords, _ = gmsh.model.mesh.getNodes()
        _, elem_nodes = gmsh.model.mesh.getElementsByType(2)
    finally:
        gmsh.finalize()
    index = {int(t): i for i, t in enumerate(tags)}
    faces = np.array([index[int(t)] for t in elem_nodes], dtype=np.int64).reshape(-1, 3)
    m = trimesh.Trimesh(np.asarray(coords, float).reshape(-1, 3), faces, process=True)
    if not m.is_watertight:
        raise ValueError("the remeshed surface is not closed")
    if m.volume < 0:
        m.invert()
    return m


def prepare_surface(body_mesh, h: float, method: str):
    """The body surface the volume mesh is built on, and a note saying how it was made.

    ``"remesh"``: :func:`_remesh` at the feature angles of :data:`REMESH_ANGLES_DEG` in turn
    (the first that works, and keeps the volume within 2 %), else the input subdivided;
    ``"subdivide"``: the input triangulation subdivided uniformly until no edge exceeds h (its
    sliver triangles, if any, stay and set the smallest cells and the time step).
    """
    if method == "subdivide":
        return _subdivide(body_mesh, h), "input triangulation, subdivided"
    errors = []
    for angle in REMESH_ANGLES_DEG:
        try:
            m = _remesh(body_mesh, h, angle)
        except Exception as exc:  # gmsh raises plain Exceptions
            errors.append(f"{angle:g} deg: {exc}")
            continue
        dv = abs(m.volume / body_mesh.volume - 1.0)
        if dv > 0.02:
            errors.append(f"{angle:g} deg: volume changed by {100 * dv:.1f} %")
            continue
        return m, f"remeshed by gmsh at feature angle {angle:g} deg (volume change {100 * dv:.2f} %)"
    note = "input triangulation, subdivided (remeshing failed: " + "; ".join(errors) + ")"
    return _subdivide(body_mesh, h), note

def _icosphere_subdivisions(radius: float, spacing: float) -> int:
    # the icosahedron's edge is 1.0515 R; each subdivision halves it
    return max(1, min(7, math.ceil(math.log2(1.0515 * radius / spacing))))


def mesh_fragment(body_mesh, reference_length_m: float, settings: MeshSettings, workdir: Path) -> bytes:
    """Volume mesh of the flow around a body, as a polyMesh archive (see the module text).

    Parameters
    ----------
    body_mesh : trimesh.Trimesh, closed, outward normals, metres, centre of mass at the origin
        (the origin is the moment centre of every run on this mesh)
    reference_length_m : float, L_r (scales every spacing in ``settings``)
    settings : MeshSettings
    workdir : Path, an existing empty-or-scratch directory (files are left there for inspection)

    Returns
    -------
    bytes, tar.gz (see :func:`pack_polymesh`); ``mesh.json`` inside records the cell count.

    Raises
    ------
    ValueError for a body that is not a closed surface or does not fit in the far field;
    :class:`fragmodel.aero.openfoam.programs.ProgramError` when gmshToFoam fails.
    """
    import gmsh
    import trimesh

    if not isinstance(settings, MeshSettings):
        raise ValueError(f"settings must be a MeshSettings, got {type(settings).__name__}")
    length = float(reference_length_m)
    if not (math.isfinite(length) and length > 0):
        raise ValueError(f"reference_length_m must be positive, got {reference_length_m!r}")
    if not getattr(body_mesh, "is_watertight", False):
        raise ValueError("body_mesh must be a closed (watertight) surface")
    if body_mesh.volume <= 0:
        raise ValueError("body_mesh has inward normals (negative volume); fix the winding first")
    radius_body = float(np.max(np.linalg.norm(body_mesh.vertices, axis=1)))
    r_far = settings.farfield_radius_lengths * length
    if radius_body > 0.5 * r_far:
        raise ValueError(f"the body reaches {radius_body:.4g} m from the origin, more than half the "
                         f"far-field "
                         f"radius {r_far:.4g} m: is the centre of mass at the origin and L_r right?")
    h_wall = settings.wall_spacing_lengths * length
    h_far = settings.farfield_spacing_lengths * length
    body, surface_note = prepare_surface(body_mesh, h_wall, settings.surface)
    far = trimesh.creation.icosphere(subdivisions=_icosphere_subdivisions(r_far, h_far), radius=r_far)

    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    msh = workdir / "fluid.msh"
    _gmsh_initialize(gmsh)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.NumThreads", 1)
        gmsh.model.add("fluid")
        for tag, m, off in ((1, body, 0), (2, far, len(body.vertices))):
            gmsh.model.addDiscreteEntity(2, tag)
            nodes = np.arange(len(m.vertices)) + 1 + off
            gmsh.model.mesh.addNodes(2, tag, nodes.tolist(), np.asarray(m.vertices).ravel().tolist())
            gmsh.model.mesh.addElementsByType(tag, 2, [], (np.asarray(m.faces).ravel() + 1 + off).tolist())
        layer_volumes: list[int] = []
        inner = 1
        if settings.prism_layers:
            n = settings.prism_layers
            h0 = settings.first_layer_lengths * length
            heights = np.cumsum(h0 * settings.layer_growth ** np.arange(n)).tolist()
            gmsh.option.setNumber("Geometry.ExtrudeReturnLateralEntities", 0)
            out = gmsh.model.geo.extrudeBoundaryLayer([(2, 1)], [1] * n, heights, True)
            inner = [t for d, t in out if d == 2][0]
            layer_volumes = [t for d, t in out if d == 3]
        gmsh.model.geo.addSurfaceLoop([2], 20)
        gmsh.model.geo.addSurfaceLoop([inner], 21)
        gmsh.model.geo.addVolume([20, 21], 30)
        gmsh.model.geo.synchronize()
        gmsh.model.addPhysicalGroup(2, [1], name=WALL_PATCH)
        gmsh.model.addPhysicalGroup(2, [2], name=FARFIELD_PATCH)
        gmsh.model.addPhysicalGroup(3, [30] + layer_volumes, name="fluid")
        gmsh.option.setNumber("Mesh.Algorithm3D", 1)
        # sliver tetrahedra (a few micrometres thick next to the wall) would set the explicit
        # time step: optimise the tetrahedra (gmsh and Netgen optimisers)
        gmsh.option.setNumber("Mesh.Optimize", 1)
        gmsh.option.setNumber("Mesh.OptimizeNetgen", 1)
        gmsh.option.setNumber("Mesh.RandomSeed", 1)
        gmsh.option.setNumber("Mesh.MshFileVersion", 2.2)
        gmsh.model.mesh.generate(3)
        gmsh.write(str(msh))
    finally:
        gmsh.finalize()

    case = workdir / "case"
    (case / "system").mkdir(parents=True, exist_ok=True)
    (case / "system" / "controlDict").write_text(
        "FoamFile { version 2.0; format ascii; class dictionary; object controlDict; }\n"
        "application gmshToFoam; startFrom startTime; startTime 0; stopAt endTime; endTime 1; deltaT 1;\n"
        "writeControl timeStep; writeInterval 1;\n")
    run_program(["gmshToFoam", str(msh.resolve())], case, timeout_s=1800)
    poly = case / "constant" / "polyMesh"
    _mark_wall(poly)
    counts = polymesh_counts(poly)
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(body_mesh.vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(body_mesh.faces, dtype="<i8").tobytes())
    info = {
        "format": "fragmodel.aero.openfoam.mesh", "format_version": 1,
        "settings": settings.to_dict(), "reference_length_m": length,
        "farfield_radius_m": r_far, "body_radius_m": radius_body, "wall_spacing_m": h_wall,
        "farfield_spacing_m": h_far,
        "body_surface_faces": int(len(body.faces)),
        "body_surface": surface_note, "farfield_faces": int(len(far.faces)),
        "body_mesh_sha256": h.hexdigest(),
        "first_layer_m": settings.first_layer_lengths * length if settings.prism_layers else None,
        "patches": {"wall": WALL_PATCH, "farfield": FARFIELD_PATCH},
        "two_dimensional": False, **counts,
    }
    return pack_polymesh(case, info)
