"""The study's ``report.html``: one self-contained page (figures embedded as base64 data URIs).

No external assets, scripts or styles: the page opens from a file anywhere, e-mail included.

Layout, for a reader who looks before reading: the warnings first (in a box), then what was
run (fragment, coefficient model, initial conditions, stop condition, environment, integrator,
cases with their member counts, seed, run time), then one block per figure with the figure on
the left and, beside it, a one-line caption, the key numbers (quantile blocks as tables with the
same columns everywhere) and the report's statement next to this run's corresponding numbers.
The study's inputs (as parsed) close the page.

Every number comes from ``summary.json``'s dict (:func:`write_study_report`); the page computes
nothing but unit conversions and differences for display.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

__all__ = ["write_report_html", "write_study_report", "ReportSection", "QUANTILE_COLUMNS"]

#: Columns of every quantile table on the page (the keys of ``stats.quantile_block``, in order).
QUANTILE_COLUMNS = ("min", "p05", "p25", "median", "p75", "p95", "max", "mean", "skewness")

#: Shown above the report comparisons: the report's numbers are for its own fragment and conditions.
REPORT_CONDITIONS = (
    "The report's numbers are for its fragment (about 4.4 cm, 45 g) at 2.5 km/s in constant air, "
    "stopped at 1 km/s horizontal velocity (size study: after 25 m), 100 members per case; they compare "
    "with this run only under the same conditions."
)


class ReportSection:
    """One block of the page: a title, an optional figure, a caption and key numbers.

    Parameters
    ----------
    title : str
    figure : path of a PNG or None
    caption : str, plain text (escaped), one or two sentences saying what the figure shows
    numbers : list of (label, value-as-text) pairs
    quantiles : list of (label, quantile block dict or None) rows, shown as one table with the
        :data:`QUANTILE_COLUMNS` columns
    quantile_unit : str, the unit of the quantile table's values (in its heading)
    report : list of (statement of the report, this run's corresponding numbers) pairs
    """

    def __init__(self, title: str, figure=None, caption: str = "", numbers=None, quantiles=None,
                 quantile_unit: str = "", report=None) -> None:
        self.title = title
        self.figure = None if figure is None else Path(figure)
        self.caption = caption
        self.numbers = list(numbers or [])
        self.quantiles = list(quantiles or [])
        self.quantile_unit = quantile_unit
        self.report = list(report or [])


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;max-width:1500px;margin:1.5em auto;padding:0 1em;
color:#222;line-height:1.4}
h1{margin-bottom:.2em} h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.6em}
.block{display:flex;flex-wrap:wrap;gap:1.2em;align-items:flex-start}
.fig{flex:0 1 800px;margin:0} .fig.wide{flex:1 1 100%} .side{flex:1 1 380px;min-width:320px}
img{max-width:100%;height:auto;border:1px solid #eee}
.caption{color:#333;margin:0 0 .6em}
table{border-collapse:collapse;font-size:.88em;margin:.3em 0 .8em}
td,th{border:1px solid #ddd;padding:.2em .5em;text-align:left;vertical-align:top}
th{background:#f6f6f6} td.n{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
pre{background:#f6f6f6;padding:.8em;overflow-x:auto;font-size:.8em}
.meta{color:#555} .unit{color:#555;font-weight:normal}
.warn{background:#fff4d6;border:1px solid #e0b000;border-radius:4px;padding:.5em 1em;margin:1em 0}
.warn h2{border:none;margin:.2em 0;font-size:1.1em} .warn li{margin:.2em 0}
.cmp{background:#f3f7fb;border-left:3px solid #5b8fc7;padding:.3em .8em;margin:.4em 0 .8em;font-size:.92em}
.cmp p{margin:.3em 0} .cmp .who{font-weight:600}
"""


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(path.stem)}" src="data:image/png;base64,{data}">'


def _png_width(path: Path) -> int:
    """Pixel width from a PNG's IHDR chunk (bytes 16-19, big-endian); 0 if not a PNG."""
    head = path.read_bytes()[:24]
    return int.from_bytes(head[16:20], "big") if head[:8] == b"\x89PNG\r\n\x1a\n" else 0


def _table(rows) -> str:
    body = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows)
    return f"<table>{body}</table>"


def _num(v, fmt: str = ".4g") -> str:
    """Table cell text; with the default 4 significant digits, 1e4 <= |v| < 1e7 is written with
    thousands separators (131,900 deg/s reads faster than 1.319e+05)."""
    if v is None:
        return "n/a"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if fmt == ".4g" and 1e4 <= abs(x) < 1e7:
        return f"{float(f'{x:.4g}'):,.0f}"
    return f"{x:{fmt}}"


def _quantile_table(rows, unit: str) -> str:
    """One table: a row per (label, block), the :data:`QUANTILE_COLUMNS` as columns."""
    head = "".join(f"<th>{c if c != 'skewness' else 'skewness (-)'}</th>" for c in QUANTILE_COLUMNS)
    u = f"<span class='unit'>values in {html.escape(unit)}</span>" if unit else ""
    body = []
    for label, q in rows:
        q = q or {}
        cells = "".join(
            f"<td class='n'>{html.escape(_num(q.get(c), '+.2f' if c == 'skewness' else '.4g'))}</td>"
            for c in QUANTILE_COLUMNS
        )
        n = q.get("n")
        lab = f"{label} (n={n})" if n is not None else label
        body.append(f"<tr><th>{html.escape(lab)}</th>{cells}</tr>")
    return f"<table><tr><th>{u}</th>{head}</tr>{''.join(body)}</table>"


def _section(s: ReportSection) -> str:
    side = []
    if s.caption:
        side.append(f"<p class='caption'>{html.escape(s.caption)}</p>")
    if s.numbers:
        side.append(_table(s.numbers))
    if s.report:
        items = "".join(
            f"<p><span class='who'>Report:</span> {html.escape(r)}<br>"
            f"<span class='who'>This run:</span> {html.escape(h)}</p>"
            for r, h in s.report
        )
        side.append(f"<div class='cmp'>{items}</div>")
    fig = ""
    if s.figure is not None and s.figure.exists():
        wide = " wide" if _png_width(s.figure) > 1000 else ""
        fig = f"<figure class='fig{wide}'>{_img(s.figure)}</figure>"
    below = _quantile_table(s.quantiles, s.quantile_unit) if s.quantiles else ""
    return (
        f"<h2>{html.escape(s.title)}</h2><div class='block'>{fig}<div "
        f"class='side'>{''.join(side)}</div></div>{below}"
    )


def write_report_html(
    path, title: str, intro: str, sections: list[ReportSection], inputs: dict, runtime_rows,
    warnings=(), footer_rows=(),
) -> Path:
    """Write the page.

    Parameters
    ----------
    path : output file
    title, intro : page heading and a paragraph of plain text
    sections : the figure blocks, in order
    inputs : the study's inputs (shown as JSON, with the seed)
    runtime_rows : list of (label, value) pairs: what was run (the table under the warnings)
    warnings : sequence of str, shown first in a highlighted box (nothing when empty)
    footer_rows : list of (label, value) pairs shown under the figures (files, reproduction)
    """
    parts = [
        f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}"
        f"</title><style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(title)}</h1><p class='meta'>{html.escape(intro)}</p>",
    ]
    warnings = list(warnings)
    if warnings:
        items = "".join(f"<li>{html.escape(str(w))}</li>" for w in warnings)
        parts.append(f"<div class='warn'><h2>Warnings ({len(warnings)})</h2><ul>{items}</ul></div>")
    parts.append("<h2>What was run</h2>" + _table(runtime_rows))
    parts.extend(_section(s) for s in sections)
    if footer_rows:
        parts.append("<h2>Files and reproduction</h2>" + _table(footer_rows))
    parts.append(
        "<h2>Inputs</h2><details><summary>the study file as parsed (JSON)</summary><pre>"
        + html.escape(json.dumps(inputs, indent=1, sort_keys=True)) + "</pre></details>"
    )
    parts.append("</body></html>")
    path = Path(path)
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def _f(v, fmt: str = ".3g", unit: str = "") -> str:
    """Number as text; with a ``g`` format, 1e4 <= |v| < 1e7 gets thousands separators
    (132,000 deg/s, 1,000,000 deg/s) instead of e-notation."""
    if v is None:
        return "n/a"
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    u = (" " + unit) if unit else ""
    if fmt.endswith("g") and not fmt.startswith("+") and 1e4 <= abs(x) < 1e7:
        return f"{float(f'{x:{fmt}}'):,.0f}{u}"
    return f"{x:{fmt}}{u}"


def _pct(ratio) -> str:
    return "n/a" if ratio is None else f"{100.0 * float(ratio):.2f}"


def _g(d, *keys):
    """Nested lookup that gives None for any missing level."""
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def _dist_text(d) -> str:
    """A distribution dict of ``distributions.Distribution.to_dict`` as text."""
    if not isinstance(d, dict):
        return _f(d, "g")
    kind = d.get("kind")
    if kind == "fixed":
        return _f(d.get("value"), "g")
    params = ", ".join(f"{k} {_f(v, 'g') if not isinstance(v, list) else v}" for k, v in d.items()
                       if k != "kind")
    return f"{kind} ({params})"


def _stops_text(st) -> str:
    if not isinstance(st, dict):
        return "n/a"
    parts = []
    if st.get("horizontal_speed_m_s") is not None:
        parts.append(f"horizontal velocity (along x) down to {_f(st['horizontal_speed_m_s'], 'g')} m/s")
    if st.get("speed_m_s") is not None:
        parts.append(f"speed down to {_f(st['speed_m_s'], 'g')} m/s")
    if st.get("distance_m") is not None:
        parts.append(f"downrange distance {_f(st['distance_m'], 'g')} m")
    if st.get("ground"):
        parts.append("ground (z = 0)")
    if st.get("time_s") is not None:
        parts.append(f"time {_f(st['time_s'], 'g')} s (safety net)")
    return "; ".join(parts) + " (the first reached ends the flight)" if parts else "none"


def _run_rows(summary: dict) -> list[tuple[str, str]]:
    """The 'what was run' table: fragment, model, initial conditions, stops, cases, seed, time."""
    fr = summary["fragment"]
    cases = summary.get("cases") or {}
    first: dict = next(iter(cases.values()), {}) if cases else {}  # an ensemble tree (fragmodel.schema)
    rows: list[tuple[str, str]] = [("study file", f"{summary.get('source')}")]
    L = fr.get("characteristic_length_m")
    rows.append(
        (
            "fragment",
            f"{fr.get('name')}: {_f(1000 * fr['mass_kg'], '.4g')} g, L = "
            f"{_f(100 * L if L else None, '.3g')} cm, principal moments "
            f"{', '.join(_f(m * 1e7, '.4g') for m in fr['principal_moments_kg_m2'])} g cm^2"
            + (
                f", density {_f(_g(summary, 'aero', 'fragment', 'density_kg_m3'), 'g')} kg/m^3"
                if _g(summary, "aero", "fragment", "density_kg_m3")
                else ""
            ),
        )
    )
    aero = summary.get("aero") or {}
    if aero.get("kind") == "table":
        rows.append(
            (
                "aerodynamic model",
                f"coefficient table ({aero.get('method')}), Mach "
                f"{', '.join(_f(m, 'g') for m in aero.get('mach', []))}"
                f", {_f(aero.get('step_alpha_deg'), 'g')} deg grid, A_r = "
                f"{_f(1e4 * aero['reference_area_m2'] if aero.get('reference_area_m2') else None, '.4g')} "
                "cm^2, "
                "L_r = "
                f"{_f(100 * aero['reference_length_m'] if aero.get('reference_length_m') else None, '.4g')}"
                " cm",
            )
        )
    elif aero:
        rows.append(("aerodynamic model", ", ".join(f"{k} {v}" for k, v in aero.items())))
    if first:
        v = _g(first, "initial", "velocity_m_s")
        if v:
            speed = sum(x * x for x in v) ** 0.5
            comps = ", ".join(_f(x, "g") for x in v)
            rows.append(
                ("initial velocity", f"{_f(speed, '.4g')} m/s, inertial ({comps}) m/s, x downrange, z up")
            )
        spread = []
        if first.get("speed_sigma_m_s"):
            spread.append(f"speed sigma {_f(first['speed_sigma_m_s'], 'g')} m/s")
        if first.get("direction_cone_deg"):
            spread.append(f"direction within a {_f(first['direction_cone_deg'], 'g')} deg cone")
        rows.append(
            (
                "attitude, rotation",
                f"{first.get('attitude')} attitude"
                + (" (uniform on SO(3))" if first.get("attitude") == "uniform" else "")
                + f"; initial angular speed {_dist_text(first.get('angular_speed_deg_s'))} deg/s about a "
                "random axis (orientation case)"
                + ("; " + ", ".join(spread) if spread else ""),
            )
        )
    rows.append(("stop condition", _stops_text(first.get("stop"))))
    env = first.get("environment") or {}
    if env:
        atm = env.get("atmosphere")
        txt = (
            f"constant air, {_f(env.get('temperature_k'), 'g')} K, {_f(env.get('pressure_pa'), 'g')} Pa"
            if atm == "constant"
            else f"{atm} atmosphere from {_f(env.get('start_altitude_m'), 'g')} m"
        )
        txt += f"; gravity {'on' if env.get('gravity') else 'off'}"
        w = env.get("wind_m_s")
        if w and any(w):
            txt += f"; wind ({', '.join(_f(x, 'g') for x in w)}) m/s"
        rows.append(("environment", txt))
    integ = first.get("integrator") or {}
    if integ:
        rows.append(
            (
                "integrator",
                f"fixed-step RK4, dt = {_f(integ.get('dt_s'), 'g')} s"
                if integ.get("method") == "rk4"
                else f"adaptive ({integ.get('method')}), rtol {_f(integ.get('rtol'), 'g')}",
            )
        )
        rows.append(("rate damping", "on" if _g(first, "aero", "rate_damping") else "off"))
    if cases:
        rows.append(("cases (members)", ", ".join(f"{k} ({v.get('n')})" for k, v in cases.items())))
    rows.append(
        ("root seed", f"{summary.get('seed')} (member i of a case: SeedSequence(seed, spawn_key=(i,)))")
    )
    rt = summary["runtime"]
    rows.append(
        (
            "run time",
            f"{_f(rt['wall_s'], '.1f')} s wall, of which integration "
            f"{_f(rt.get('integration_wall_s'), '.1f')} s "
            f"and table building {_f(rt.get('table_build_s'), '.2f')} s; {rt.get('trajectories')} "
            "trajectories, "
            f"{rt.get('steps')} steps; workers {rt.get('workers')} on "
            f"{rt.get('cores', rt.get('cpu_count'))} cores",
        )
    )
    return rows


def _orientation_sections(o: dict, figures: dict) -> list[ReportSection]:
    secs = []
    n = o["n"]
    dist = o["distance_m"]
    drift = o.get("lateral_drift") or []
    last = drift[-1] if drift else None
    secs.append(
        ReportSection(
            "Trajectories (Figure 5-2)",
            figures.get("trajectories"),
            f"{n} trajectories with uniformly random initial orientation; left: 3D view (axes not to scale), "
            "right: the yz-plane seen along -x (dots: where each member stopped), showing how far and in "
            "which "
            "directions members drift.",
            quantiles=[("distance to stop", dist)],
            quantile_unit="m",
            report=[
                (
                    "fragments travel mostly in a straight line over approximately 100 m with about 2 m of "
                    "drift; "
                    "they can curve in any direction, including upwards.",
                    f"median distance {_f(dist.get('median'), '.3g')} m; mean drift at "
                    f"{_f(last['x_m'], 'g')} m {_f(last['mean_m'], '.2g')} m"
                    if last
                    else f"median distance {_f(dist.get('median'), '.3g')} m",
                )
            ],
        )
    )
    one = o.get("one_dof") or {}
    secs.append(
        ReportSection(
            "Velocity vs distance (Figure 5-3)",
            figures.get("velocity_distance"),
            "Horizontal velocity against downrange distance for every member (blue) with the single-drag-"
            "coefficient (1DOF, Appendix C) curves for the sphere-averaged (mean), minimum and maximum drag.",
            numbers=[
                (
                    "1DOF C_D mean / min / max",
                    f"{_f(one.get('mean_cd'))} / {_f(one.get('min_cd'))} / {_f(one.get('max_cd'))}",
                ),
                (
                    "1DOF distance to stop: mean / min / max C_D",
                    " / ".join(_f(one.get(f"distance_{k}_cd_m"), ".1f") for k in ("mean", "min", "max"))
                    + " m",
                ),
            ],
            report=[
                (
                    "the minimum and maximum drag bound the trajectories (the minimum-drag bound stretches "
                    "to "
                    "about 600 m); the mean-drag 1DOF trajectory approximates the most likely one.",
                    f"members stop at {_f(dist.get('min'), '.3g')}-{_f(dist.get('max'), '.3g')} m; 1DOF with "
                    f"max / min drag {_f(one.get('distance_max_cd_m'), '.3g')} / "
                    f"{_f(one.get('distance_min_cd_m'), '.3g')} m; "
                    f"mean-drag 1DOF {_f(one.get('distance_mean_cd_m'), '.3g')} m vs median "
                    f"{_f(dist.get('median'), '.3g')} m",
                )
            ],
        )
    )
    bs_med = _g(o, "bootstrap", "distance_m", "median")
    secs.append(
        ReportSection(
            "Distance to the stop condition (Figure 5-4)",
            figures.get("distance_histogram"),
            "Histogram of the downrange distance at which each member reached the stop condition; a negative "
            "skewness is a longer tail towards short distances (left skew).",
            quantiles=[("distance", dist)],
            quantile_unit="m",
            numbers=(
                [("95 % bootstrap interval of the median",
                  f"{_f(bs_med.get('low'), '.4g')} - {_f(bs_med.get('high'), '.4g')} m")]
                if bs_med else []
            ),
            report=[
                (
                    "distances from about 45 m to 160 m, most likely 90 m to 130 m; skewed to the left.",
                    f"{_f(dist.get('min'), '.3g')} m to {_f(dist.get('max'), '.3g')} m, half of the members "
                    f"(p25-p75) {_f(dist.get('p25'), '.3g')}-{_f(dist.get('p75'), '.3g')} m; skewness "
                    f"{_f(dist.get('skewness'), '+.2f')}",
                )
            ],
        )
    )
    if figures.get("drift") or drift:
        cmp = []
        if drift:
            a, b = drift[0], drift[-1]
            cmp.append(
                (
                    "mean drift ratio 0.8 % at 20 m to 1.5 % at 100 m; maximum 1.6 % at 20 m to 3.3 % at "
                    "100 m; "
                    "mean and maximum grow nearly quadratically with distance.",
                    f"mean {_pct(a['mean_ratio'])} % at {_f(a['x_m'], 'g')} m to {_pct(b['mean_ratio'])} % "
                    "at "
                    f"{_f(b['x_m'], 'g')} m; maximum {_pct(a['max_ratio'])} % to {_pct(b['max_ratio'])} %",
                )
            )
        secs.append(
            ReportSection(
                "Lateral drift (Figure 5-5)",
                figures.get("drift"),
                "Box plots of the lateral drift sqrt(y^2+z^2) (eq. 5.1) at each downrange station, among the "
                "members that reached it; drift ratio = drift / x (guides: 1 % and 3 % of x).",
                numbers=[
                    (
                        f"x = {_f(r['x_m'], 'g')} m",
                        f"mean {_f(r['mean_m'], '.3g')} m ({_pct(r['mean_ratio'])} %), "
                        f"max {_f(r['max_m'], '.3g')} m ({_pct(r['max_ratio'])} %), "
                        f"{r.get('n_reached', 'n/a')} of {n} members reached it",
                    )
                    for r in drift
                ],
                report=cmp,
            )
        )
    w = o["final_angular_speed_deg_s"]
    secs.append(
        ReportSection(
            "Final angular speed (Figure 5-6)",
            figures.get("angular_speed_histogram"),
            "Histogram (log-spaced bins, log axis) of the angular speed |omega| when the stop condition is "
            "reached.",
            quantiles=[("final angular speed", w)],
            quantile_unit="deg/s",
            report=[
                (
                    "centred around 100,000 deg/s, spread from about 50,000 to 250,000 deg/s.",
                    f"median {_f(w.get('median'), '.3g')} deg/s, p05-p95 {_f(w.get('p05'), '.3g')}-"
                    f"{_f(w.get('p95'), '.3g')} deg/s",
                )
            ],
        )
    )
    if figures.get("omega_body") or o.get("tumbling"):
        t = o.get("tumbling") or {}
        near = t.get("nearest_axis_fraction") or {}
        secs.append(
            ReportSection(
                "Tumbling (Figure 5-7)",
                figures.get("omega_body"),
                "Body-axis angular velocity over the late half of each flight with the principal axes I1 "
                "(max) "
                "to I3 (min). A member is 'max' or 'min' when omega keeps its sign along that axis and "
                "stays on "
                "average within 45 degrees of it (spin-precession about the axis), else 'other'.",
                numbers=[
                    (
                        "fraction max axis / min axis / other",
                        " / ".join(_f(t.get(k), ".2f") for k in
                                   ("fraction_max_axis", "fraction_min_axis", "fraction_other")),
                    ),
                    (
                        "nearest axis on average (max / mid / min)",
                        " / ".join(_f(near.get(k), ".2f") for k in ("max", "mid", "min")),
                    ),
                ],
                report=[
                    (
                        "rotation trajectories converge to near-circular orbits around the maximum and "
                        "minimum "
                        "principal axes and diverge about the middle one.",
                        f"{_f(100 * (t.get('fraction_max_axis') or 0), '.0f')} % about the max axis, "
                        f"{_f(100 * (t.get('fraction_min_axis') or 0), '.0f')} % about the min axis, "
                        f"{_f(100 * (t.get('fraction_other') or 0), '.0f')} % neither; on average nearest "
                        "the "
                        f"middle axis: {_f(100 * (near.get('mid') or 0), '.0f')} %",
                    )
                ],
            )
        )
    if figures.get("convergence") or o.get("convergence"):
        secs.append(
            ReportSection(
                "Convergence",
                figures.get("convergence"),
                "Quantiles of the distance over the first N members with 95 % percentile-bootstrap "
                "intervals: "
                "if the intervals at the full N are narrower than the precision you need, N is large enough.",
                numbers=[
                    (
                        f"N = {r['n']}",
                        "; ".join(
                            f"{k} {_f(r[k]['value'], '.4g')} [{_f(r[k]['low'], '.4g')}, "
                            f"{_f(r[k]['high'], '.4g')}]"
                            for k in ("p05", "median", "p95") if k in r
                        ) + " m",
                    )
                    for r in o.get("convergence", [])
                ],
            )
        )
    return secs


def _spin_sections(spin: list, st: dict, figures: dict) -> list[ReportSection]:
    def lab(r):
        return f"initial {_f(r['initial_angular_speed_deg_s'], 'g')} deg/s"

    rate = st.get("steady_tumbling_rate_deg_s")
    follows = st.get("follows_initial_from_deg_s")
    top = spin[-1]
    base = spin[0]
    fin_top = top["final_angular_speed_deg_s"]
    d0, d1 = base["distance_m"], top["distance_m"]
    return [
        ReportSection(
            "Initial angular speed sweep: final angular speed (Figure 5-9)",
            figures.get("spin_final_angular_speed"),
            "Final angular speed per initial angular speed (random axis, log axis); green diamonds: the "
            "initial value.",
            quantiles=[(lab(r), r["final_angular_speed_deg_s"]) for r in spin],
            quantile_unit="deg/s",
            numbers=[
                ("steady tumbling rate (median final, zero initial spin)", _f(rate, ".3g", "deg/s")),
                ("final rate follows the initial one from", _f(follows, "g", "deg/s")),
            ],
            report=[
                (
                    "steady tumbling rate about 1e5 deg/s; below it the final distributions are nearly "
                    "identical, "
                    "at 1e6 deg/s the final rate is centred on the initial one with a smaller spread.",
                    f"steady rate {_f(rate, '.3g')} deg/s; final rate follows the initial one from "
                    f"{_f(follows, 'g')} deg/s; at {_f(top['initial_angular_speed_deg_s'], 'g')} deg/s "
                    "median "
                    f"{_f(fin_top.get('median'), '.3g')} deg/s",
                )
            ],
        ),
        ReportSection(
            "Initial angular speed sweep: distance (Figure 5-10)",
            figures.get("spin_distance"),
            "Distance to the stop condition per initial angular speed.",
            quantiles=[(lab(r), r["distance_m"]) for r in spin],
            quantile_unit="m",
            report=[
                (
                    "nearly identical below the steady tumbling rate; at or above it a slightly larger "
                    "mean, a "
                    "much larger spread, and the skew turns from left to right.",
                    f"mean {_f(d0.get('mean'), '.3g')} m -> {_f(d1.get('mean'), '.3g')} m, p05-p95 width "
                    f"{_f(d0['p95'] - d0['p05'] if d0.get('p95') is not None else None, '.3g')} m -> "
                    f"{_f(d1['p95'] - d1['p05'] if d1.get('p95') is not None else None, '.3g')} m, skewness "
                    f"{_f(d0.get('skewness'), '+.2f')} -> {_f(d1.get('skewness'), '+.2f')} "
                    f"({lab(base)} -> {lab(top)})",
                )
            ],
        ),
    ]


def _size_sections(size: list, figures: dict) -> list[ReportSection]:
    d = size[0]["stop_distance_m"]

    def lab(r):
        return f"L = {_f(100 * r['length_m'], 'g')} cm"

    # the members that reached the stop distance: their final values are the values there
    sp = [_g(r, "at_stop_distance", "final_speed_m_s") or {} for r in size]
    dr = [_g(r, "at_stop_distance", "final_drift_m") or {} for r in size]
    an = [_g(r, "at_stop_distance", "final_angular_speed_deg_s") or {} for r in size]
    over = [
        None if r.get("one_dof_final_speed_m_s") is None or q.get("mean") is None
        else r["one_dof_final_speed_m_s"] - q["mean"]
        for r, q in zip(size, sp, strict=True)
    ]
    return [
        ReportSection(
            f"Size sweep: speed after {d:g} m (Figure 5-11)",
            figures.get("size_speed"),
            "Speed after the stop distance for geometrically similar fragments (mass s^3, inertia s^5, area "
            "s^2) with the 1DOF curve v(L) = v0 exp(-C/L) (eq. C.11) for the mean drag.",
            quantiles=[(lab(r), q) for r, q in zip(size, sp, strict=True)],
            quantile_unit="m/s",
            numbers=[
                (lab(r), f"1DOF {_f(r.get('one_dof_final_speed_m_s'), '.4g')} m/s, "
                         f"{_f(o, '+.3g')} m/s above the mean")
                for r, o in zip(size, over, strict=True)
            ],
            report=[
                (
                    "speed decreases with decreasing size; the distributions are left skewed; the 1DOF curve "
                    "slightly over-predicts the mean.",
                    f"median {_f(sp[0].get('median'), '.4g')} m/s at {lab(size[0])} to "
                    f"{_f(sp[-1].get('median'), '.4g')} m/s at {lab(size[-1])}; skewness "
                    f"{' / '.join(_f(q.get('skewness'), '+.2f') for q in sp)}; 1DOF above the mean by "
                    f"{' / '.join(_f(o, '.3g') for o in over)} m/s",
                )
            ],
        ),
        ReportSection(
            f"Size sweep: lateral drift after {d:g} m (Figure 5-12)",
            figures.get("size_drift"),
            f"Lateral drift sqrt(y^2+z^2) when each scaled fragment has flown {d:g} m downrange.",
            quantiles=[(lab(r), q) for r, q in zip(size, dr, strict=True)],
            quantile_unit="m",
            report=[
                (
                    "smaller fragments drift slightly more on average and spread more; from about 3 cm up "
                    "the "
                    "drift distribution stays almost the same.",
                    "mean " + " / ".join(f"{_f(q.get('mean'), '.3g')}" for q in dr) + " m; p05-p95 width "
                    + " / ".join(
                        _f(q["p95"] - q["p05"] if q.get("p95") is not None else None, ".3g") for q in dr
                    )
                    + f" m ({lab(size[0])} to {lab(size[-1])})",
                )
            ],
        ),
        ReportSection(
            f"Size sweep: angular speed after {d:g} m (Figure 5-13)",
            figures.get("size_angular_speed"),
            f"Angular speed |omega| when each scaled fragment has flown {d:g} m downrange.",
            quantiles=[(lab(r), q) for r, q in zip(size, an, strict=True)],
            quantile_unit="deg/s",
            report=[
                (
                    "angular speed decreases with increasing size; the unscaled 4.4 cm fragment turns at "
                    "about "
                    "60,000 deg/s after 25 m.",
                    "median " + " / ".join(_f(q.get("median"), ".3g") for q in an)
                    + f" deg/s ({lab(size[0])} to {lab(size[-1])})",
                )
            ],
        ),
    ]


def write_study_report(path, summary: dict, figures: dict) -> Path:
    """The study page from ``summary.json``'s dict and the figure paths.

    Parameters
    ----------
    path : output HTML file
    summary : the dict written as ``summary.json`` (keys ``fragment``, ``runtime`` required;
        ``orientation_study``, ``spin_study``, ``size_study``, ``cases``, ``warnings`` optional)
    figures : dict key -> PNG path; keys trajectories, velocity_distance, distance_histogram,
        drift, angular_speed_histogram, omega_body, convergence, spin_final_angular_speed,
        spin_distance, size_speed, size_drift, size_angular_speed (missing ones are skipped)
    """
    secs: list[ReportSection] = []
    o = summary.get("orientation_study")
    if o:
        secs.extend(_orientation_sections(o, figures))
    spin = summary.get("spin_study") or []
    if spin:
        secs.extend(_spin_sections(spin, summary.get("steady_tumbling") or {}, figures))
    size = summary.get("size_study") or []
    if size:
        secs.extend(_size_sections(size, figures))
    outputs = summary.get("outputs") or {}
    footer = [
        ("reproduce", f"fragmodel study {summary.get('source')} --out DIR (same seed, same numbers)"),
        (
            "re-fly one member",
            "EnsembleSpec.from_dict(summary['cases'][case], fragment, table) then run_members(spec, [i]); "
            "member i of a case is row member_index = i of that case in the members table",
        ),
        ("numbers", "summary.json (every number on this page)"),
        ("members", ", ".join(outputs.get("members", ["members.parquet", "members.csv"]))
         + " (one row per member and case: inputs and results)"),
    ]
    if outputs.get("figures"):
        footer.append(("figures", ", ".join(outputs["figures"].values())))
    return write_report_html(
        path,
        "Fragment trajectory study (report section 5)",
        "Monte Carlo ensembles of 6DOF trajectories of one fragment: the analyses of section 5 of the "
        "Sandia report, recomputed with this project's coefficient model. Each figure has its key numbers "
        "beside it and the report's statement next to this run's corresponding numbers. "
        + REPORT_CONDITIONS,
        secs,
        summary.get("inputs", {}),
        _run_rows(summary),
        warnings=summary.get("warnings", []),
        footer_rows=footer,
    )
