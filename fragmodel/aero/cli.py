"""Subcommands ``fragmodel aero ...``: build, summary, eval, import, export, plot.

Units at this edge are named in the option names: ``--density`` in kg/m^3,
``--length-unit`` of the mesh file, angles in degrees, reference quantities in m^2 and m.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings

import numpy as np

__all__ = ["register"]


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return v


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return v


def register(subparsers) -> None:
    """Add this package's subcommands to the `fragmodel` parser."""
    p = subparsers.add_parser("aero", help="aerodynamic coefficient tables: build, inspect, exchange",
                              description="Aerodynamic coefficient tables over the whole sphere of flow "
                                          "directions (alpha, beta_E in degrees) and Mach.")
    sub = p.add_subparsers(dest="aero_command", metavar="SUBCOMMAND")

    b = sub.add_parser("build", help="compute a coefficient table for a mesh",
                       description="Compute [Cx, Cy, Cz, Cl, Cm, Cn] (body axes, moments about the centre "
                                   "of mass, on 0.5 rho U^2 A_r and 0.5 rho U^2 A_r L_r) on a regular "
                                   "alpha/beta_E grid for each Mach number.")
    b.add_argument("mesh", help="mesh file (STL, OBJ, PLY)")
    b.add_argument("--length-unit", required=True, choices=["m", "cm", "mm", "in"],
                   help="unit of the mesh file's coordinates")
    b.add_argument("--density", type=_positive, required=True, metavar="KG_M3",
                   help="uniform density in kg/m^3 (sets the centre of mass, the moment centre)")
    b.add_argument("--method", default="newtonian", help="coefficient provider (default newtonian)")
    b.add_argument("--mach", type=_positive, action="append", required=True, metavar="M",
                   help="free-stream Mach number; repeat for a Mach axis. Below 1.2 the newtonian table "
                        "is scaled from the lowest supersonic one by an empirical drag law (flagged)")
    b.add_argument("--step-deg", type=_positive, required=True, metavar="DEG",
                   help="grid spacing in degrees (must divide 90; 11.25 is the report's cube study)")
    b.add_argument("--symmetry", choices=["auto", "none"], default="auto",
                   help="auto: detect mirror planes through the centre of mass aligned with the body axes "
                        "and compute only independent directions; none: compute all")
    b.add_argument("--rate-damping", action="store_true",
                   help="also tabulate rate-damping derivatives d C / d(omega L_r / U)")
    b.add_argument("--skin-friction", action="store_true",
                   help="add flat-plate skin friction (report Table 3-1 gas: 298 K, 101325 Pa)")
    b.add_argument("--occlusion", choices=["auto", "always", "never"], default="auto",
                   help="shadowing of windward faces by upstream parts (auto: only for non-convex meshes)")
    b.add_argument("--reference-area-m2", type=_positive, default=None,
                   help="reference area A_r in m^2 (default S/4, S the surface area)")
    b.add_argument("--reference-length-m", type=_positive, default=None,
                   help="reference length L_r in m (default the characteristic length)")
    b.add_argument("--out", required=True, metavar="TABLE.npz", help="output table file")
    b.add_argument("--json", action="store_true", help="print the table summary as JSON")
    b.set_defaults(func=_cmd_build)

    s = sub.add_parser("summary", help="reference quantities, mean/min/max drag of a table",
                       description="Reference area (m^2) and length (m), Mach values, the sphere-averaged "
                                   "drag coefficient (eq. C.1, cos(beta_E) weight) and the minimum and "
                                   "maximum drag with their flight direction [alpha_deg, beta_E_deg]; drag "
                                   "coefficients are on the table's reference area A_r.")
    s.add_argument("table", help="table file (.npz)")
    s.add_argument("--mach-index", type=int, default=0,
                   help="which of the table's Mach values to summarise, counting from 0 (default 0)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=_cmd_summary)

    e = sub.add_parser("eval", help="interpolate a table at one flight direction",
                       description="Interpolate the six body-axis coefficients at a flight direction given "
                                   "by angle of attack and Euler sideslip in degrees (eq. 3.1). cd is the "
                                   "drag coefficient on A_r: the force component opposite to the flight "
                                   "direction, positive for drag.")
    e.add_argument("table", help="table file (.npz)")
    e.add_argument("--alpha-deg", type=_finite, required=True, help="angle of attack in degrees")
    e.add_argument("--beta-deg", type=_finite, required=True, help="Euler sideslip in degrees, [-90, 90]")
    e.add_argument("--mach", type=_positive, default=None, help="Mach number (default the table's first)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.set_defaults(func=_cmd_eval)

    i = sub.add_parser("import", help="import a CSV table (one row per mach, alpha, beta)",
                       description="Import a table computed elsewhere. Header line: "
                                   "mach,alpha_deg,beta_deg,Cx,Cy,Cz,Cl,Cm,Cn (mach optional: then give "
                                   "--mach; alpha_rad/beta_rad accepted). Metadata as '# key = value' "
                                   "lines before the header: reference_area_m2 (or _cm2, _mm2, _in2), "
                                   "reference_length_m (or _cm, _mm, _in), moment_center_m (3 numbers, mesh "
                                   "axes; "
                                   "WITHOUT this line the moments are taken to be about the mesh origin "
                                   "0 0 0, and flights transfer them to the fragment's centre of mass on "
                                   "that assumption, with a warning when the two differ), method, name, "
                                   "symmetry_planes (xz xy yz: fill a partial sphere by mirror symmetry). "
                                   "The grid must be complete and regular; a bad file is refused naming "
                                   "the line and column.")
    i.add_argument("csv", help="CSV file")
    i.add_argument("--out", required=True, metavar="TABLE.npz", help="output table file (.npz)")
    i.add_argument("--reference-area-m2", type=_positive, default=None,
                   help="A_r in m^2 (overrides the file)")
    i.add_argument("--reference-length-m", type=_positive, default=None,
                   help="L_r in m (overrides the file)")
    i.add_argument("--mach", type=_positive, default=None,
                   help="Mach number when the file has no mach column")
    i.add_argument("--json", action="store_true", help="print the table summary as JSON")
    i.set_defaults(func=_cmd_import)

    x = sub.add_parser("export", help="export a table as CSV",
                       description="Write every (mach, alpha_deg, beta_deg) node with Cx..Cn at full "
                                   "precision and the reference quantities in SI as '# key = value' lines; "
                                   "'fragmodel aero import' reads it back unchanged.")
    x.add_argument("table", help="table file (.npz)")
    x.add_argument("--out", required=True, metavar="FILE.csv", help="output CSV file")
    x.set_defaults(func=_cmd_export)

    g = sub.add_parser("plot", help="six coefficient maps over (alpha, beta_E)",
                       description="Draw the six coefficients as maps over angle of attack and Euler "
                                   "sideslip in degrees, like the report's Figures 4-2 (wind axes) and "
                                   "5-1 (body axes), as a PNG.")
    g.add_argument("table", help="table file (.npz)")
    g.add_argument("--out", required=True, metavar="FILE.png", help="output PNG file")
    g.add_argument("--axes", choices=["wind", "body"], default="wind",
                   help="wind: drag and side forces (report Figure 4-2); body: Cx..Cn (Figure 5-1)")
    g.add_argument("--mach-index", type=int, default=0,
                   help="which of the table's Mach values to draw, counting from 0 (default 0)")
    g.set_defaults(func=_cmd_plot)

    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _check_out(path: str, option: str = "--out") -> str:
    """Refuse an output path that cannot be written before any work is done."""
    import os

    if os.path.isdir(path):
        raise ValueError(f"{option} {path}: is a directory; give a file name")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise ValueError(f"{option} {path}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"{option} {path}: directory {parent} is not writable")
    return path


def _fmt(v) -> str:
    """Human text for a value: floats to 6 significant digits, lists element-wise."""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


# Text-mode labels that say what a bare key does not (JSON keeps the plain keys).
_TEXT_LABELS = {
    "min_cd_direction_deg": "min_cd_direction [alpha, beta_E] deg",
    "max_cd_direction_deg": "max_cd_direction [alpha, beta_E] deg",
    "cd": "cd (drag on A_r, along -flight dir.)",
}


def _print(obj: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(obj))
    else:
        for k, v in obj.items():
            print(f"{_TEXT_LABELS.get(k, k):38s} {_fmt(v)}")


def _summary_text(summary: dict) -> dict:
    keys = ("reference_area_m2", "reference_length_m", "mach", "summary_mach", "method", "mean_cd", "min_cd",
            "min_cd_direction_deg", "max_cd", "max_cd_direction_deg", "has_damping")
    return {k: summary[k] for k in keys}


def _cmd_build(args) -> int:
    from fragmodel.aero.build import build_table
    from fragmodel.aero.table import direction_grid
    from fragmodel.geometry import Fragment

    direction_grid(args.step_deg)  # refuse a bad step before loading the mesh
    _check_out(args.out)
    frag = Fragment.from_mesh_file(args.mesh, args.length_unit, args.density)
    options = {"occlusion": args.occlusion, "skin_friction": args.skin_friction,
               "rate_damping": args.rate_damping} if args.method == "newtonian" else None
    bar = None
    progress = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=0, unit="dir", desc="aero build", file=sys.stderr)

        def progress(done, total):
            bar.total = total
            bar.n = done
            bar.refresh()
    try:
        table = build_table(frag, args.mach, args.step_deg, method=args.method, symmetry=args.symmetry,
                            options=options, reference_area_m2=args.reference_area_m2,
                            reference_length_m=args.reference_length_m, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    table.save(args.out)
    s = table.summary()
    if args.json:
        _print(s, True)
    else:
        print(f"wrote {args.out}: {table.mach.size} Mach x {table.alpha_deg.size} alpha x "
              f"{table.beta_deg.size} beta, symmetry planes {table.flags.get('symmetry_planes')}")
        _print(_summary_text(s), False)
    return 0


def _load(path):
    from fragmodel.aero.table import CoefficientTable

    return CoefficientTable.load(path)


def _cmd_summary(args) -> int:
    t = _load(args.table)
    if not 0 <= args.mach_index < t.mach.size:
        raise ValueError(f"--mach-index {args.mach_index} is outside the table's {t.mach.size} Mach values")
    s = t.summary(args.mach_index)
    _print(s if args.json else _summary_text(s), args.json)
    return 0


def _cmd_eval(args) -> int:
    from fragmodel.aero.table import MachClampWarning
    from fragmodel.frames import flight_direction

    if not -90.0 <= args.beta_deg <= 90.0:
        raise ValueError(f"--beta-deg {args.beta_deg} is outside [-90, 90]")
    t = _load(args.table)
    d = flight_direction(np.deg2rad(args.alpha_deg), np.deg2rad(args.beta_deg))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MachClampWarning)
        c = t.evaluate(d, args.mach)
    clamped = any(issubclass(w.category, MachClampWarning) for w in caught)
    out = {"force_coefficients_body": c[:3].tolist(), "moment_coefficients_body": c[3:].tolist(),
           "cd": float(-np.dot(c[:3], d)), "mach": float(t.mach[0] if args.mach is None else args.mach),
           "mach_clamped": clamped, "table_mach": t.mach.tolist(),
           # a one-Mach table is used at every Mach unchanged (report section 3.2.2), no clamp
           "mach_independent_table": bool(t.mach.size == 1), "reference_area_m2": t.reference_area_m2,
           "reference_length_m": t.reference_length_m}
    if clamped:
        print(f"warning: Mach {args.mach} outside the table's range [{t.mach[0]:g}, {t.mach[-1]:g}]; "
              "clamped", file=sys.stderr)
    _print(out, args.json)
    return 0


def _cmd_import(args) -> int:
    from fragmodel.aero.csvio import read_csv

    _check_out(args.out)
    t = read_csv(args.csv, mach=args.mach, reference_area_m2=args.reference_area_m2,
                 reference_length_m=args.reference_length_m)
    t.save(args.out)
    if args.json:
        _print(t.summary(), True)
    else:
        print(f"wrote {args.out}: {t.mach.size} Mach x {t.alpha_deg.size} alpha x {t.beta_deg.size} beta")
    if t.flags.get("moment_center_defaulted"):
        print("fragmodel aero import: note: the file has no '# moment_center_m' line: its moments are taken "
              "about the mesh origin (0 0 0); flights move them to the fragment's centre of mass",
              file=sys.stderr)
    return 0


def _cmd_export(args) -> int:
    _check_out(args.out)
    t = _load(args.table)
    t.to_csv(args.out)
    print(f"wrote {args.out}")
    return 0


def _cmd_plot(args) -> int:
    from fragmodel.plots.aero import plot_coefficient_maps

    _check_out(args.out)
    t = _load(args.table)
    plot_coefficient_maps(t, args.mach_index, args.axes, args.out)
    print(f"wrote {args.out}")
    return 0
