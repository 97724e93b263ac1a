"""``fragmodel fly``: one 6DOF trajectory from a TOML configuration."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

FLY_HELP = """\
Fly one trajectory described by a TOML file (see examples/fly-constant.toml and
examples/fly-example.toml). Sections: [fragment] (example = true; or mesh, length_unit,
density_kg_m3; or mass_kg/mass_g and inertia_kg_m2/inertia_g_cm2), [aero] (method = "newtonian"
with mach and step_deg, "table" with a .npz or .csv table path (moments moved to the centre of
mass), "constant" with cd and reference_area_m2, or "none"), [initial] (velocity_m_s inertial,
attitude/quaternion/euler_deg, angular velocity in body axes in rad/s or deg/s), [stop]
(horizontal_speed_m_s, speed_m_s, distance_m, ground, time_s: the first reached wins),
[environment] (atmosphere "constant" (298 K, 101325 Pa) or "standard" (US 1976), gravity,
start_altitude_m, wind_m_s), [integrator] (method "rk4" with dt_s, or "adaptive" with rtol,
atol) and [output] (drift_stations_m in m, history_every in steps).

Inertial axes: x downrange (initial flight direction), z up. Output: SI units, angular speed also
in deg/s.
"""


def register(subparsers) -> None:
    """Add this package's subcommands to the `fragmodel` parser."""
    p = subparsers.add_parser("fly", help="fly one 6DOF trajectory from a TOML configuration",
                              description=FLY_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("config", metavar="CONFIG.toml", help="fly configuration (TOML)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON (SI units, keys such as "
                                                       "time_s, distance_m, final_speed_m_s)")
    p.add_argument("--history", metavar="FILE.csv",
                   help="write the time history as CSV (columns time_s, x_m .. z_m, vx_m_s .. vz_m_s, "
                        "qw .. qz, p_rad_s .. r_rad_s); every [output] history_every steps (default 10)")
    p.set_defaults(func=_fly_command)


def _progress(desc: str):
    if not sys.stderr.isatty():
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=0, desc=desc, unit="dir", file=sys.stderr)

    def update(done, total):
        bar.total = total
        bar.n = done
        bar.refresh()

    return update, bar


def _fly_command(args) -> int:
    import dataclasses
    import warnings

    from fragmodel.aero.table import MachClampWarning
    from fragmodel.flight import HISTORY_COLUMNS, Body, fly
    from fragmodel.flight.toml import load_fly_config

    progress, bar = _progress("coefficient table")
    try:
        cfg = load_fly_config(args.config, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    flight = cfg.flight
    if args.history and flight.history_every == 0:
        flight = dataclasses.replace(flight, history_every=10)
    if args.history:
        out = Path(args.history)
        if not out.parent.exists():
            raise FileNotFoundError(f"--history: folder does not exist: {out.parent}")
    body = Body.from_fragment(cfg.fragment)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MachClampWarning)  # reported once below instead
        result = fly(body, cfg.aero, cfg.initial, flight)
    if result.mach_clamped_evaluations:
        print(f"fragmodel fly: warning: {result.mach_clamped_evaluations} load evaluations were outside the "
              "table's Mach range (end values used); add Mach numbers to [aero] mach", file=sys.stderr)
    summary = result.to_dict()
    summary["fragment"] = {"name": cfg.fragment.name, "mass_kg": float(body.mass_kg)}
    summary["aero"] = type(cfg.aero).__name__
    if args.history and result.history is not None:
        np.savetxt(args.history, result.history, delimiter=",", header=",".join(HISTORY_COLUMNS), comments="",
                   fmt="%.10g")
        summary["history_file"] = str(args.history)
        summary["history_rows"] = int(result.history.shape[0])
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_human(summary)
    return 0


def _print_human(s: dict) -> None:
    def vec(v, fmt="{:.4g}"):
        return "(" + ", ".join(fmt.format(x) for x in v) + ")"

    frag = s["fragment"]
    print(f"fragment           {frag['name']} ({1e3 * frag['mass_kg']:.3g} g), aero {s['aero']}")
    print(f"stop reason        {s['stop_reason']}")
    print(f"time               {s['time_s']:.6g} s   ({s['steps']} steps)")
    print(f"distance (x)       {s['distance_m']:.6g} m")
    print(f"lateral drift      {s['lateral_drift_m']:.4g} m")
    print(f"final speed        {s['final_speed_m_s']:.6g} m/s")
    print(f"final ang. speed   {s['final_angular_speed_deg_s']:.6g} deg/s")
    print(f"position           {vec(s['position_m'])} m")
    print(f"velocity           {vec(s['velocity_m_s'])} m/s")
    print(f"omega (body)       {vec(s['angular_velocity_body_rad_s'])} rad/s")
    if s["stations"]:
        print("station x (m)   drift (m)   speed (m/s)   spin (deg/s)   time (s)")
        for st in s["stations"]:
            if st["drift_m"] is None:
                print(f"{st['x_m']:>12.4g}   not reached")
            else:
                print(f"{st['x_m']:>12.4g}   {st['drift_m']:>9.4g}   {st['speed_m_s']:>11.5g}   "
                      f"{st['angular_speed_deg_s']:>12.5g}   {st['time_s']:>8.4g}")
    if s.get("history_file"):
        print(f"history            {s['history_rows']} rows -> {s['history_file']}")
