"""Building coefficient tables: provider registry, plans for chunked jobs, assembly.

A table is built in three steps so that the catalogue can split the work into orientation
chunks: :func:`plan_table` fixes everything (grid, symmetry, reference quantities, Mach
values, the independent directions to compute); a provider computes coefficients for any
slice of ``plan.directions()`` (:func:`compute_chunk`); :func:`assemble_table` fills the grid
by symmetry and extends it below the provider's Mach range. :func:`build_table` does all three.

Reference quantities (defaults; both overridable)
-------------------------------------------------
* ``A_r = S / 4`` with S the wetted surface area. For a convex body S/4 is its mean projected
  (presented) area over all orientations (Cauchy's formula). For a non-convex body the mean
  presented area is smaller than both S/4 (parts of the surface hide each other in projection)
  and the convex hull's S_hull/4 (the projection of a body can be non-convex, that of its hull
  is the projection's convex hull): for the L-shaped test body 5.35 against S/4 = 5.50 and
  S_hull/4 = 6.21 (m^2; ``tests/aero/test_aero_newtonian.py``). A_r is then just a fixed
  normalisation (the force does not care); a "C_D on the mean presented area" is
  ``C_D * A_r / A_p`` with A_p the sphere mean of the lit projected area, ``sum lit a (n.d)^+``
  from :func:`fragmodel.aero.newtonian.lit_fractions`.
* ``L_r`` = the characteristic length: the fragment's ``mass.characteristic_length_m`` when
  given a :class:`fragmodel.geometry.Fragment`, else the same quantity computed from the mesh
  (:func:`fragmodel.geometry.characteristic_length`: longest side of the minimum-volume box).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fragmodel.aero import newtonian
from fragmodel.aero.subsonic import SUBSONIC_LAW, subsonic_scale
from fragmodel.aero.symmetry import PLANE_NORMAL_AXIS, SymmetryReduction, detect_mirror_planes
from fragmodel.aero.table import CoefficientTable, direction_grid
from fragmodel.frames import flight_direction

__all__ = ["Provider", "register_provider", "get_provider", "providers", "TablePlan", "plan_table",
           "compute_chunk", "assemble_table", "build_table", "characteristic_length", "resolve_body"]


# ----------------------------------------------------------------------------- providers

@dataclass(frozen=True)
class Provider:
    """A coefficient provider plugged into :func:`build_table` by its ``name``.

    Attributes
    ----------
    name : str, the ``method`` name
    min_mach : float, lowest Mach the provider computes (lower Mach values are extrapolated)
    compute : callable(prepared_body, directions (n,3), mach, A_r, L_r, options) -> (n, 6)
    prepare : callable(body_mesh) -> prepared body (reused over chunks)
    parse_options : callable(dict or None) -> options object with ``to_dict()``
    compute_damping : callable like ``compute`` -> (n, 6, 3), or None
    symmetric : bool, the provider's result is mirror-symmetric for a symmetric mesh (so symmetry
        filling reproduces a full computation). For "newtonian" this is exact to rounding on
        convex meshes; with the occlusion z-buffer (non-convex meshes) the shadow is symmetric
        only to one pixel, and filling by symmetry gives the exactly symmetric table (tested
        against a full computation within that resolution).
    """

    name: str
    min_mach: float
    compute: Callable[..., np.ndarray]
    prepare: Callable[[Any], Any]
    parse_options: Callable[[dict | None], Any]
    compute_damping: Callable[..., np.ndarray] | None = None
    symmetric: bool = True


_PROVIDERS: dict[str, Provider] = {}


def register_provider(provider: Provider) -> None:
    """Register (or replace) a provider under ``provider.name``."""
    _PROVIDERS[provider.name] = provider


def get_provider(name: str) -> Provider:
    try:
        return _PROVIDERS[name]
    except KeyError:
        raise ValueError(f"unknown coefficient method {name!r}; available: {sorted(_PROVIDERS)}") from None


def providers() -> list[str]:
    return sorted(_PROVIDERS)


register_provider(Provider(
    name="newtonian", min_mach=newtonian.MIN_MACH, compute=newtonian.compute_coefficients,
    prepare=newtonian.PanelMesh.from_trimesh, parse_options=newtonian.NewtonianOptions.from_dict,
    compute_damping=newtonian.compute_damping,
))


# ----------------------------------------------------------------------------- bodies

def characteristic_length(mesh) -> float:
    """The report's characteristic length of a mesh (m): :func:`fragmodel.geometry.characteristic_length`
    (longest side of the minimum-volume bounding box)."""
    from fragmodel.geometry import characteristic_length as geometry_length

    # the minimum-volume box of a point set is that of its convex hull: fewer points, same box
    return float(geometry_length(np.asarray(mesh.convex_hull.vertices, dtype=float)))


def resolve_body(fragment_or_mesh):
    """Body mesh (centre of mass at the origin), moment centre (mesh axes), default L_r, info.

    Parameters
    ----------
    fragment_or_mesh : fragmodel.geometry.Fragment, or a trimesh.Trimesh already in body axes
        (origin at the centre of mass)

    Returns
    -------
    body_mesh : trimesh.Trimesh ; moment_center_m : (3,) ; length_m : float ; info : dict
    """
    if hasattr(fragment_or_mesh, "body_mesh") and hasattr(fragment_or_mesh, "mass"):
        frag = fragment_or_mesh
        if getattr(frag, "mesh", None) is None:
            raise ValueError(f"fragment {getattr(frag, 'name', '?')!r} has no surface mesh; a coefficient "
                             "table needs one")
        body = frag.body_mesh()
        com = np.asarray(frag.mass.center_of_mass_m, dtype=float).reshape(3)
        length = frag.mass.characteristic_length_m
        length = float(length) if length else characteristic_length(body)
        info = {"name": frag.name, "density_kg_m3": frag.density_kg_m3, "mass_kg": float(frag.mass.mass_kg)}
    elif hasattr(fragment_or_mesh, "faces") and hasattr(fragment_or_mesh, "vertices"):
        body = fragment_or_mesh
        com = np.zeros(3)
        length = characteristic_length(body)
        info = {"name": str(body.metadata.get("name", "mesh")) if hasattr(body, "metadata") else "mesh"}
    else:
        raise ValueError(f"expected a Fragment or a trimesh.Trimesh, got {type(fragment_or_mesh).__name__}")
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(body.vertices, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(body.faces, dtype="<i8").tobytes())
    info.update({"mesh_sha256": h.hexdigest(), "n_faces": int(len(body.faces)),
                 "surface_area_m2": float(body.area), "volume_m3": float(body.volume)})
    return body, com, length, info


# ----------------------------------------------------------------------------- plans

@dataclass
class TablePlan:
    """Everything needed to compute a table in chunks and assemble it (JSON-serialisable).

    Attributes
    ----------
    method : str
    mach : list of float, all Mach values of the table (increasing)
    compute_mach : list of float, the Mach values the provider computes
    step_deg : float
    planes : list of str, grid-aligned mirror planes used ("yz", "xz", "xy")
    reference_area_m2, reference_length_m : float
    moment_center_m : list of 3 floats (mesh axes)
    options : dict, the provider's options
    fragment : dict
    rate_damping : bool, tabulate damping derivatives
    notes : dict, e.g. mirror planes found but not grid-aligned
    """

    method: str
    mach: list
    compute_mach: list
    step_deg: float
    planes: list
    reference_area_m2: float
    reference_length_m: float
    moment_center_m: list
    options: dict
    fragment: dict
    rate_damping: bool = False
    notes: dict = field(default_factory=dict)

    def grid(self):
        return direction_grid(self.step_deg)

    def reduction(self) -> SymmetryReduction:
        a, b = self.grid()
        return SymmetryReduction(a.size, b.size, self.planes)

    def directions(self) -> np.ndarray:
        """Body-axis unit flight directions of the nodes to compute, (k, 3); poles exact."""
        a, b = self.grid()
        red = self.reduction()
        i, j = np.divmod(red.rep_index, b.size)
        d = flight_direction(np.deg2rad(a[i]), np.deg2rad(b[j]))
        pole = (j == 0) | (j == b.size - 1)
        d[pole] = np.array([0.0, 1.0, 0.0]) * np.sign(b[j[pole]])[:, None]
        return d

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, d: dict) -> TablePlan:
        return cls(**d)


def _mach_list(mach) -> list:
    m = np.atleast_1d(np.asarray(mach, dtype=float))
    if m.ndim != 1 or m.size == 0:
        raise ValueError("give at least one Mach number")
    if not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise ValueError(f"Mach numbers must be finite and positive, got {m.tolist()}")
    m = np.unique(m)
    return [float(x) for x in m]


def plan_table(fragment_or_mesh, mach, step_deg, method="newtonian", symmetry="auto", options=None,
               reference_area_m2=None, reference_length_m=None) -> tuple[TablePlan, object]:
    """Plan a table: returns ``(plan, body_mesh)``; see :func:`build_table` for the parameters."""
    provider = get_provider(method)
    opts = provider.parse_options(options)
    body, com, length, info = resolve_body(fragment_or_mesh)
    direction_grid(step_deg)  # validates the step
    a_r = float(body.area) / 4.0 if reference_area_m2 is None else float(reference_area_m2)
    l_r = length if reference_length_m is None else float(reference_length_m)
    if not (a_r > 0 and l_r > 0 and math.isfinite(a_r) and math.isfinite(l_r)):
        raise ValueError(f"reference area and length must be positive, got {a_r} m^2, {l_r} m")
    notes: dict = {}
    if symmetry == "auto" and not provider.symmetric:
        planes = []
        notes["symmetry"] = f"method {method!r} is not exactly mirror-symmetric: all directions computed"
    elif symmetry == "auto":
        found = detect_mirror_planes(body, length)
        planes = found["grid"]
        if found["other"]:
            notes["mirror_planes_not_grid_aligned"] = found["other"]
    elif symmetry == "none":
        planes = []
    elif isinstance(symmetry, list | tuple):
        planes = list(symmetry)
        for p in planes:
            if p not in PLANE_NORMAL_AXIS:
                raise ValueError(f"unknown symmetry plane {p!r}; use {sorted(PLANE_NORMAL_AXIS)}")
    else:
        raise ValueError(f"symmetry must be 'auto', 'none' or a list of planes, got {symmetry!r}")
    machs = _mach_list(mach)
    compute = [m for m in machs if m >= provider.min_mach]
    if len(compute) < len(machs) and not compute:
        compute = [provider.min_mach]
    plan = TablePlan(method=method, mach=machs, compute_mach=compute, step_deg=float(step_deg),
                     planes=planes, reference_area_m2=a_r, reference_length_m=l_r,
                     moment_center_m=[float(x) for x in com], options=opts.to_dict(), fragment=info,
                     rate_damping=bool(getattr(opts, "rate_damping", False)), notes=notes)
    return plan, body


def compute_chunk(plan: TablePlan, prepared_body, mach: float, start: int, stop: int):
    """Provider results for ``plan.directions()[start:stop]`` at one Mach.

    Returns
    -------
    coefficients : (stop - start, 6) ; damping : (stop - start, 6, 3) or None
    """
    provider = get_provider(plan.method)
    opts = provider.parse_options(plan.options)
    d = plan.directions()[start:stop]
    c = provider.compute(prepared_body, d, mach, plan.reference_area_m2, plan.reference_length_m, opts)
    dmp = None
    if plan.rate_damping:
        if provider.compute_damping is None:
            raise ValueError(f"method {plan.method!r} cannot compute damping derivatives")
        dmp = provider.compute_damping(prepared_body, d, mach, plan.reference_area_m2,
                                       plan.reference_length_m, opts)
    return c, dmp


def assemble_table(plan: TablePlan, results, damping=None) -> CoefficientTable:
    """Put chunk results together into a whole-sphere table.

    Parameters
    ----------
    plan : TablePlan
    results : (len(plan.compute_mach), k, 6) float, provider results at ``plan.directions()``
    damping : (len(plan.compute_mach), k, 6, 3) float or None

    Returns
    -------
    CoefficientTable over ``plan.mach``; Mach values below the provider's range are scaled
    from the lowest computed Mach by the empirical blunt-body drag law and listed in
    ``flags["subsonic_extrapolated_mach"]``.
    """
    red = plan.reduction()
    nc = len(plan.compute_mach)
    r = np.asarray(results, dtype=float)
    if r.shape != (nc, red.n_compute, 6):
        raise ValueError(f"results must have shape ({nc}, {red.n_compute}, 6), got {r.shape}")
    if plan.rate_damping:
        if damping is None:
            raise ValueError("the plan asks for damping derivatives; pass damping")
        damping = np.asarray(damping, dtype=float)
        if damping.shape != (nc, red.n_compute, 6, 3):
            raise ValueError(f"damping must have shape ({nc}, {red.n_compute}, 6, 3), got {damping.shape}")
    full = np.stack([red.fill(r[k]) for k in range(nc)])
    full_d = np.stack([red.fill_damping(damping[k]) for k in range(nc)]) if plan.rate_damping else None
    a, b = plan.grid()
    coefs, damps, extrapolated = [], [], []
    ref = min(plan.compute_mach)
    iref = plan.compute_mach.index(ref)
    for m in plan.mach:
        if m in plan.compute_mach:
            k = plan.compute_mach.index(m)
            coefs.append(full[k])
            if full_d is not None:
                damps.append(full_d[k])
        else:
            s = subsonic_scale(m, ref)
            coefs.append(s * full[iref])
            if full_d is not None:
                damps.append(s * full_d[iref])
            extrapolated.append(m)
    flags: dict[str, Any] = {"symmetry_planes": plan.planes}
    if extrapolated:
        flags.update({"subsonic_extrapolated_mach": extrapolated, "subsonic_reference_mach": ref,
                      "subsonic_law": SUBSONIC_LAW})
    flags.update(plan.notes)
    return CoefficientTable(
        mach=np.array(plan.mach), alpha_deg=a, beta_deg=b, coefficients=np.stack(coefs),
        reference_area_m2=plan.reference_area_m2, reference_length_m=plan.reference_length_m,
        moment_center_m=np.array(plan.moment_center_m), method=plan.method,
        parameters={"step_deg": plan.step_deg, "symmetry_planes": plan.planes,
                    "computed_mach": plan.compute_mach, "rate_damping": plan.rate_damping,
                    "options": plan.options},
        fragment=plan.fragment, flags=flags, damping=np.stack(damps) if full_d is not None else None)


def build_table(fragment_or_mesh, mach, step_deg, method="newtonian", symmetry="auto", options=None,
                reference_area_m2=None, reference_length_m=None, progress=None,
                chunk_size: int = 256) -> CoefficientTable:
    """Compute a whole-sphere coefficient table for a fragment.

    Parameters
    ----------
    fragment_or_mesh : fragmodel.geometry.Fragment, or trimesh.Trimesh in body axes (metres,
        origin at the centre of mass, closed)
    mach : float or sequence of float; values below the method's range (Mach 1.2 for
        "newtonian") are extrapolated with an empirical drag law and flagged
    step_deg : float, grid spacing (must divide 90)
    method : str, a registered provider (:func:`providers`)
    symmetry : "auto" (detect grid-aligned mirror planes), "none", or a list of plane names
    options : provider options (dict or the provider's options object)
    reference_area_m2 : float, default S/4 ; reference_length_m : float, default characteristic length
    progress : callable(done, total) or None, called after every chunk
    chunk_size : int, directions per provider call

    Returns
    -------
    CoefficientTable
    """
    plan, body = plan_table(fragment_or_mesh, mach, step_deg, method, symmetry, options,
                            reference_area_m2, reference_length_m)
    provider = get_provider(method)
    prepared = provider.prepare(body)
    k = plan.reduction().n_compute
    total = k * len(plan.compute_mach)
    results = np.zeros((len(plan.compute_mach), k, 6))
    damping = np.zeros((len(plan.compute_mach), k, 6, 3)) if plan.rate_damping else None
    done = 0
    for im, m in enumerate(plan.compute_mach):
        for s in range(0, k, chunk_size):
            e = min(k, s + chunk_size)
            c, dmp = compute_chunk(plan, prepared, m, s, e)
            results[im, s:e] = c
            if damping is not None:
                damping[im, s:e] = dmp
            done += e - s
            if progress is not None:
                progress(done, total)
    return assemble_table(plan, results, damping)
