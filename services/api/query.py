"""Catalogue queries: ``fragcat query`` and the cross-fragment figures.

Rows come from ``GET /catalogue/summary`` (each fragment with its latest ensemble that has
members), flattened to one flat record per fragment (:func:`flatten`). The server filters what
it can (mass, p95 distance, tag, material); the other filters (characteristic length, aspect
ratios, p50 distance, drift, tumbling fractions, angular speed) and the sort are applied here on
the flattened rows, so every column of the export can be filtered on and sorted by.

Cross-fragment figures (:func:`catalogue_figures`), the report's size study (section 5.4,
Figures 5-11 and Appendix C) across the catalogue's real fragments instead of one scaled shape:

* distance quantiles (p05, p50, p95 of each fragment's members) against characteristic length
  and against mass, with the one-drag-coefficient (1DOF) trend
  ``r(L) = L ln(v0 / v_stop) / kappa``;
* speed-at-range quantiles (the members' speed at one drift station) against characteristic
  length and against mass, with the 1DOF trend ``v(L) = v0 exp(-kappa d / L)`` (eq. C.11).

The 1DOF trend uses one drag coefficient per fragment (its table's sphere-averaged ``cd_mean``
on the table's reference area, or the ensemble's constant-drag model), i.e. each fragment's
``b/m = 0.5 rho C_D A / m`` (eq. C.6), and ``kappa`` is the median over the plotted fragments of
``L b / m`` (dimensionless; it is the same for every size of one shape, eq. C.12). Against mass
the trend uses ``L(m) = (m c)^(1/3)`` with ``c`` the median of ``L^3 / m``. Each fragment's own
1DOF prediction is drawn as an open marker. Matplotlib is used through its object API only
(``Figure`` + Agg canvas), no pyplot state.
"""

from __future__ import annotations

import io
import json
import math
from collections import Counter
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

#: Columns of a flattened catalogue row, in export order.
COLUMNS = (
    "fragment_id",
    "name",
    "material",
    "tags",
    "source",
    "mass_kg",
    "density_kg_m3",
    "characteristic_length_m",
    "surface_area_m2",
    "volume_m3",
    "aspect_ratio_length_width",
    "aspect_ratio_length_thickness",
    "principal_moment_1_kg_m2",
    "principal_moment_2_kg_m2",
    "principal_moment_3_kg_m2",
    "ensemble_id",
    "ensemble_status",
    "aero_database_id",
    "n_done",
    "n_requested",
    "distance_p05_m",
    "distance_p50_m",
    "distance_p95_m",
    "distance_max_m",
    "final_speed_p50_m_s",
    "final_angular_speed_p50_rad_s",
    "final_angular_speed_p95_rad_s",
    "tumbling_fraction_max_axis",
    "tumbling_fraction_min_axis",
    "drift_station_m",
    "drift_p95_m",
    "drift_mean_ratio",
)
#: Filters ``GET /catalogue/summary`` applies itself.
SERVER_FILTERS = ("mass_min_kg", "mass_max_kg", "distance_p95_min_m", "distance_p95_max_m", "tag", "material")
#: Range filters applied here: option name -> (column, "min" | "max").
LOCAL_FILTERS = {
    "length_min_m": ("characteristic_length_m", "min"),
    "length_max_m": ("characteristic_length_m", "max"),
    "aspect_width_min": ("aspect_ratio_length_width", "min"),
    "aspect_width_max": ("aspect_ratio_length_width", "max"),
    "aspect_thickness_min": ("aspect_ratio_length_thickness", "min"),
    "aspect_thickness_max": ("aspect_ratio_length_thickness", "max"),
    "distance_p50_min_m": ("distance_p50_m", "min"),
    "distance_p50_max_m": ("distance_p50_m", "max"),
    "drift_p95_min_m": ("drift_p95_m", "min"),
    "drift_p95_max_m": ("drift_p95_m", "max"),
    "angular_speed_p50_min_rad_s": ("final_angular_speed_p50_rad_s", "min"),
    "angular_speed_p50_max_rad_s": ("final_angular_speed_p50_rad_s", "max"),
    "tumbling_max_axis_min": ("tumbling_fraction_max_axis", "min"),
    "tumbling_max_axis_max": ("tumbling_fraction_max_axis", "max"),
}
FIGURES = (
    "distance_vs_length",
    "distance_vs_mass",
    "speed_at_range_vs_length",
    "speed_at_range_vs_mass",
)


def _num(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def flatten(row) -> dict:
    """One flat record of a ``CatalogueRow`` (a Pydantic model or its dict)."""
    d = row.model_dump(mode="json") if hasattr(row, "model_dump") else dict(row)
    f, e = d["fragment"], d.get("ensemble") or {}
    summary = e.get("summary") or {}
    moments = f.get("principal_moments_kg_m2") or [None] * 3
    out = {
        "fragment_id": f["id"],
        "name": f["name"],
        "material": f.get("material"),
        "tags": ",".join(f.get("tags") or []),
        "source": f.get("source"),
        "mass_kg": f["mass_kg"],
        "density_kg_m3": f.get("density_kg_m3"),
        "characteristic_length_m": f.get("characteristic_length_m"),
        "surface_area_m2": f.get("surface_area_m2"),
        "volume_m3": f.get("volume_m3"),
        "aspect_ratio_length_width": f.get("aspect_ratio_length_width"),
        "aspect_ratio_length_thickness": f.get("aspect_ratio_length_thickness"),
        "principal_moment_1_kg_m2": moments[0],
        "principal_moment_2_kg_m2": moments[1],
        "principal_moment_3_kg_m2": moments[2],
        "ensemble_id": e.get("id"),
        "ensemble_status": e.get("status"),
        "aero_database_id": e.get("aero_database_id"),
        "n_done": e.get("n_done"),
        "n_requested": e.get("n_requested"),
        "distance_p05_m": e.get("distance_p05_m"),
        "distance_p50_m": e.get("distance_p50_m"),
        "distance_p95_m": e.get("distance_p95_m"),
        "distance_max_m": e.get("distance_max_m"),
        "final_speed_p50_m_s": (summary.get("final_speed_m_s") or {}).get("median"),
        "final_angular_speed_p50_rad_s": e.get("final_angular_speed_p50_rad_s"),
        "final_angular_speed_p95_rad_s": e.get("final_angular_speed_p95_rad_s"),
        "tumbling_fraction_max_axis": (summary.get("tumbling") or {}).get("fraction_max_axis"),
        "tumbling_fraction_min_axis": (summary.get("tumbling") or {}).get("fraction_min_axis"),
        "drift_station_m": None,
        "drift_p95_m": None,
        "drift_mean_ratio": None,
    }
    drift = [s for s in (summary.get("lateral_drift") or []) if s.get("n_reached")]
    if drift:  # the farthest station any member reached
        last = drift[-1]
        out["drift_station_m"] = last.get("x_m")
        out["drift_p95_m"] = (last.get("drift_m") or {}).get("p95")
        out["drift_mean_ratio"] = last.get("mean_ratio")
    return {k: _num(v) for k, v in out.items()}


def check_sort(sort: str) -> str:
    key = sort.lstrip("-")
    if key not in COLUMNS:
        raise ValueError(f"cannot sort by {sort!r}; use one of {', '.join(COLUMNS)} (prefix - to reverse)")
    return sort


def apply_filters(rows: Iterable[dict], filters: dict, sort: str = "fragment_id") -> list[dict]:
    """Range filters of :data:`LOCAL_FILTERS` (a row without the value fails a filter on it),
    then a stable sort on ``sort`` (``-`` prefix: descending; missing values last)."""
    out = []
    for r in rows:
        keep = True
        for name, limit in filters.items():
            if limit is None or name not in LOCAL_FILTERS:
                continue
            col, kind = LOCAL_FILTERS[name]
            v = r.get(col)
            if v is None or (kind == "min" and v < limit) or (kind == "max" and v > limit):
                keep = False
                break
        if keep:
            out.append(r)
    check_sort(sort)
    key, reverse = sort.lstrip("-"), sort.startswith("-")
    present = [r for r in out if r.get(key) is not None]
    missing = [r for r in out if r.get(key) is None]
    present.sort(key=lambda r: (r[key], r["fragment_id"]), reverse=reverse)
    return present + missing


def query(client, *, sort: str = "fragment_id", **filters) -> list[dict]:
    """The catalogue's rows through ``client`` (:class:`services.client.CatalogueClient`),
    filtered and sorted (server filters where it has them, the rest here)."""
    unknown = set(filters) - set(SERVER_FILTERS) - set(LOCAL_FILTERS)
    if unknown:
        raise ValueError(f"unknown filter(s) {sorted(unknown)}")
    check_sort(sort)
    server = {k: v for k, v in filters.items() if k in SERVER_FILTERS and v is not None}
    rows = [flatten(r) for r in client.iter_catalogue(**server)]
    return apply_filters(rows, filters, sort)


def to_bytes(rows: list[dict], fmt: str) -> bytes:
    """The rows as ``csv``, ``parquet`` or ``json`` bytes (columns :data:`COLUMNS`)."""
    if fmt == "json":
        return (json.dumps(rows, indent=1) + "\n").encode()
    cols = {c: [r.get(c) for r in rows] for c in COLUMNS}
    if fmt == "csv":
        import csv

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow(["" if r.get(c) is None else r.get(c) for c in COLUMNS])
        return buf.getvalue().encode()
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        text = ("name", "material", "tags", "source", "ensemble_status")
        ints = ("fragment_id", "ensemble_id", "aero_database_id", "n_done", "n_requested")
        schema = pa.schema(
            [(c, pa.string() if c in text else pa.int64() if c in ints else pa.float64()) for c in COLUMNS]
        )
        table = pa.table(cols, schema=schema)
        out = io.BytesIO()
        pq.write_table(table, out)
        return out.getvalue()
    raise ValueError(f"unknown format {fmt!r}; use csv, parquet or json")


# ------------------------------------------------------------------------------ figures


def _air_density(spec: dict) -> float:
    env = spec.get("environment") or {}
    p, t, r = (
        env.get("pressure_pa", 101325.0),
        env.get("temperature_k", 298.0),
        env.get("gas_constant_j_kg_k"),
    )
    return float(p) / (float(r or 287.097) * float(t))


def one_dof_inputs(client, row: dict) -> dict | None:
    """What the 1DOF trend needs for one row's ensemble: ``b_over_m`` (1/m), ``v0_m_s``,
    ``v_stop_m_s`` (or None), ``stations_m``; None when the fragment has no drag model."""
    if row.get("ensemble_id") is None:
        return None
    ens = client.get_ensemble(row["ensemble_id"])
    spec = ens.spec
    rho = _air_density(spec)
    cd_area = None
    if ens.aero_database_id is not None:
        table = client.get_aero_database(ens.fragment_id, ens.aero_database_id)
        if table.cd_mean is not None and table.reference_area_m2:
            cd_area = table.cd_mean * table.reference_area_m2
    else:
        aero = spec.get("aero") or {}
        if aero.get("kind") == "constant_drag" and aero.get("cd") and aero.get("reference_area_m2"):
            cd_area = float(aero["cd"]) * float(aero["reference_area_m2"])
    if not cd_area:
        return None
    v0 = float(np.linalg.norm((spec.get("initial") or {}).get("velocity_m_s") or [2500.0, 0, 0]))
    stops = spec.get("stop") or {}
    v_stop = stops.get("horizontal_speed_m_s") or stops.get("speed_m_s")
    return {
        "b_over_m": 0.5 * rho * cd_area / row["mass_kg"],
        "v0_m_s": v0,
        "v_stop_m_s": float(v_stop) if v_stop else None,
        "stations_m": list((spec.get("output") or {}).get("drift_stations_m") or []),
    }


def speed_at_range(client, ensemble_id: int, range_m: float) -> np.ndarray:
    """The members' speed at the drift station ``range_m`` (m/s; members that stopped before it
    are left out)."""
    import pyarrow.parquet as pq

    table = pq.read_table(io.BytesIO(client.members_file(ensemble_id, "parquet")))
    prefix = "station_speed_m_s@"  # one column per station, e.g. station_speed_m_s@20m
    for name in table.schema.names:
        if name.startswith(prefix) and name.endswith("m"):
            try:
                x = float(name[len(prefix) : -1])
            except ValueError:
                continue
            if abs(x - range_m) <= 1e-9 * max(1.0, abs(range_m)):
                speeds = np.array([np.nan if v is None else v for v in table.column(name).to_pylist()], float)
                return speeds[np.isfinite(speeds)]
    return np.array([])


def _figure():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 4.6), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _quantile_plot(
    path: Path, x, lo, mid, hi, xlabel, ylabel, title, trend=None, own=None, logx=False
) -> Path:
    fig = _figure()
    ax = fig.add_subplot()
    x, lo, mid, hi = (np.asarray(a, float) for a in (x, lo, mid, hi))
    ax.errorbar(
        x,
        mid,
        yerr=[mid - lo, hi - mid],
        fmt="o",
        color="C0",
        ecolor="C0",
        capsize=3,
        label="6DOF ensemble: median, p05-p95",
    )
    if own is not None:
        ax.plot(own[0], own[1], "s", mfc="none", color="C3", label="1DOF, each fragment's C_D")
    if trend is not None:
        ax.plot(trend[0], trend[1], "-", color="C3", lw=1.2, label=trend[2])
    if logx:
        ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path)
    return path


def catalogue_figures(client, rows: list[dict], out_dir, *, range_m: float | None = None) -> dict[str, Any]:
    """Draw :data:`FIGURES` for the rows that have ensemble statistics; returns name -> path.

    ``range_m``: the station of the speed-at-range figures (default: the farthest drift station
    every plotted ensemble has). Figures that cannot be drawn (no rows, no stations) are left out
    and named in the returned dict's ``"skipped"`` entry as reasons.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    done: dict = {"skipped": {}}
    rows = [r for r in rows if r.get("distance_p50_m") is not None and r.get("characteristic_length_m")]
    if not rows:
        done["skipped"]["all"] = "no fragment has both a characteristic length and ensemble statistics"
        return done
    info = [one_dof_inputs(client, r) for r in rows]
    L = np.array([r["characteristic_length_m"] for r in rows])
    m = np.array([r["mass_kg"] for r in rows])
    known = {i: v for i, v in enumerate(info) if v is not None}  # the rows with 1DOF inputs
    have = list(known)
    kappa = float(np.median([L[i] * known[i]["b_over_m"] for i in have])) if have else None
    c_lm = float(np.median(L**3 / m))
    Ls = np.geomspace(L.min() * 0.8, L.max() * 1.25, 100)
    ms = Ls**3 / c_lm

    # each fragment's own 1DOF distance (its own v0 and stop speed); the trend line for the most
    # common (v0, v_stop) of the plotted ensembles
    with_stop = [i for i in have if known[i]["v_stop_m_s"]]
    trend_d = own_d = None
    if kappa and with_stop:
        pairs = [(round(known[i]["v0_m_s"], 6), round(known[i]["v_stop_m_s"], 6)) for i in with_stop]
        (v0, vs), k = Counter(pairs).most_common(1)[0]
        label = f"1DOF trend, kappa = median(L b/m) = {kappa:.3g}, {v0:g} to {vs:g} m/s"
        if k < len(rows):
            label += f" ({k} of {len(rows)})"
        trend_d = (Ls, Ls * math.log(v0 / vs) / kappa, label)
        own_d = (
            [L[i] for i in with_stop],
            [math.log(known[i]["v0_m_s"] / known[i]["v_stop_m_s"]) / known[i]["b_over_m"] for i in with_stop],
            [m[i] for i in with_stop],
        )
    lo = [r["distance_p05_m"] for r in rows]
    mid = [r["distance_p50_m"] for r in rows]
    hi = [r["distance_p95_m"] for r in rows]
    title = f"distance to the stop speed, {len(rows)} fragments"
    done["distance_vs_length"] = _quantile_plot(
        out_dir / "distance_vs_length.png",
        L * 100,
        lo,
        mid,
        hi,
        "characteristic length L, cm",
        "distance, m",
        title,
        None if trend_d is None else (trend_d[0] * 100, trend_d[1], trend_d[2]),
        None if own_d is None else (np.array(own_d[0]) * 100, own_d[1]),
    )
    done["distance_vs_mass"] = _quantile_plot(
        out_dir / "distance_vs_mass.png",
        m * 1000,
        lo,
        mid,
        hi,
        "mass, g",
        "distance, m",
        title,
        None if trend_d is None else (ms * 1000, trend_d[1], trend_d[2] + f", L = (m {c_lm:.3g})^(1/3)"),
        None if own_d is None else (np.array(own_d[2]) * 1000, own_d[1]),
        logx=True,
    )
    if trend_d is None:
        done["skipped"]["distance_trend"] = (
            "no ensemble has both a drag model (table or constant drag) and a stop speed"
        )

    if range_m is None:
        common = None
        for i in have:
            st = set(known[i]["stations_m"])
            common = st if common is None else common & st
        range_m = max(common) if common else None
    if range_m is None:
        done["skipped"]["speed_at_range"] = (
            "no drift station common to every ensemble (output.drift_stations_m)"
        )
        return done
    speeds = [speed_at_range(client, r["ensemble_id"], range_m) for r in rows]
    keep = [i for i, s in enumerate(speeds) if s.size]
    if not keep:
        done["skipped"]["speed_at_range"] = f"no member reached {range_m:g} m"
        return done
    q = np.array([np.quantile(speeds[i], [0.05, 0.5, 0.95]) for i in keep])
    Lk, mk = L[keep], m[keep]
    trend_v = own_v = None
    if kappa and have:
        v0 = Counter(round(known[i]["v0_m_s"], 6) for i in have).most_common(1)[0][0]
        trend_v = (
            Ls,
            v0 * np.exp(-kappa * range_m / Ls),
            f"1DOF trend v0 exp(-kappa d / L), kappa = {kappa:.3g}, v0 = {v0:g} m/s",
        )
        idx = [i for i in keep if i in known]
        own_v = (
            [L[i] for i in idx],
            [known[i]["v0_m_s"] * math.exp(-known[i]["b_over_m"] * range_m) for i in idx],
            [m[i] for i in idx],
        )
    title = f"speed at {range_m:g} m, {len(keep)} fragments"
    done["speed_at_range_vs_length"] = _quantile_plot(
        out_dir / "speed_at_range_vs_length.png",
        Lk * 100,
        q[:, 0],
        q[:, 1],
        q[:, 2],
        "characteristic length L, cm",
        f"speed at {range_m:g} m, m/s",
        title,
        None if trend_v is None else (trend_v[0] * 100, trend_v[1], trend_v[2]),
        None if own_v is None else (np.array(own_v[0]) * 100, own_v[1]),
    )
    done["speed_at_range_vs_mass"] = _quantile_plot(
        out_dir / "speed_at_range_vs_mass.png",
        mk * 1000,
        q[:, 0],
        q[:, 1],
        q[:, 2],
        "mass, g",
        f"speed at {range_m:g} m, m/s",
        title,
        None if trend_v is None else (ms * 1000, trend_v[1], trend_v[2]),
        None if own_v is None else (np.array(own_v[2]) * 1000, own_v[1]),
        logx=True,
    )
    return done


# ------------------------------------------------------------------------------ command


def add_arguments(p) -> None:
    """The options of ``fragcat query``."""
    p.add_argument("--api", required=True, help="the catalogue server, e.g. http://127.0.0.1:8000")
    p.add_argument(
        "--key",
        default=None,
        help="API key (default: $FRAGCAT_API_KEY; reads need one only if the server requires it)",
    )
    for name in SERVER_FILTERS + tuple(LOCAL_FILTERS):
        flag = "--" + name.replace("_", "-")
        if name in ("tag", "material"):
            p.add_argument(flag, dest=name, default=None, help=f"{name} (exact, server-side)")
        else:
            col, kind = LOCAL_FILTERS.get(name, (name.rsplit("_", 2)[0], name.split("_")[-2]))
            p.add_argument(flag, dest=name, type=float, default=None, metavar="X", help=f"{kind} of {col}")
    p.add_argument(
        "--sort",
        default="fragment_id",
        help="column to sort by, '-' prefix for descending (any export column, e.g. -distance_p95_m)",
    )
    p.add_argument("--format", choices=("csv", "parquet", "json"), default="csv", help="export format (csv)")
    p.add_argument("--out", default=None, help="write the export here (default: csv/json to stdout)")
    p.add_argument(
        "--figures", default=None, metavar="DIR", help="also draw the cross-fragment figures into DIR"
    )
    p.add_argument(
        "--range-m",
        type=float,
        default=None,
        help="station of the speed-at-range figures, m (default: the farthest station all ensembles share)",
    )


def cmd_query(args) -> int:
    from services.api.batch import one_line_errors

    return one_line_errors(_cmd_query)(args)


def _cmd_query(args) -> int:
    import os
    import sys

    from services.client import CatalogueClient

    filters = {k: getattr(args, k) for k in SERVER_FILTERS + tuple(LOCAL_FILTERS)}
    check_sort(args.sort)
    with CatalogueClient(args.api, args.key or os.environ.get("FRAGCAT_API_KEY"), progress=False) as client:
        rows = query(client, sort=args.sort, **filters)
        data = to_bytes(rows, args.format)
        if args.out:
            Path(args.out).write_bytes(data)
            print(f"fragcat query: {len(rows)} fragments -> {args.out}", file=sys.stderr)
        elif args.format == "parquet":
            raise ValueError("--format parquet needs --out FILE")
        else:
            sys.stdout.write(data.decode())
        if args.figures:
            made = catalogue_figures(client, rows, args.figures, range_m=args.range_m)
            for name, path in made.items():
                if name != "skipped":
                    print(f"fragcat query: figure {path}", file=sys.stderr)
            for what, why in made["skipped"].items():
                print(f"fragcat query: no {what} figure: {why}", file=sys.stderr)
    return 0
