"""A hazard study's files, written from its :class:`~fragmodel.hazard.result.HazardResult`.

:func:`write_hazard_outputs` writes into one directory:

``hazard.json``
    :meth:`HazardResult.to_summary` (NaN written as null), plus ``study_file``, ``outputs``
    (the file names written) and ``members_by_shape`` (members flown as each shape).
``hazard.nc``
    netCDF-4 (h5netcdf engine, CF-1.8 attributes) with coordinates ``range_m`` (ring centres,
    the geometric means of the ring edges; bounds ``range_m_bounds``; the edges also as
    ``range_edges_m`` on dimension ``range_edge``) and ``azimuth_deg`` (sector centres,
    counter-clockwise from east; bounds ``azimuth_deg_bounds``), and the (range_m, azimuth_deg)
    maps ``inflight_density_m2``, ``hazardous_inflight_density_m2`` (per m^2 of the in-flight
    band of the range sphere), ``ground_density_m2``, ``hazardous_ground_density_m2`` (per m^2
    of ground, ``cell_measures = "area: cell_area_m2"``), ``p_hit`` and ``cell_area_m2``, the
    sphere band areas ``sphere_area_m2`` and the HFD by sector ``hfd_by_sector_m``; global
    attributes hold the criteria, the HFD with its interval and the baselines. It opens with
    ``xarray.open_dataset(path)``.
``members.parquet``
    One row per member: the (n,) columns of :meth:`HazardMembers.columns` (weights, launch,
    flight end, impacts), each field with its ``unit`` in the field metadata, two columns
    summarising its crossings: ``n_crossings`` (spheres crossed) and ``max_cross_range_m``
    (radius of the furthest sphere crossed, NaN if none), and the crossings themselves as list
    columns, one entry per sphere crossed, innermost first: ``cross_range_m`` and every
    ``cross_*`` (the values of crossings.parquet's rows, so members.parquet alone holds the
    weights, crossings and impacts).
``crossings.parquet``
    The crossings in **long form**, one row per (member, sphere crossed), for the crossed spheres
    only: ``member``, ``ring`` (index of the sphere, 0 = innermost), ``range_m`` (its radius),
    and each ``cross_*`` value. Long form at every grid size, so that scripts read one layout:
    the default grid has about 73 spheres, which would be 6 x 73 columns in wide form.
    Join with members.parquet on ``member``.
figures (PNG) and ``report.html``
    :func:`fragmodel.plots.hazard.hazard_figures` and
    :func:`fragmodel.report.hazard_page.write_hazard_report` (imported only when asked for, so
    this module does not load matplotlib).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from fragmodel.hazard.analysis import map_array
from fragmodel.hazard.result import CROSSING_COLUMNS, MEMBER_COLUMNS, HazardMembers
from fragmodel.jsonsafe import to_jsonable

__all__ = [
    "write_hazard_outputs",
    "write_hazard_json",
    "write_hazard_netcdf",
    "hazard_dataset",
    "members_table",
    "crossings_table",
    "members_to_parquet",
    "crossings_to_parquet",
    "MAP_VARIABLES",
    "COLUMN_UNITS",
]

#: The (nr, ns) maps of hazard.nc: name -> (units, long_name).
MAP_VARIABLES = {
    "inflight_density_m2": ("m-2", "fragments crossing the in-flight band of the range sphere, per m^2 of "
                                   "the band (weighted)"),
    "hazardous_inflight_density_m2": ("m-2", "hazardous fragments (kinetic energy >= criteria_energy_j "
                                             "at the crossing) crossing the in-flight band, per m^2 of "
                                             "the band"),
    "ground_density_m2": ("m-2", "fragments landed per m^2 of ground cell (weighted)"),
    "hazardous_ground_density_m2": ("m-2", "hazardous fragments (impact kinetic energy >= "
                                           "criteria_energy_j) landed per m^2 of ground cell"),
    "p_hit": ("1", "probability that an exposed person is hit by a hazardous fragment in flight, "
                   "1 - exp(-q A)"),
}

#: Units of the members.parquet and crossings.parquet columns ("" for none).
COLUMN_UNITS = {
    "member": "", "shape": "", "zone": "", "weight": "fragments", "mass_kg": "kg", "scale": "1",
    "launch_speed_m_s": "m/s", "launch_azimuth_deg": "deg", "launch_elevation_deg": "deg",
    "launch_angular_speed_deg_s": "deg/s", "stop_reason": "", "time_s": "s", "steps": "", "landed": "",
    "impact_x_m": "m", "impact_y_m": "m", "impact_range_m": "m", "impact_azimuth_deg": "deg",
    "impact_speed_m_s": "m/s", "impact_energy_j": "J", "impact_angle_deg": "deg below the horizontal",
    "final_angular_speed_deg_s": "deg/s", "mach_clamped": "", "subsonic": "", "n_crossings": "",
    "max_cross_range_m": "m", "cross_range_m": "m", "ring": "", "range_m": "m", "cross_time_s": "s",
    "cross_speed_m_s": "m/s",
    "cross_energy_j": "J", "cross_azimuth_deg": "deg", "cross_elevation_deg": "deg",
    "cross_path_angle_deg": "deg below the horizontal",
}


# ----------------------------------------------------------------------------- parquet


def _arrow_array(v):
    import pyarrow as pa

    if isinstance(v, pa.Array):
        return v
    a = np.asarray(v)
    if a.dtype == object or a.dtype.kind in "US":
        return pa.array([None if x is None else str(x) for x in a.tolist()], type=pa.string())
    return pa.array(a)


def _table(columns: dict, meta: dict):
    import pyarrow as pa

    fields, arrays = [], []
    for name, v in columns.items():
        arr = _arrow_array(v)
        unit = COLUMN_UNITS.get(name, "")
        fields.append(pa.field(name, arr.type, metadata={b"unit": unit.encode()} if unit else None))
        arrays.append(arr)
    schema = pa.schema(fields, metadata={f"fragmodel.{k}".encode(): json.dumps(to_jsonable(v)).encode()
                                         for k, v in meta.items()})
    return pa.Table.from_arrays(arrays, schema=schema)


def members_table(members: HazardMembers):
    """A ``pyarrow.Table`` of members.parquet (see the module docstring)."""
    cols: dict[str, Any] = dict(members.columns())
    crossed = np.isfinite(np.asarray(members.cross_time_s, dtype=float))
    cols["n_crossings"] = crossed.sum(axis=1).astype(np.int64)
    r = np.asarray(members.range_m, dtype=float)
    if r.size:
        far = np.where(crossed, r[None, :], -np.inf).max(axis=1)
        cols["max_cross_range_m"] = np.where(np.isfinite(far), far, np.nan)
    else:
        cols["max_cross_range_m"] = np.full(members.n, np.nan)
    cols.update(_crossing_lists(members, crossed))
    return _table(cols, {"range_m": r, "columns": list(MEMBER_COLUMNS),
                         "crossings": "crossings.parquet (long form: member, ring, range_m, cross_*)"})


def _crossing_lists(members: HazardMembers, crossed: np.ndarray) -> dict:
    """Each member's crossings as list columns (the spheres it crossed, innermost first):
    ``cross_range_m`` and every ``cross_*`` (the same values as crossings.parquet's rows)."""
    import pyarrow as pa

    i, k = np.nonzero(crossed)  # member-major order: each member's spheres in a row, inner first
    offsets = pa.array(np.concatenate([[0], np.cumsum(crossed.sum(axis=1))]).astype(np.int32))
    r = np.asarray(members.range_m, dtype=float)
    out = {"cross_range_m": pa.ListArray.from_arrays(offsets, pa.array(r[k] if r.size else np.zeros(0)))}
    for name in CROSSING_COLUMNS:
        vals = np.asarray(getattr(members, name), dtype=float)[i, k]
        out[name] = pa.ListArray.from_arrays(offsets, pa.array(vals))
    return out


def crossings_table(members: HazardMembers):
    """A ``pyarrow.Table`` of crossings.parquet: one row per (member, sphere crossed)."""
    t = np.asarray(members.cross_time_s, dtype=float)
    i, k = np.nonzero(np.isfinite(t))  # member-major order
    r = np.asarray(members.range_m, dtype=float)
    cols: dict[str, Any] = {"member": np.asarray(members.member, dtype=np.int64)[i],
                            "ring": k.astype(np.int32), "range_m": r[k]}
    for name in CROSSING_COLUMNS:
        cols[name] = np.asarray(getattr(members, name), dtype=float)[i, k]
    return _table(cols, {"range_m": r, "n_members": members.n})


def _write_parquet(table, file) -> Path | BinaryIO:
    import pyarrow.parquet as pq

    if hasattr(file, "write"):
        pq.write_table(table, file)
        return file
    path = Path(file)
    pq.write_table(table, path)
    return path


def members_to_parquet(members: HazardMembers, file) -> Path | BinaryIO:
    """Write members.parquet (one row per member; crossings summarised, see
    :func:`crossings_to_parquet`) to a file name (-> Path) or a binary file-like object (-> it)."""
    return _write_parquet(members_table(members), file)


def crossings_to_parquet(members: HazardMembers, file) -> Path | BinaryIO:
    """Write crossings.parquet (long form, crossed spheres only) to a file name or a binary
    file-like object."""
    return _write_parquet(crossings_table(members), file)


# ----------------------------------------------------------------------------- json


def write_hazard_json(result, path, *, extra: dict | None = None) -> Path:
    """Write hazard.json: ``result.to_summary()`` (plus ``extra`` keys), NaN as null."""
    summary = dict(result.to_summary())
    summary.update(extra or {})
    path = Path(path)
    path.write_text(json.dumps(to_jsonable(summary), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return path


# ----------------------------------------------------------------------------- netCDF


def _attr(v) -> Any:
    """A netCDF attribute value: None -> NaN, bool -> int, lists -> float arrays."""
    if v is None:
        return np.nan
    if isinstance(v, bool | np.bool_):
        return int(v)
    if isinstance(v, list | tuple | np.ndarray):
        return np.array([np.nan if x is None else x for x in v], dtype=float)
    if isinstance(v, int | float | np.integer | np.floating | str):
        return v
    return str(v)


def hazard_dataset(result):
    """The ``xarray.Dataset`` written as hazard.nc (see the module docstring)."""
    import xarray as xr

    g, a, crit = result.grid, result.analysis, result.criteria
    edges = np.asarray(g.edges_m, dtype=float)
    centres = np.asarray(g.centres_m, dtype=float)
    az_edges = np.asarray(g.azimuth_edges_deg, dtype=float)
    az = np.asarray(g.azimuth_deg, dtype=float)
    dims = ("range_m", "azimuth_deg")
    ds = xr.Dataset(coords={
        "range_m": ("range_m", centres, {
            "units": "m", "long_name": "radius of the range sphere / ring centre (geometric mean of the ring "
                                       "edges), from the item", "bounds": "range_m_bounds", "axis": "X"}),
        "azimuth_deg": ("azimuth_deg", az, {
            "units": "degree", "long_name": "azimuth of the sector centre, counter-clockwise from east (+x)",
            "bounds": "azimuth_deg_bounds", "axis": "Y"}),
    })
    ds["range_m_bounds"] = (("range_m", "nv"), np.stack([edges[:-1], edges[1:]], axis=1), {"units": "m"})
    ds["azimuth_deg_bounds"] = (("azimuth_deg", "nv"), np.stack([az_edges[:-1], az_edges[1:]], axis=1),
                                {"units": "degree"})
    ds["range_edges_m"] = (("range_edge",), edges, {"units": "m", "long_name": "ring edges"})
    ds["cell_area_m2"] = (dims, np.asarray(g.cell_area_m2, dtype=float), {
        "units": "m2", "long_name": "area of the ground cell (ring x sector)", "standard_name": "cell_area"})
    band = [float(x) for x in g.inflight_band_deg]
    ds["sphere_area_m2"] = (dims, np.asarray(g.sphere_area_m2, dtype=float), {
        "units": "m2", "long_name": f"area of the in-flight band ({band[0]:g} to {band[1]:g} deg of "
                                    "elevation) of the range sphere in the sector"})
    for name, (units, long_name) in MAP_VARIABLES.items():
        attrs = {"units": units, "long_name": long_name}
        if name in ("ground_density_m2", "hazardous_ground_density_m2"):
            attrs["cell_measures"] = "area: cell_area_m2"
        elif name != "p_hit":
            attrs["cell_measures"] = "area: sphere_area_m2"
        ds[name] = (dims, map_array(a, name), attrs)
    hfd = a.to_dict().get("hfd_m") or {}
    by = _attr(hfd.get("by_sector"))
    if np.size(by) == az.size:
        ds["hfd_by_sector_m"] = (("azimuth_deg",), np.asarray(by, dtype=float), {
            "units": "m", "long_name": "hazardous fragment distance of the sector (NaN: never reached)"})
    ci = hfd.get("by_sector_ci95")
    if ci is not None and np.shape(ci) == (az.size, 2):
        ds["hfd_by_sector_ci95_m"] = (("azimuth_deg", "nv"), np.array(
            [[np.nan if x is None else x for x in row] for row in ci], dtype=float),
            {"units": "m", "long_name": "95 % bootstrap interval of hfd_by_sector_m"})
    tp12 = result.tp12 or {}
    policy = result.policy or {}
    ds.attrs = {
        "title": "fragmodel hazard study: fragment densities and the hazardous fragment distance",
        "Conventions": "CF-1.8",
        "source": "fragmodel hazard",
        "frame": "origin at the item's centre, x east, y north, z up; azimuth counter-clockwise from +x",
        "n_members": int(result.n),
        "seed": int(result.seed),
        "criteria_name": str(crit.name),
        "criteria_energy_j": float(crit.energy_j),
        "criteria_density_m2": float(crit.density_m2),
        "criteria_presented_area_m2": float(crit.presented_area_m2),
        "inflight_band_deg": np.array(band),
        "hfd_m": _attr(hfd.get("value")),
        "hfd_ci95_m": _attr(hfd.get("ci95") or [None, None]),
        "tp12_hfd_m": _attr(tp12.get("hfd_m")),
        "policy_hfd_m": _attr(policy.get("hfd_m")),
        "policy_source": str(policy.get("source", "")),
    }
    return ds


def write_hazard_netcdf(result, path) -> Path:
    """Write hazard.nc (engine h5netcdf)."""
    path = Path(path)
    hazard_dataset(result).to_netcdf(path, engine="h5netcdf")
    return path


# ----------------------------------------------------------------------------- all of them


def write_hazard_outputs(result, out_dir, *, figures: bool = True, report: bool = True) -> dict[str, Path]:
    """Write a hazard study's files into ``out_dir`` (created; files overwritten).

    Parameters
    ----------
    result : :class:`fragmodel.hazard.result.HazardResult`
    out_dir : directory
    figures : draw the PNG figures (:func:`fragmodel.plots.hazard.hazard_figures`)
    report : write report.html (with the figures, if drawn)

    Returns
    -------
    dict name -> path: ``json`` (hazard.json), ``netcdf`` (hazard.nc), ``members``
    (members.parquet), ``crossings`` (crossings.parquet), the figure names of
    :data:`fragmodel.plots.hazard.FIGURE_FILES` and ``report`` (report.html).
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, Path] = {}
    files["netcdf"] = write_hazard_netcdf(result, out / "hazard.nc")
    files["members"] = out / "members.parquet"
    members_to_parquet(result.members, files["members"])
    files["crossings"] = out / "crossings.parquet"
    crossings_to_parquet(result.members, files["crossings"])
    figs: dict[str, Path] = {}
    if figures:
        from fragmodel.plots.hazard import hazard_figures

        figs = hazard_figures(result, out)
        files.update(figs)
    names = {k: p.name for k, p in files.items()}
    names["json"] = "hazard.json"
    if report:
        names["report"] = "report.html"
    shapes, counts = np.unique(np.asarray(result.members.shape, dtype=str), return_counts=True)
    extra = {"study_file": getattr(result.config, "path", None), "outputs": names,
             "members_by_shape": {str(k): int(c) for k, c in zip(shapes, counts, strict=True)}}
    files["json"] = write_hazard_json(result, out / "hazard.json", extra=extra)
    if report:
        from fragmodel.report.hazard_page import write_hazard_report

        summary = json.loads(files["json"].read_text(encoding="utf-8"))
        files["report"] = write_hazard_report(summary, figs, out / "report.html")
    return files
