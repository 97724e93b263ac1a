"""Subcommands of `fragmodel` for fragmodel.ensemble: ``fragmodel study``."""

from __future__ import annotations

import json
import sys


def register(subparsers) -> None:
    """Add this package's subcommands to the `fragmodel` parser."""
    import argparse

    p = subparsers.add_parser(
        "study",
        help="run Monte Carlo ensembles and the report's section-5 analyses from a study TOML file",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="""\
Run the analyses of a study file and write into --out: the figures (PNG), report.html (one
self-contained page), summary.json and members.parquet / members.csv (every member's inputs and
results). Units are in every key name: SI (m, m/s, kg, s), angular speeds in deg/s in
summary.json and rad/s in the members table.

Study file = the `fragmodel fly` TOML format ([fragment], [aero], [initial], [stop],
[environment], [integrator], [output]) plus:
  [ensemble]   n, seed, attitude = "uniform" | "fixed", angular_speed_deg_s (number or
               {kind = "uniform"|"loguniform"|"lognormal"|"normal"|"list"|"fixed", ...}; random
               axis), speed_sigma_m_s, direction_cone_deg, scale (size factor)
  [analyses]   orientation = true, tumbling = true, drift_stations_m = [20, 40, ...],
               bootstrap = 1000 (resamples, or false), history_points, trajectories_plotted
  [analyses.spin]  speeds_deg_s = [0, 1e3, 1e4, 1e5, 1e6]
  [analyses.size]  lengths_m = [0.01, ..., 0.05], stop_distance_m = 25.0

Example (the whole of section 5, `make demo`):
  fragmodel study examples/report-study.toml --out demo-out""",
    )
    p.add_argument("config", metavar="CONFIG.toml", help="study file (see examples/report-study.toml)")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory (created; files overwritten)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="cores (threads) for the trajectory integrations (default: all local "
                        "cores for batches over 16 members, one for smaller ones)")
    p.add_argument("--json", action="store_true",
                   help="print summary.json to stdout instead of a short summary")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress bars (they are shown only when stderr is a terminal anyway)")
    p.set_defaults(func=_study)


def _study(args) -> int:
    from pathlib import Path

    from fragmodel.ensemble.study import load_study, run_study

    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be a positive integer, got {args.workers}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out}: exists and is not a directory")
    cfg = load_study(args.config)
    tty = sys.stderr.isatty()
    progress = False if args.no_progress else None

    def log(msg: str) -> None:
        if tty or msg.startswith("warning"):
            print(msg, file=sys.stderr, flush=True)

    summary = run_study(cfg, args.out, workers=args.workers, progress=progress, log=log)
    if args.json:
        print(json.dumps(summary, indent=2, allow_nan=False))
        return 0
    print(_short(summary, args.out))
    return 0


def _fmt(q, unit: str, fmt: str = ".4g") -> str:
    if not q or q.get("median") is None:
        return "n/a"
    return (f"median {q['median']:{fmt}} {unit} (p05 {q['p05']:{fmt}}, p95 {q['p95']:{fmt}}, "
            f"min {q['min']:{fmt}}, max {q['max']:{fmt}}; skewness {q['skewness']:+.2f})")


def _num(v, fmt: str) -> str:
    """A number of the summary (None where no member reached the quantity) for the short text."""
    return "n/a" if v is None else format(v, fmt)


def _short(s: dict, out: str) -> str:
    lines = [f"study {s['source']} -> {out}/ (report.html, summary.json, members.parquet, members.csv)"]
    o = s.get("orientation_study")
    if o:
        lines.append(f"orientation ({o['n']} members): distance {_fmt(o['distance_m'], 'm')}")
        lines.append(f"  final angular speed {_fmt(o['final_angular_speed_deg_s'], 'deg/s', '.3g')}")
        for r in o["lateral_drift"]:
            if r["mean_ratio"] is not None:
                lines.append(f"  drift at {r['x_m']:g} m: mean {100 * r['mean_ratio']:.2f} %, "
                             f"max {100 * r['max_ratio']:.2f} % of x ({r['n_reached']} members)")
        if o.get("tumbling"):
            t = o["tumbling"]
            lines.append(f"  tumbling: max axis {t['fraction_max_axis']:.2f}, "
                         f"min axis {t['fraction_min_axis']:.2f}, other {t['fraction_other']:.2f}")
    for r in s.get("spin_study") or []:
        lines.append(f"spin {r['initial_angular_speed_deg_s']:g} deg/s: distance median "
                     f"{_num(r['distance_m']['median'], '.4g')} m, final angular speed median "
                     f"{_num(r['final_angular_speed_deg_s']['median'], '.3g')} deg/s")
    st = s.get("steady_tumbling")
    if st and st.get("steady_tumbling_rate_deg_s") is not None:
        lines.append(f"steady tumbling rate {st['steady_tumbling_rate_deg_s']:.3g} deg/s")
    for r in s.get("size_study") or []:
        tag = f"{r['stop_distance_m']:g}m"
        q = r["at_stop_distance"]["final_speed_m_s"]
        one = r.get("one_dof_final_speed_m_s")
        lines.append(f"size {100 * r['length_m']:g} cm: speed at {tag} median "
                     f"{_num(q['median'], '.4g')} m/s, mean {_num(q['mean'], '.4g')} m/s "
                     f"({r['n_reached']} of {r['n']} reached {tag})"
                     + (f", 1DOF {one:.4g} m/s" if one is not None else ""))
    rt = s["runtime"]
    lines.append(f"runtime {rt['wall_s']:.1f} s ({rt['trajectories']} trajectories, {rt['steps']} steps, "
                 f"integration {rt['integration_wall_s']:.1f} s, table {rt['table_build_s']:.1f} s)")
    return "\n".join(lines)
