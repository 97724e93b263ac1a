"""Catalogue queries: ``fragcat query`` and the cross-fragment figures.

Rows come from ``GET /catalogue/summary`` (each fragment with its latest ensemble that has
members), flattened to one flat record per fragment (:func:`flatten`). The server filters what
it can (mass, p95 distance, tag, material); the other filters (characteristic length, aspect
ratios, p50 distance, drift, tumbling fractions, angular speed) and the sort are applied here on
the flattened rows, so every column of the export can be filtered on and sorted by.

Every row carries its ensemble's **scenario** beside the ranked numbers (:data:`SCENARIO_COLUMNS`:
``scenario_key`` of :func:`services.catalog.scenarios.scenario_key`, the launch speed, the stop
conditions and the environment) and its science **warnings** (:data:`WARNING_COLUMNS`). A ranking
whose rows mix scenarios is flagged on stderr; ``--scenario KEY`` (the API's ``scenario``) ranks
each fragment's latest ensemble of one scenario, like with like; ``--group-by-scenario`` ranks
within each. Angular speeds are in deg/s (``final_angular_speed_p50_deg_s``; the filters
``--angular-speed-p50-min-rad-s`` and ``-max-rad-s`` of before still work, converted). CSV text
cells that would run as a spreadsheet formula get a leading ``'`` (:func:`csv_cell`).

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
1DOF prediction is drawn as an open marker. The caption under each figure (also its PNG
``Description`` and ``captions.txt``, :func:`figure_caption`) names the scenarios the points mix
and every warning kind with the fragments and members it concerns. Matplotlib is used through
its object API only (``Figure`` + Agg canvas), no pyplot state.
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

from fragmodel.textsafe import csv_cell

#: The scenario beside every ranked number (:mod:`services.catalog.scenarios`): its key, the
#: whole description on one line, and the launch speed, stop conditions and environment apart.
SCENARIO_COLUMNS = ("scenario_key", "scenario", "launch_speed_m_s", "stop_condition", "environment")
#: Warning kind (``EnsemblePublic.warnings``) -> the column counting its members.
WARNING_KIND_COLUMNS = {
    "mach_clamped": "members_outside_mach_range",
    "members_failed": "members_failed",
    "max_steps": "members_max_steps",
    "station_not_reached": "members_station_not_reached",
    "stop_distance_not_reached": "members_stop_distance_not_reached",
    "tumbling_not_classified": "members_tumbling_not_classified",
}
#: The warnings of a row: how many there are, every kind (the table's own kinds prefixed
#: ``aero_database:``; kinds without a column of their own are here and in the messages), the
#: member count of each known kind, the load evaluations outside the table's Mach range, and the
#: messages (`` | `` between them).
WARNING_COLUMNS = (
    ("warnings", "warning_kinds")
    + tuple(WARNING_KIND_COLUMNS.values())
    + ("mach_clamped_evaluations", "warning_messages")
)
#: Columns of a flattened catalogue row, in export order. The angular speeds are in deg/s (the
#: report's, the summary's and the page's unit); they were ``..._rad_s`` before issue 25.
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
    "final_angular_speed_p50_deg_s",
    "final_angular_speed_p95_deg_s",
    "tumbling_fraction_max_axis",
    "tumbling_fraction_min_axis",
    "drift_station_m",
    "drift_p95_m",
    "drift_mean_ratio",
    "drift_n_reached",
) + SCENARIO_COLUMNS + WARNING_COLUMNS
#: Filters ``GET /catalogue/summary`` applies itself.
SERVER_FILTERS = (
    "mass_min_kg",
    "mass_max_kg",
    "distance_p95_min_m",
    "distance_p95_max_m",
    "tag",
    "material",
    "scenario",
)
#: Text filters (the others are numbers).
TEXT_FILTERS = ("tag", "material", "scenario")
#: The filters of the angular speed in rad/s (before issue 25), still accepted: converted to the
#: deg/s filter of the same name.
RAD_S_FILTERS = {
    "angular_speed_p50_min_rad_s": "angular_speed_p50_min_deg_s",
    "angular_speed_p50_max_rad_s": "angular_speed_p50_max_deg_s",
}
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
    "angular_speed_p50_min_deg_s": ("final_angular_speed_p50_deg_s", "min"),
    "angular_speed_p50_max_deg_s": ("final_angular_speed_p50_deg_s", "max"),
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
        "final_angular_speed_p50_deg_s": _deg_s(summary, e, "median", "final_angular_speed_p50_rad_s"),
        "final_angular_speed_p95_deg_s": _deg_s(summary, e, "p95", "final_angular_speed_p95_rad_s"),
        "tumbling_fraction_max_axis": (summary.get("tumbling") or {}).get("fraction_max_axis"),
        "tumbling_fraction_min_axis": (summary.get("tumbling") or {}).get("fraction_min_axis"),
        "drift_station_m": None,
        "drift_p95_m": None,
        "drift_mean_ratio": None,
        "drift_n_reached": None,
    }
    drift = [s for s in (summary.get("lateral_drift") or []) if s.get("n_reached")]
    if drift:  # the farthest station any member reached
        last = drift[-1]
        out["drift_station_m"] = last.get("x_m")
        out["drift_p95_m"] = (last.get("drift_m") or {}).get("p95")
        out["drift_mean_ratio"] = last.get("mean_ratio")
        out["drift_n_reached"] = last.get("n_reached")
    out.update(scenario_columns(e.get("spec")))
    out.update(warning_columns(e.get("warnings")))
    return {k: _num(v) for k, v in out.items()}


def _deg_s(summary: dict, e: dict, key: str, rad_s_column: str) -> float | None:
    """An angular-speed quantile in deg/s: the summary's deg/s block, else the rad/s column."""
    v = (summary.get("final_angular_speed_deg_s") or {}).get(key)
    if v is None and e.get(rad_s_column) is not None:
        v = math.degrees(e[rad_s_column])
    return v


def scenario_columns(spec: dict | None) -> dict:
    """The :data:`SCENARIO_COLUMNS` of an ensemble's spec (all None without an ensemble)."""
    if not spec:
        return dict.fromkeys(SCENARIO_COLUMNS)
    from services.catalog.scenarios import describe

    d = describe(spec)
    return {
        "scenario_key": d["key"],
        "scenario": d["text"],
        "launch_speed_m_s": d["launch_speed_m_s"],
        "stop_condition": d["stop"],
        "environment": d["environment"],
    }


def warning_kind(w: dict) -> str:
    """A warning's kind as shown: the table's own prefixed ``aero_database:``."""
    kind = str(w.get("kind"))
    return f"aero_database:{kind}" if w.get("source") == "aero_database" else kind


def warning_columns(warnings: list[dict] | None) -> dict:
    """The :data:`WARNING_COLUMNS` of an ensemble's warnings (counts 0 when a kind is absent)."""
    ws = list(warnings or [])
    out: dict = {
        "warnings": len(ws),
        "warning_kinds": ";".join(warning_kind(w) for w in ws),
        **dict.fromkeys(WARNING_KIND_COLUMNS.values(), 0),
        "mach_clamped_evaluations": 0,
        "warning_messages": " | ".join(f"{warning_kind(w)}: {w.get('message', '')}" for w in ws),
    }
    for w in ws:
        col = WARNING_KIND_COLUMNS.get(str(w.get("kind")))
        if col is not None and w.get("source") != "aero_database":
            out[col] += int(w.get("count") or 0)
        if w.get("kind") == "mach_clamped":
            out["mach_clamped_evaluations"] += int(w.get("evaluations") or 0)
    return out


def terminal_safe(text) -> str:
    """``text`` with control characters (ANSI escapes, carriage returns, bidi overrides...)
    written as Python escapes, so a name cannot drive the terminal it is printed on."""
    s = str(text)
    if s.isprintable():
        return s
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in s)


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
    unknown = set(filters) - set(SERVER_FILTERS) - set(LOCAL_FILTERS) - set(RAD_S_FILTERS)
    if unknown:
        raise ValueError(f"unknown filter(s) {sorted(unknown)}")
    check_sort(sort)
    filters = dict(filters)
    for old, new in RAD_S_FILTERS.items():  # the rad/s filters of before: on the deg/s column
        value = filters.pop(old, None)
        if value is not None:
            if filters.get(new) is not None:
                raise ValueError(f"give {new} or {old}, not both")
            filters[new] = math.degrees(value)
    server = {k: v for k, v in filters.items() if k in SERVER_FILTERS and v is not None}
    rows = [flatten(r) for r in client.iter_catalogue(**server)]
    return apply_filters(rows, filters, sort)


def scenarios_of(rows: Iterable[dict]) -> list[tuple[str, str, int]]:
    """The scenarios of ranked rows, most common first: ``(key, description, rows)``; rows
    without an ensemble are left out. More than one means the ranking mixes scenarios."""
    counts: Counter = Counter()
    text: dict[str, str] = {}
    for r in rows:
        key = r.get("scenario_key")
        if key:
            counts[key] += 1
            text[key] = r.get("scenario") or key
    return [(k, text[k], n) for k, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))]


def mixed_scenarios_note(rows: list[dict]) -> str | None:
    """One line saying that the rows mix scenarios (None when they do not)."""
    groups = scenarios_of(rows)
    if len(groups) < 2:
        return None
    parts = "; ".join(f"{k} ({n} row{'s' if n != 1 else ''})" for k, _, n in groups)
    return (
        f"the ranking mixes {len(groups)} scenarios (launch speed, stop, environment or aero differ): "
        f"{parts}; compare like with like with --scenario KEY (column scenario_key)"
    )


def group_by_scenario(rows: list[dict]) -> list[dict]:
    """The rows grouped by scenario (the largest group first), each group in the given order."""
    order = {k: i for i, (k, _, _) in enumerate(scenarios_of(rows))}
    return sorted(rows, key=lambda r: order.get(r.get("scenario_key") or "", len(order)))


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
            w.writerow([csv_cell(r.get(c)) for c in COLUMNS])
        return buf.getvalue().encode()
    if fmt == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        text = ("name", "material", "tags", "source", "ensemble_status", "scenario_key", "scenario",
                "stop_condition", "environment", "warning_kinds", "warning_messages")
        ints = ("fragment_id", "ensemble_id", "aero_database_id", "n_done", "n_requested", "drift_n_reached",
                "warnings", "mach_clamped_evaluations", *WARNING_KIND_COLUMNS.values())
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


#: What each warning kind means, in a figure's caption (a kind without an entry is named as is).
WARNING_CAPTIONS = {
    "mach_clamped": "members outside the coefficient table's Mach range (its end values used)",
    "members_failed": "members failed numerically (their results are where they stopped)",
    "max_steps": "members reached the integrator's step limit",
    "station_not_reached": "members stopped before a drift station (left out of its drift statistics)",
    "stop_distance_not_reached": "members stopped before the stop distance",
    "tumbling_not_classified": "members without a tumbling class",
}


def figure_caption(rows: list[dict]) -> str:
    """The caption of the cross-fragment figures of ``rows``: the scenarios they mix (key,
    launch, stop, environment, members) and every warning kind with the fragments and members
    it concerns; "" when there is nothing to say beyond the axes."""
    lines = []
    groups = scenarios_of(rows)
    if len(groups) == 1:
        lines.append(f"scenario {groups[0][1]}")
    elif groups:
        lines.append(f"MIXED SCENARIOS ({len(groups)}): points of different launch, stop or environment:")
        lines += [f"  {n} x {text}" for _, text, n in groups]
    kinds: dict[str, list[int]] = {}
    for r in rows:
        for kind in dict.fromkeys(k for k in (r.get("warning_kinds") or "").split(";") if k):
            counts = kinds.setdefault(kind, [0, 0])
            counts[0] += 1  # fragments
            counts[1] += int(r.get(WARNING_KIND_COLUMNS.get(kind, ""), 0) or 0)  # members
    for kind, (nf, nm) in sorted(kinds.items()):
        what = WARNING_CAPTIONS.get(kind, kind)
        members = f", {nm} member(s)" if nm else ""
        lines.append(f"warning {kind}: {nf} of {len(rows)} fragment(s){members}: {what}")
    n = [int(r["n_done"]) for r in rows if r.get("n_done") is not None]
    if n:
        lines.append(f"members per fragment: {min(n)}" + (f" to {max(n)}" if max(n) != min(n) else ""))
    return "\n".join(lines)


#: markers of the shape families (a fragment's first tag), in the order the families first appear
FAMILY_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "<", ">", "h")
#: at most this many points are labelled with the fragment's name (beyond it: the extremes only)
MAX_POINT_LABELS = 30


def shape_family(row: dict) -> str:
    """The shape family of a ranked row: its fragment's first tag (``plate`` of ``plate;example``),
    else ``untagged``."""
    tags = [t.strip() for t in str(row.get("tags") or "").replace(";", ",").split(",") if t.strip()]
    return tags[0] if tags else "untagged"


def _labelled(mid: np.ndarray) -> list[int]:
    """Indices of the points to label: all up to :data:`MAX_POINT_LABELS`, else the largest and
    smallest values."""
    order = list(np.argsort(mid))
    if len(order) <= MAX_POINT_LABELS:
        return order
    half = MAX_POINT_LABELS // 2
    return order[:half] + order[-half:]


def _quantile_plot(path: Path, *args: Any, caption: str = "", **kwargs: Any) -> Path:
    fig = quantile_figure(*args, caption=caption, **kwargs)
    fig.savefig(path, metadata={"Description": caption} if caption else None)
    return path


def quantile_figure(
    x, lo, mid, hi, xlabel, ylabel, title, trend=None, own=None, *, logx=False, caption="",
    names=None, families=None,
):
    """One cross-fragment figure: each fragment's median with its p05-p95 bar, one marker and
    colour per shape family (``families``), each point labelled with its fragment's name
    (``names``; the extremes only past :data:`MAX_POINT_LABELS` points)."""
    fig = _figure()
    ax = fig.add_subplot()
    x, lo, mid, hi = (np.asarray(a, float) for a in (x, lo, mid, hi))
    fams = list(families) if families is not None else ["6DOF"] * len(x)
    order = list(dict.fromkeys(fams))
    for k, fam in enumerate(order):
        sel = np.array([f == fam for f in fams])
        what = "6DOF ensemble: median, p05-p95" + ("" if families is None else f", {fam}")
        ax.errorbar(
            x[sel],
            mid[sel],
            yerr=[mid[sel] - lo[sel], hi[sel] - mid[sel]],
            fmt=FAMILY_MARKERS[k % len(FAMILY_MARKERS)],
            color=f"C{k % 10 if k % 10 != 3 else 9}",  # C3 is the 1DOF colour
            capsize=3,
            label=what,
        )
    if names is not None:
        for i in _labelled(mid):
            ax.annotate(
                terminal_safe(names[i]),  # escaped: a raw ESC is a missing glyph (and a warning)
                (x[i], mid[i]),
                xytext=(4, 3),
                textcoords="offset points",
                fontsize=6,
                color="0.25",
                parse_math=False,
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
    if caption:
        import textwrap

        text = "\n".join(textwrap.fill(line, 135, subsequent_indent="      ") for line in caption.split("\n"))
        fig.supxlabel(text, fontsize=6.5, x=0.01, ha="left", color="C3" if "warning" in caption else "0.2")
        fig.set_figheight(4.6 + 0.12 * (text.count("\n") + 1))
    return fig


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
    caption = figure_caption(rows)
    (out_dir / "captions.txt").write_text(caption + "\n", encoding="utf-8")
    done["captions"] = out_dir / "captions.txt"
    info = [one_dof_inputs(client, r) for r in rows]
    names = [str(r.get("name") or f"fragment {r.get('fragment_id')}") for r in rows]
    families = [shape_family(r) for r in rows]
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
        caption=caption,
        names=names,
        families=families,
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
        caption=caption,
        names=names,
        families=families,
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
        caption=figure_caption([rows[i] for i in keep]),
        names=[names[i] for i in keep],
        families=[families[i] for i in keep],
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
        caption=figure_caption([rows[i] for i in keep]),
        names=[names[i] for i in keep],
        families=[families[i] for i in keep],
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
    for name in SERVER_FILTERS + tuple(LOCAL_FILTERS) + tuple(RAD_S_FILTERS):
        flag = "--" + name.replace("_", "-")
        if name == "scenario":
            p.add_argument(
                flag,
                dest=name,
                default=None,
                metavar="KEY",
                help="only ensembles of this scenario (column scenario_key, e.g. sc-0123456789ab): each "
                "fragment's latest ensemble of that launch speed, stop, environment and aero (server-side)",
            )
        elif name in TEXT_FILTERS:
            p.add_argument(flag, dest=name, default=None, help=f"{name} (exact, server-side)")
        elif name in RAD_S_FILTERS:
            p.add_argument(
                flag,
                dest=name,
                type=float,
                default=None,
                metavar="X",
                help=f"deprecated, rad/s: --{RAD_S_FILTERS[name].replace('_', '-')} in deg/s",
            )
        else:
            col, kind = LOCAL_FILTERS.get(name, (name.rsplit("_", 2)[0], name.split("_")[-2]))
            p.add_argument(flag, dest=name, type=float, default=None, metavar="X", help=f"{kind} of {col}")
    p.add_argument(
        "--group-by-scenario",
        action="store_true",
        help="rank within each scenario: the rows grouped by scenario_key (largest group first)",
    )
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

    filters = {k: getattr(args, k) for k in SERVER_FILTERS + tuple(LOCAL_FILTERS) + tuple(RAD_S_FILTERS)}
    check_sort(args.sort)
    with CatalogueClient(args.api, args.key or os.environ.get("FRAGCAT_API_KEY"), progress=False) as client:
        rows = query(client, sort=args.sort, **filters)
        if args.group_by_scenario:
            rows = group_by_scenario(rows)
        data = to_bytes(rows, args.format)
        if args.out:
            Path(args.out).write_bytes(data)
            print(f"fragcat query: {len(rows)} fragments -> {terminal_safe(args.out)}", file=sys.stderr)
        elif args.format == "parquet":
            raise ValueError("--format parquet needs --out FILE")
        else:
            text = data.decode()
            if sys.stdout.isatty():  # names with control characters must not drive the terminal
                text = "\n".join(terminal_safe(line) for line in text.split("\n"))
            sys.stdout.write(text)
        note = mixed_scenarios_note(rows)
        if note:
            print(f"fragcat query: warning: {note}", file=sys.stderr)
        warned = [r for r in rows if r.get("warnings")]
        if warned:
            kinds = Counter(k for r in warned for k in (r.get("warning_kinds") or "").split(";") if k)
            print(
                f"fragcat query: warning: {len(warned)} of {len(rows)} rows have science warnings ("
                + ", ".join(f"{k}: {n}" for k, n in sorted(kinds.items()))
                + "; columns warnings, warning_kinds, warning_messages)",
                file=sys.stderr,
            )
        if args.figures:
            made = catalogue_figures(client, rows, args.figures, range_m=args.range_m)
            for name, path in made.items():
                if name != "skipped":
                    what = "captions" if name == "captions" else "figure"
                    print(f"fragcat query: {what} {terminal_safe(path)}", file=sys.stderr)
            for what, why in made["skipped"].items():
                print(f"fragcat query: no {what} figure: {terminal_safe(why)}", file=sys.stderr)
    return 0
