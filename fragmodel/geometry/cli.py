"""Subcommands of ``fragmodel`` for fragmodel.geometry: ``mass-props`` and ``shape``.

Units at this edge are named in every option: densities in kg/m^3, sizes in metres, the mesh
file's length unit stated with ``--length-unit``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from . import shapes
from .fragment import Fragment
from .mass import mass_properties
from .mesh import SUPPORTED_EXTENSIONS
from .plausibility import (
    DENSITY_RANGE_KG_M3,
    LENGTH_RANGE_M,
    MASS_RANGE_KG,
    MATERIAL_TOLERANCE,
    MATERIALS,
    check_loaded,
)
from .units import LENGTH_UNITS

SHAPE_KINDS = ("sphere", "cube", "box", "cylinder", "plate", "fragment")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite positive number, got {text!r}")
    return v


def register(subparsers) -> None:
    """Add ``mass-props`` and ``shape`` to the ``fragmodel`` parser."""
    p = subparsers.add_parser(
        "mass-props",
        help="mass properties of a fragment mesh (STL/OBJ/PLY) with uniform density",
        description="Validate (and safely repair) a closed fragment surface and print its mass "
                    "properties in SI units: volume (m^3), mass (kg), surface area (m^2), centre of "
                    "mass (m, mesh axes), inertia tensor about the centre of mass (kg*m^2, mesh axes; "
                    "off-diagonals hold -∫ρxy dV as in the report's eq. 3.12), principal moments "
                    "(descending) and axes (rows, right-handed), and the characteristic length L "
                    "(m, longest side of the minimum-volume bounding box). A refused mesh exits "
                    "with status 2.",
    )
    exts = ", ".join("." + e for e in SUPPORTED_EXTENSIONS)
    p.add_argument("mesh", metavar="MESH", help=f"mesh file ({exts})")
    p.add_argument("--density", dest="density_kg_m3", type=_positive_float, required=True, metavar="KG_M3",
                   help="uniform density in kg/m^3 (steel: 7800)")
    p.add_argument("--length-unit", required=True, metavar="UNIT",
                   help="unit of the file's coordinates (STL stores none): m, cm, mm or in")
    p.add_argument("--material", metavar="NAME",
                   help="named material (" + ", ".join(MATERIALS) + "): --density must lie within "
                        f"{MATERIAL_TOLERANCE:.0%} of the table's value")
    p.add_argument("--allow-implausible", action="store_true",
                   help="accept a fragment outside the plausible ranges (density "
                        f"{DENSITY_RANGE_KG_M3[0]:g}..{DENSITY_RANGE_KG_M3[1]:g} kg/m^3, mass "
                        f"{MASS_RANGE_KG[0]:g}..{MASS_RANGE_KG[1]:g} kg, length L "
                        f"{LENGTH_RANGE_M[0]:g}..{LENGTH_RANGE_M[1]:g} m); without it such a "
                        "fragment (usually a unit slip) is refused with status 2")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object (SI units) on stdout")
    p.set_defaults(func=_cmd_mass_props)

    s = subparsers.add_parser(
        "shape",
        help="write a canonical shape or a synthetic irregular fragment as a binary STL",
        description="Write a canonical shape (sphere, cube, box, cylinder, plate; centred at the "
                    "origin, axis-aligned) or a reproducible synthetic fragment as a binary STL. "
                    "Sizes are in metres; the STL is written in --out-unit (default m).",
    )
    s.add_argument("kind", metavar="KIND", choices=SHAPE_KINDS, help=" | ".join(SHAPE_KINDS))
    s.add_argument("--out", required=True, metavar="FILE.stl", help="output STL path")
    s.add_argument("--out-unit", choices=list(LENGTH_UNITS), default="m",
                   help="length unit of the written coordinates (default m)")
    s.add_argument("--radius-m", type=_positive_float, help="sphere/cylinder radius, metres")
    s.add_argument("--side-m", type=_positive_float, help="cube side, metres")
    s.add_argument("--extents-m", type=_positive_float, nargs=3, metavar=("X", "Y", "Z"),
                   help="box side lengths, metres")
    s.add_argument("--height-m", type=_positive_float, help="cylinder height (along z), metres")
    s.add_argument("--length-m", type=_positive_float,
                   help="plate length (x), or fragment characteristic length L, metres")
    s.add_argument("--width-m", type=_positive_float, help="plate width (y), metres")
    s.add_argument("--thickness-m", type=_positive_float, help="plate thickness (z), metres")
    s.add_argument("--subdivisions", type=int, default=4, help="sphere: icosphere subdivisions (default 4)")
    s.add_argument("--sections", type=int, default=64, help="cylinder: polygon sides (default 64)")
    s.add_argument("--seed", type=int, default=0, help="fragment: random seed (default 0)")
    s.add_argument("--kind", dest="fragment_kind", choices=list(shapes.FRAGMENT_KINDS), default="chunky",
                   help="fragment: chunky, plate or rod (default chunky)")
    s.add_argument("--concave-cuts", type=int, default=1, help="fragment: number of notches 0..4 (default 1)")
    s.add_argument("--target-mass-kg", type=_positive_float,
                   help="fragment: mass to reach (kg) by adjusting thickness at --density")
    s.add_argument("--density", dest="density_kg_m3", type=_positive_float, default=7800.0, metavar="KG_M3",
                   help="density in kg/m^3 for --target-mass-kg and the printed mass (default 7800)")
    s.add_argument("--json", action="store_true", help="print one JSON object describing the written shape")
    s.set_defaults(func=_cmd_shape)


def _print_table(d: dict, out=None) -> None:
    def vec(v, fmt="{:.6g}"):
        return "[" + ", ".join(fmt.format(x) for x in v) + "]"

    def opt(v, fmt="{:.6g}"):
        return "unknown" if v is None else fmt.format(v)

    lines = [
        f"mesh                     {d.get('source', '')}",
        f"volume                   {opt(d['volume_m3'])} m^3",
        f"mass                     {opt(d['mass_kg'])} kg  (density {opt(d.get('density_kg_m3'))} kg/m^3)",
        f"surface area             {opt(d['surface_area_m2'])} m^2",
        f"characteristic length L  {opt(d['characteristic_length_m'])} m",
        f"centre of mass           {vec(d['center_of_mass_m'])} m",
        "inertia about c.o.m.     kg*m^2, mesh axes, off-diagonals -∫ρxy dV (eq. 3.12)",
    ]
    lines += ["    " + vec(row, "{:+.6e}") for row in d["inertia_kg_m2"]]
    pm = vec(d["principal_moments_kg_m2"], "{:.6e}")
    lines.append(f"principal moments        {pm} kg*m^2 (I1>=I2>=I3)")
    lines.append("principal axes (rows)")
    lines += ["    " + vec(row, "{:+.6f}") for row in d["principal_axes"]]
    lines.append(f"watertight               {d['watertight']}")
    lines.append("repairs                  " + ("; ".join(d["repairs"]) if d["repairs"] else "none"))
    print("\n".join(lines), file=out or sys.stdout)


def _cmd_mass_props(args) -> int:
    frag = Fragment.from_mesh_file(args.mesh, args.length_unit, args.density_kg_m3)
    check_loaded(frag, length_unit=args.length_unit, material=args.material,
                 allow_implausible=args.allow_implausible)
    d = frag.to_dict()
    d["source"] = str(args.mesh)
    d["length_unit"] = args.length_unit
    if args.json:
        print(json.dumps(d))
    else:
        _print_table(d)
    return 0


def _need(args, *names):
    missing = [n for n in names if getattr(args, n.replace("-", "_")) is None]
    if missing:
        raise ValueError(f"shape {args.kind} needs {', '.join('--' + n for n in missing)}")


def _cmd_shape(args) -> int:
    kind = args.kind
    if kind == "sphere":
        _need(args, "radius-m")
        mesh = shapes.sphere(args.radius_m, args.subdivisions)
    elif kind == "cube":
        _need(args, "side-m")
        mesh = shapes.cube(args.side_m)
    elif kind == "box":
        _need(args, "extents-m")
        mesh = shapes.box(args.extents_m)
    elif kind == "cylinder":
        _need(args, "radius-m", "height-m")
        mesh = shapes.cylinder(args.radius_m, args.height_m, args.sections)
    elif kind == "plate":
        _need(args, "length-m", "width-m", "thickness-m")
        mesh = shapes.plate(args.length_m, args.width_m, args.thickness_m)
    else:
        _need(args, "length-m")
        mesh = shapes.synthetic_fragment(args.seed, args.length_m, args.fragment_kind,
                                         concave_cuts=args.concave_cuts, target_mass_kg=args.target_mass_kg,
                                         density_kg_m3=args.density_kg_m3)
    out = Path(args.out)
    if out.suffix.lower() != ".stl":
        raise ValueError(f"{out}: --out must end in .stl (binary STL is written)")
    if not out.parent.exists():
        raise ValueError(f"{out}: directory {out.parent} does not exist")
    written = mesh.copy()
    written.apply_scale(1.0 / LENGTH_UNITS[args.out_unit])
    written.export(out, file_type="stl")
    mp = mass_properties(mesh, args.density_kg_m3)
    info = {"out": str(out), "kind": kind, "length_unit": args.out_unit, "faces": int(len(mesh.faces)),
            "density_kg_m3": args.density_kg_m3, **mp.to_dict()}
    if kind == "fragment":
        info["seed"] = args.seed
        info["fragment_kind"] = args.fragment_kind
    if args.json:
        print(json.dumps(info))
    else:
        print(f"wrote {out} ({kind}, {len(mesh.faces)} faces, coordinates in {args.out_unit}): "
              f"L = {mp.characteristic_length_m:.6g} m, volume = {mp.volume_m3:.6g} m^3, "
              f"mass = {mp.mass_kg:.6g} kg at {args.density_kg_m3:g} kg/m^3")
    return 0
