"""A hazard study's ``report.html``: one self-contained page, in the study page's style
(:func:`fragmodel.report.page.write_report_html`: figures embedded as base64, no external assets).

Layout: the warnings first (in a box); what was run (the source with N0, the initial speed,
Mott's mu and mean mass, the charge and casing masses; the shapes; the member count and seed;
how the flights ended, and how many left the tables' Mach range or went subsonic); the
distances with their 95 % intervals (HFD overall and by sector, the range for the chosen
P(hit), the furthest hazardous fragment) with the baselines beside them (TP-12's closed form;
the DoD / 14 CFR 420 default distance, labelled policy); the convergence (the first n/4 members
against all n); each figure with a one-line caption; the configuration as parsed.

Every number comes from ``hazard.json``'s dict; the page computes nothing but unit conversions.
"""

from __future__ import annotations

import math
from pathlib import Path

from fragmodel.report.page import ReportSection, _f, _g, write_report_html

__all__ = ["write_hazard_report", "FIGURE_CAPTIONS"]

#: One-line caption of each figure (keys of :data:`fragmodel.plots.hazard.FIGURE_FILES`).
FIGURE_CAPTIONS = {
    "hazard_map": "Hazardous in-flight density on the in-flight band of the range spheres by ring and "
                  "azimuth sector (log colours), the criterion's contour (white), the HFD by sector (orange "
                  "arcs) and overall (black circle), TP-12's and the policy distance (dashed).",
    "density_range": "Hazardous in-flight density against range, by sector (thin) and pooled (black, with "
                     "its 95 % bootstrap band), against the criterion (dotted) and TP-12's closed form "
                     "(dashed).",
    "energy_range": "Kinetic energy of a sample of members at each range sphere they cross (lines) and at "
                    "impact (dots), against the hazardous energy (dashed).",
    "mass_distribution": "The members' masses as weighted counts N(>m) of real fragments heavier than m, "
                         "against Mott's distribution N0 exp(-(m/mu)^beta).",
}

_FIGURE_TITLES = {
    "hazard_map": "Map of the hazardous in-flight density",
    "density_range": "Hazardous density against range",
    "energy_range": "Kinetic energy against range",
    "mass_distribution": "Fragment masses against Mott",
}


def _num(v) -> float | None:
    if v is None:
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _dist(v, ci=None) -> str:
    """``123 m (95 %: 110-140 m)``; "not reached" for a missing value."""
    x = _num(v)
    if x is None:
        return "not reached on the grid"
    txt = f"{_f(x, '.4g')} m"
    if ci and len(ci) == 2 and _num(ci[0]) is not None and _num(ci[1]) is not None:
        txt += f" (95 %: {_f(ci[0], '.4g')}-{_f(ci[1], '.4g')} m)"
    return txt


def _flag(d: dict) -> str:
    """A distance block's flag (e.g. still above the criterion at the last ring), as text."""
    if isinstance(d, dict) and d.get("status") == "beyond_grid":
        return "; still above the criterion at the last ring: the distance lies beyond the grid"
    for key in ("flag", "flags", "note"):
        v = d.get(key) if isinstance(d, dict) else None
        if v:
            return f"; {v if isinstance(v, str) else ', '.join(map(str, v))}"
    return ""


def _grams(kg, fmt: str = ".4g") -> str:
    x = _num(kg)
    return "n/a" if x is None else f"{_f(1e3 * x, fmt)} g"


def _onoff(v) -> str:
    return "on" if v else "off"


def _source_rows(src: dict) -> list[tuple[str, str]]:
    kind = src.get("kind")
    rows = []
    head = {"cylinder": "cased cylinder", "zones": "emission zones", "isotropic": "isotropic (validation)"}
    parts = [head.get(str(kind), str(kind))]
    if src.get("explosive"):
        parts.append(f"explosive {src['explosive']}")
    if src.get("casing_mass_kg") is not None:
        parts.append(f"casing {_f(src['casing_mass_kg'], '.4g')} kg")
    if src.get("charge_mass_kg") is not None:
        parts.append(f"charge {_f(src['charge_mass_kg'], '.4g')} kg")
    if src.get("net_explosive_weight_kg") is not None:
        parts.append(f"net explosive weight {_f(src['net_explosive_weight_kg'], '.4g')} kg TNT "
                     f"(equivalence {_f(src.get('tnt_equivalence'), '.3g')})")
    if src.get("gurney_m_s") is not None:
        parts.append(f"Gurney sqrt(2E) {_f(src['gurney_m_s'], '.4g')} m/s")
    if src.get("height_m") is not None:
        parts.append(f"height {_f(src['height_m'], 'g')} m")
    rows.append(("source", ", ".join(parts)))
    rows.append(("fragments N0", f"{_f(src.get('n_fragments'), '.5g')} real fragments"))
    fastest = " (the fastest zone's)" if kind == "zones" else ""
    rows.append(("initial speed V0", f"{_f(src.get('initial_speed_m_s'), '.4g')} m/s{fastest}"))
    mott = src.get("mott")
    if isinstance(mott, dict) and mott:
        rows.append(("Mott distribution", f"mu {_grams(mott.get('mu_kg'))}, mean mass "
                                          f"{_grams(mott.get('mean_mass_kg'))}, B "
                                          f"{_f(mott.get('b'), '.4g')} lb^(1/2) in^(-7/6), "
                                          f"beta {_f(mott.get('beta'), 'g')}"))
    elif kind == "isotropic":
        m = src.get("mass_kg")
        if m is not None and not isinstance(m, list):
            rows.append(("fragment mass", f"{_grams(m)} (all fragments)"))
    zones = src.get("zones") or []
    if kind == "zones" and zones:
        rows.append(("zones", "; ".join(
            f"{_f(z.get('theta1_deg'), 'g')}-{_f(z.get('theta2_deg'), 'g')} deg: "
            f"{_f(z.get('count'), '.4g')} at {_f(z.get('speed_m_s'), '.4g')} m/s"
            for z in zones if isinstance(z, dict))))
    return rows


def _shape_text(shapes: list, config_shapes: list, counts: dict) -> str:
    def pct(x) -> str:
        return f"{_f(100 * (x or 0), '.3g')} %"

    if not shapes:
        return "; ".join(f"{s.get('name')} ({s.get('kind')}, {pct(s.get('fraction'))})"
                         for s in config_shapes if isinstance(s, dict))
    out = []
    for s in shapes:
        if not isinstance(s, dict):
            continue
        t = f"{s.get('name')} ({s.get('kind')}, {pct(s.get('fraction'))}"
        n = s.get("members", counts.get(str(s.get("name"))))
        if n is not None:
            t += f", {n} members"
        if s.get("mass_kg") is not None:
            t += f", {_grams(s['mass_kg'])} at its own size"
        aero = s.get("aero") or {}
        if aero.get("kind") == "table" and aero.get("mach"):
            t += (f", table Mach {_f(min(aero['mach']), 'g')}-{_f(max(aero['mach']), 'g')}, computed "
                  f"from {_f(aero.get('computed_mach_min'), 'g')}")
        out.append(t + ")")
    return "; ".join(out)


def _aero_text(aero: dict) -> str:
    kind = aero.get("kind")
    if kind == "table":
        mach = ", ".join(_f(m, "g") for m in aero.get("mach", []))
        return (f"coefficient tables, Mach {mach} (below 1.2 extrapolated, flagged), "
                f"{_f(aero.get('step_deg'), 'g')} deg grid, rate damping {_onoff(aero.get('rate_damping'))}")
    if kind == "none":
        return "none (vacuum)"
    return f"constant drag C_D = {_f(aero.get('cd'), 'g')} on S/4"


def _flight_text(fl: dict) -> str:
    w = fl.get("angular_speed_deg_s")
    spin = f"{_f(w[0], 'g')}-{_f(w[1], 'g')} deg/s uniform" if isinstance(w, list) else f"{_f(w, 'g')} deg/s"
    if fl.get("step") == "scaled":
        step = (f"scaled step ({_f(fl.get('lengths_per_step'), 'g')} lengths, "
                f"{_f(fl.get('rad_per_step'), 'g')} rad, at most {_f(fl.get('dt_max_s'), 'g')} s)")
    else:
        step = f"fixed step {_f(fl.get('dt_s'), 'g')} s"
    return (f"{fl.get('atmosphere')} atmosphere, gravity {_onoff(fl.get('gravity'))}, ground "
            f"{_onoff(fl.get('ground'))}, time limit {_f(fl.get('time_s'), 'g')} s, {step}; initial "
            f"angular speed {spin} about a random axis, random attitude")


def _ends_text(f: dict) -> str:
    reasons = ", ".join(f"{k} {v}" for k, v in sorted((f.get("stop_reasons") or {}).items()))
    return (f"{reasons or 'n/a'}; landed {f.get('landed')}; left the tables' Mach range "
            f"{f.get('mach_clamped')}; below the lowest computed Mach (subsonic) {f.get('subsonic')}; "
            f"median flight time {_f(f.get('time_s_median'), '.3g')} s; {f.get('steps_total')} steps")


def _grid_text(g: dict) -> str:
    band = g.get("inflight_band_deg") or [None, None]
    return (f"rings from {_f(g.get('r_min_m'), 'g')} m to {_f(g.get('r_max_m'), 'g')} m, each "
            f"{_f(100 * (g.get('growth') or 0), 'g')} % wider; {g.get('sectors')} azimuth sectors "
            f"(counter-clockwise from east); in-flight band {_f(band[0], 'g')} to {_f(band[1], 'g')} deg "
            "of elevation")


def _criteria_text(c: dict) -> str:
    q = _num(c.get("density_m2"))
    return (f"{c.get('name')}: hazardous at >= {_f(c.get('energy_j'), '.4g')} J; the distance is where "
            f"the density falls to {_f(q, '.4g')} m^-2 (1 per {_f(1 / q if q else None, '.5g')} m^2); "
            f"person {_f(c.get('presented_area_m2'), 'g')} m^2")


def _run_rows(s: dict) -> list[tuple[str, str]]:
    cfg = s.get("config") or {}
    rows: list[tuple[str, str]] = []
    if s.get("study_file"):
        rows.append(("study file", str(s["study_file"])))
    rows.extend(_source_rows(s.get("source") or {}))
    rows.append(("shapes", _shape_text(s.get("shapes") or [], cfg.get("shapes") or [],
                                       s.get("members_by_shape") or {})))
    if cfg.get("aero"):
        rows.append(("aerodynamics", _aero_text(cfg["aero"])))
    if cfg.get("flight"):
        rows.append(("flights", _flight_text(cfg["flight"])))
    rows.append(("members, seed", f"{s.get('n_members')} members; root seed {s.get('seed')} (member i: "
                                  "SeedSequence(seed, spawn_key=(i,)))"))
    if s.get("flights"):
        rows.append(("how the flights ended", _ends_text(s["flights"])))
    if cfg.get("grid"):
        rows.append(("grid", _grid_text(cfg["grid"])))
    if s.get("criteria"):
        rows.append(("criteria", _criteria_text(s["criteria"])))
    t = s.get("timing_s") or {}
    if t:
        rows.append(("run time", ", ".join(f"{k} {_f(v, '.3g')} s" for k, v in t.items())))
    return rows


def _policy_text(po: dict) -> str:
    txt = _dist(po.get("hfd_m"))
    if po.get("hfd_ft"):
        txt += f" = {_f(po['hfd_ft'], '.4g')} ft"
    if po.get("net_explosive_weight_lb"):
        txt += f" for {_f(po['net_explosive_weight_lb'], '.4g')} lb NEW"
    for key in ("source", "note"):
        if po.get(key):
            txt += f"; {po[key]}"
    return txt


def _distance_section(s: dict, figures: dict) -> ReportSection:
    h = s.get("hfd_m") or {}
    ph = s.get("p_hit_range_m") or {}
    fu = s.get("furthest_hazardous_m") or {}
    tp = s.get("tp12") or {}
    p_target = _g(s, "config", "criteria", "p_hit")
    hfd = _dist(h.get("value"), h.get("ci95")) + _flag(h)
    if h.get("n_members") is not None:
        hfd += f"; set by {h['n_members']} members"
    tp_txt = _dist(tp.get("hfd_m")) + (f" ({tp['branch']} branch)" if tp.get("branch") else "")
    for key in ("flag", "note"):
        if tp.get(key):
            tp_txt += f"; {tp[key]}"
    rows = [
        ("HFD, all sectors (this study)", hfd),
        ("TP-12 closed form", tp_txt),
        ("policy (DoD / 14 CFR 420 default distance)", _policy_text(s.get("policy") or {})),
        (f"range where P(hit) falls to {_f(p_target, 'g')}" if p_target is not None else "range for P(hit)",
         _dist(ph.get("value"), ph.get("ci95")) + _flag(ph)),
        ("furthest hazardous fragment", _dist(fu.get("value"), fu.get("ci95")) + _flag(fu)),
    ]
    by = h.get("by_sector") or []
    ci = h.get("by_sector_ci95") or [None] * len(by)
    status = h.get("by_sector_status") or [None] * len(by)
    ns = len(by)
    for k, (v, c, st) in enumerate(zip(by, ci, status, strict=False)):
        beyond = "; beyond the grid (above the criterion at the last ring)" if st == "beyond_grid" else ""
        rows.append((f"HFD, sector {360.0 * k / ns:g}-{360.0 * (k + 1) / ns:g} deg", _dist(v, c) + beyond))
    return ReportSection("Distances and baselines", figures.get("hazard_map"), FIGURE_CAPTIONS["hazard_map"],
                         numbers=rows)


def _convergence_section(s: dict) -> ReportSection | None:
    c = s.get("convergence") or {}
    ns = c.get("n") or []
    if not ns:
        return None
    vals = c.get("hfd_m") or [None] * len(ns)
    cis = c.get("ci95") or [None] * len(ns)
    rows = [(f"HFD with the first {n} members", _dist(v, ci))
            for n, v, ci in zip(ns, vals, cis, strict=False)]
    return ReportSection(
        "Convergence", None,
        "The HFD from the first quarter of the members (a study of n/4) beside all of them: if it lies "
        "inside the interval of all n, and the interval is narrower than the precision needed, n is large "
        "enough.",
        numbers=rows)


def _figure_numbers(name: str, s: dict) -> list[tuple[str, str]]:
    if name == "density_range":
        out = [("criterion", f"{_f(_g(s, 'criteria', 'density_m2'), '.4g')} m^-2")]
        formula = _g(s, "tp12", "formula")
        if formula:
            out.append(("TP-12 formula", str(formula)))
        return out
    if name == "energy_range":
        return [("hazardous energy", f"{_f(_g(s, 'criteria', 'energy_j'), '.4g')} J")]
    out = [("N0", _f(_g(s, "source", "n_fragments"), ".5g"))]
    mott = _g(s, "source", "mott") or {}
    if mott:
        out.append(("Mott mu, mean mass", f"{_grams(mott.get('mu_kg'))}, {_grams(mott.get('mean_mass_kg'))}"))
    return out


def write_hazard_report(result_or_summary, figures: dict, path) -> Path:
    """Write the page.

    Parameters
    ----------
    result_or_summary : a :class:`fragmodel.hazard.result.HazardResult` (its ``to_summary()`` is
        used) or ``hazard.json``'s dict
    figures : dict figure name -> PNG path (names of :data:`fragmodel.plots.hazard.FIGURE_FILES`;
        missing ones are skipped)
    path : output HTML file

    Returns
    -------
    Path of the page
    """
    s = result_or_summary
    if not isinstance(s, dict):
        s = dict(s.to_summary())
        s.setdefault("study_file", getattr(result_or_summary.config, "path", None))
    figures = {k: Path(v) for k, v in (figures or {}).items() if v is not None}
    secs = [_distance_section(s, figures)]
    conv = _convergence_section(s)
    if conv is not None:
        secs.append(conv)
    for name in ("density_range", "energy_range", "mass_distribution"):
        if name in figures:
            secs.append(ReportSection(_FIGURE_TITLES[name], figures[name], FIGURE_CAPTIONS[name],
                                      numbers=_figure_numbers(name, s)))
    outputs = s.get("outputs") or {}
    footer = [
        ("reproduce", f"fragmodel hazard {s.get('study_file') or 'CONFIG.toml'} --out DIR --n "
                      f"{s.get('n_members')} --seed {s.get('seed')} (same seed, same numbers)"),
        ("numbers", "hazard.json (every number on this page); hazard.nc (the maps)"),
        ("members", "members.parquet (one row per member: weights, launch, impacts), crossings.parquet (one "
                    "row per member and range sphere crossed)"),
    ]
    if outputs:
        footer.append(("files", ", ".join(str(v) for v in outputs.values())))
    return write_report_html(
        path,
        "Fragment hazard study",
        "Fragments of a detonation flown as a Monte Carlo ensemble of 6DOF trajectories: the densities of "
        "hazardous fragments in flight and on the ground, and the hazardous fragment distance (HFD), with "
        "95 % bootstrap intervals over the members, beside TP-12's closed form and the policy default "
        "distance.",
        secs,
        s.get("config") or {},
        _run_rows(s),
        warnings=s.get("warnings") or [],
        footer_rows=footer,
    )
