"""Subcommand of `fragmodel` for fragmodel.hazard: ``fragmodel hazard``."""

from __future__ import annotations

import json
import math

_DESCRIPTION = """\
Run a fragment hazard study from a TOML file: sample the fragments of a detonation, fly each
member (a simulated fragment standing for many real ones) as a full 6DOF trajectory to the
ground, and give the densities of hazardous fragments in flight and on the ground and the
hazardous fragment distance (HFD) with 95 % bootstrap intervals, beside TP-12's closed form
and the DoD / 14 CFR 420 default ("policy") distance.

Units: SI, named in every key (m, m/s, kg, kg/m^3, s, J); angles in degrees (deg); densities
in fragments per m^2 (m^-2). Frame: origin at the item's centre, x east, y north, z up; the
ground is z = -height_m; azimuths counter-clockwise from east.

Sections of CONFIG.toml (defaults in brackets; all but [source] optional):
  [source]     kind = "cylinder" | "zones" | "isotropic"
               cylinder: inner_diameter_m, wall_thickness_m, length_m, casing_density_kg_m3,
                 charge_density_kg_m3, explosive ("TNT", "Comp B", ...) or gurney_m_s (m/s) and
                 mott_b (lb^(1/2) in^(-7/6)); axis [0, 0, 1], height_m [1.0],
                 belt_half_width_deg [15], taylor_deflection [true], detonation_speed_m_s,
                 tnt_equivalence
               zones: csv = "zones.csv" (relative to the TOML; columns theta1_deg, theta2_deg,
                 count, speed_m_s, mott_mu_kg or masses_kg), axis, height_m, net_explosive_weight_kg
               isotropic (validation): n_fragments, mass_kg, speed_m_s, height_m [0]
  [[shapes]]   kind = "example" | "chunky" | "plate" | "rod" | "mesh" | "catalogue" (fragment_id,
               aero_database_id: a stored fragment, flown by `fragcat hazard submit`); fraction [1] (shares,
               normalised); seed [0] (synthetic kinds); mesh, length_unit (mesh);
               density_kg_m3 [7800]; table = "T.npz" (else built); name   [one example shape]
  [aero]       kind = "table" | "none" | "constant_drag" ["table"]; mach [0.01, 0.5, 0.8, 1.2, 2, 3,
               4.5, 6.5, 9] (below 1.2 extrapolated, flagged); step_deg [15]; rate_damping
               [true]; cd (constant_drag, on the presented area S/4)
  [flight]     gravity [true]; atmosphere "standard" | "constant" ["standard"]; ground [true];
               time_s [120]; step "scaled" | "fixed" ["scaled"]; lengths_per_step [8.0],
               rad_per_step [0.8], dt_max_s [0.01] (scaled); dt_s [1e-5] (fixed);
               angular_speed_deg_s [0] (deg/s: a number, or [lo, hi] uniform; random axis)
  [ensemble]   n [10000] members; seed [1]
  [grid]       r_min_m [5], r_max_m [5000] (m); growth [0.10] (ring edges r_min (1+growth)^k);
               sectors [12]; inflight_band_deg [-10, 10] (elevation band counted in flight)
  [criteria]   set "hazardous" (78.64 J, 1 per 55.742 m^2) | "injury" (14.91 J) | "custom";
               energy_j (J), density_m2 (m^-2) override the set's; presented_area_m2 [0.58]
               (m^2); p_hit [0.01] (the P(hit) whose range is reported)
  [output]     bootstrap [200] (resamples for the 95 % intervals; 0 = none)

Files written into --out:
  hazard.json        every number (HFD: hfd_m.value, hfd_m.ci95, hfd_m.by_sector; tp12.hfd_m,
                     policy.hfd_m; source.n_fragments, source.mott.mu_kg; warnings; config)
  hazard.nc          netCDF maps over (range_m, azimuth_deg): inflight_density_m2,
                     hazardous_inflight_density_m2, ground_density_m2, hazardous_ground_density_m2
                     (m^-2), p_hit (1), cell_area_m2 (m^2)
  members.parquet    one row per member: weight, mass, launch, stop reason, impact, and its
                     crossings as list columns (cross_range_m, cross_energy_j, ...)
  crossings.parquet  one row per member and range sphere crossed: time, speed, energy, angles
  fig_*.png, report.html   the figures and one self-contained page

Examples:
  fragmodel hazard examples/hazard-isotropic.toml --out hazard-iso-out
  fragmodel hazard examples/hazard-cylinder.toml --out hazard-cyl-out --n 10000"""


def register(subparsers) -> None:
    """Add this package's subcommands to the `fragmodel` parser."""
    import argparse

    p = subparsers.add_parser(
        "hazard",
        help="fragment hazard study (densities, hazardous fragment distance) from a hazard TOML file",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=_DESCRIPTION,
    )
    p.add_argument("config", metavar="CONFIG.toml", help="hazard study file (see examples/hazard-*.toml)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory (created; files overwritten)")
    p.add_argument("--json", action="store_true",
                   help="print hazard.json to stdout instead of a short summary")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="cores (threads) for the flights (default: all local cores)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bar (it is shown only when stderr is a terminal anyway)")
    p.add_argument("--n", type=int, default=None, metavar="N", help="members (overrides [ensemble] n)")
    p.add_argument("--seed", type=int, default=None, metavar="S",
                   help="root seed (overrides [ensemble] seed)")
    p.set_defaults(func=_hazard)


def _hazard(args) -> int:
    from pathlib import Path

    from fragmodel.hazard.config import load_hazard
    from fragmodel.hazard.output import write_hazard_outputs
    from fragmodel.hazard.run import run_hazard

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    if args.n is not None and args.n < 1:
        raise ValueError(f"--n must be a positive integer (members), got {args.n}")
    if args.seed is not None and args.seed < 0:
        raise ValueError(f"--seed must be a non-negative integer, got {args.seed}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    cfg = load_hazard(args.config).with_overrides(n=args.n, seed=args.seed)
    progress = False if args.no_progress else None  # None: a bar when stderr is a terminal
    result = run_hazard(cfg, progress=progress, workers=args.workers)
    files = write_hazard_outputs(result, out)
    if args.json:
        print(files["json"].read_text(encoding="utf-8"), end="")
        return 0
    print(_short(json.loads(files["json"].read_text(encoding="utf-8")), str(out)))
    return 0


def _m(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "not reached"
    return f"{float(v):.4g} m"


def _ci(ci) -> str:
    if not ci or len(ci) != 2 or ci[0] is None or ci[1] is None:
        return ""
    return f" (95 %: {float(ci[0]):.4g}-{float(ci[1]):.4g} m)"


def _short(s: dict, out: str) -> str:
    """The default summary: HFD with its interval, the baselines, the warnings, the files."""
    src = s.get("source") or {}
    h = s.get("hfd_m") or {}
    n0 = float(src.get("n_fragments") or 0)
    lines = [f"hazard study: {src.get('kind')} source, N0 = {n0:.5g} fragments "
             f"at {float(src.get('initial_speed_m_s') or 0):.4g} m/s; {s.get('n_members')} members, "
             f"seed {s.get('seed')}"]
    lines.append(f"HFD (hazardous fragment distance): {_m(h.get('value'))}{_ci(h.get('ci95'))}")
    by = [_m(v).replace(" m", "") for v in h.get("by_sector") or []]
    if by:
        lines.append(f"  by sector (from east, counter-clockwise): {', '.join(by)} m")
    ph = s.get("p_hit_range_m") or {}
    p = ((s.get("config") or {}).get("criteria") or {}).get("p_hit")
    if ph:
        lines.append(f"range for P(hit) = {p}: {_m(ph.get('value'))}{_ci(ph.get('ci95'))}")
    fu = s.get("furthest_hazardous_m") or {}
    if fu:
        lines.append(f"furthest hazardous fragment: {_m(fu.get('value'))}{_ci(fu.get('ci95'))}")
    for label, key in (("TP-12 closed form", "tp12"), ("policy (DoD / 14 CFR 420 default)", "policy")):
        b = s.get(key) or {}
        if b.get("hfd_m") is None:
            lines.append(f"{label}: n/a" + (f" ({b['note']})" if b.get("note") else ""))
        else:
            lines.append(f"{label}: {_m(b['hfd_m'])}")
    warns = s.get("warnings") or []
    for w in warns:
        lines.append(f"warning: {w}")
    names = ", ".join((s.get("outputs") or {}).values()) or "hazard.json, hazard.nc, members.parquet"
    lines.append(f"files in {out}/: {names}")
    return "\n".join(lines)
