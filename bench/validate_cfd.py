"""Validation runs of the OpenFOAM backend (issue 14; docs/validation.md, "OpenFOAM flow solver").

Each sub-command runs ONE solver (one core) and appends one JSON line to the results file
(default bench/results/validate_cfd.jsonl), so a study can be run step by step in the background
(``nohup ... &``) on a shared machine and summarised afterwards.

Run (examples; all numbers in docs/validation.md come from these commands):

    .venv/bin/python bench/validate_cfd.py cylinder --model kOmegaSST --wall wall_functions \
        --first-cell-m 40e-6 --n-theta 160 --n-r 120
    .venv/bin/python bench/validate_cfd.py body --shape sphere --mach 3 --preset coarse
    .venv/bin/python bench/validate_cfd.py body --shape cube --mach 3 --alpha 45 --preset coarse
    .venv/bin/python bench/validate_cfd.py summary

Cases
-----
1. The report's 2D cylinder (section 4.1): D = 6 mm, Mach 1.7, Table 3-1 gas, an O-grid from
   the wall to a circular far field of ``--far-d`` diameters (report 4.5 D); one cell thick with
   empty front/back. C_d on D per unit span vs Bashkin et al. 2002 (the report's ref. [10]):
   1.3962; the report's RANS: 1.402.
2. 3D bodies on a gmsh tetrahedral mesh (:func:`fragmodel.aero.openfoam.mesh_fragment`): sphere
   (C_D on the frontal area vs the 0.92-1.03 band at Mach 3-6) and the 3 cm cube at Mach 3
   (face-on, edge-on) vs the Newtonian surrogate and the literature (edge-on 1.15 on the
   projected area, Cooper 1996).
No setting is tuned to a reference value.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fragmodel.aero.newtonian import compute_coefficients  # noqa: E402
from fragmodel.aero.openfoam import (  # noqa: E402
    CFDFailure,
    MeshSettings,
    SolverSettings,
    mesh_fragment,
    mesh_info,
    run_orientation,
)
from fragmodel.aero.openfoam.mesh import pack_polymesh, polymesh_counts  # noqa: E402
from fragmodel.aero.openfoam.programs import run_program  # noqa: E402
from fragmodel.frames import flight_direction  # noqa: E402

CYLINDER_D_M = 0.006
LITERATURE_CD = 1.3962


def _grading(first: float, length: float, n: int) -> float:
    """Expansion ratio (last/first cell) of n cells growing geometrically from ``first`` over ``length``."""
    if first * n >= length:
        return 1.0
    lo, hi = 1.0 + 1e-12, 2.0
    while first * (hi**n - 1) / (hi - 1) < length:
        hi *= 2
    for _ in range(200):
        g = 0.5 * (lo + hi)
        if first * (g**n - 1) / (g - 1) < length:
            lo = g
        else:
            hi = g
    return g ** (n - 1)


def cylinder_mesh(workdir: Path, d_m: float, far_d: float, first_cell_m: float, n_theta: int, n_r: int,
                  span_m: float) -> bytes:
    """O-grid around a circular cylinder (axis z), one cell thick, archived like a 3D mesh."""
    r1, r2 = 0.5 * d_m, far_d * d_m
    case = Path(workdir) / "cylmesh"
    (case / "system").mkdir(parents=True, exist_ok=True)
    ang = np.deg2rad([45.0, 135.0, 225.0, 315.0])
    verts = []
    for z in (0.0, span_m):
        for r in (r1, r2):
            for a in ang:
                verts.append((r * math.cos(a), r * math.sin(a), z))

    def vid(layer, outer, q):  # layer 0/1 (z), outer 0/1, quadrant vertex 0..3
        return layer * 8 + outer * 4 + (q % 4)

    g = _grading(first_cell_m, r2 - r1, n_r)
    nt = n_theta // 4
    blocks, edges, wall, far, empty = [], [], [], [], []
    for q in range(4):
        a, b = q, q + 1
        blocks.append(f"hex ({vid(0,0,a)} {vid(0,1,a)} {vid(0,1,b)} {vid(0,0,b)} {vid(1,0,a)} {vid(1,1,a)} "
                      f"{vid(1,1,b)} {vid(1,0,b)}) ({n_r} {nt} 1) simpleGrading ({g!r} 1 1)")
        mid = 0.5 * (ang[q] + (ang[(q + 1) % 4] if q < 3 else ang[0] + 2 * math.pi))
        for layer, z in ((0, 0.0), (1, span_m)):
            for outer, r in ((0, r1), (1, r2)):
                edges.append(f"arc {vid(layer,outer,a)} {vid(layer,outer,b)} "
                             f"({r * math.cos(mid)!r} {r * math.sin(mid)!r} {z!r})")
        wall.append(f"({vid(0,0,a)} {vid(1,0,a)} {vid(1,0,b)} {vid(0,0,b)})")
        far.append(f"({vid(0,1,a)} {vid(0,1,b)} {vid(1,1,b)} {vid(1,1,a)})")
        empty.append(f"({vid(0,0,a)} {vid(0,0,b)} {vid(0,1,b)} {vid(0,1,a)})")
        empty.append(f"({vid(1,0,a)} {vid(1,1,a)} {vid(1,1,b)} {vid(1,0,b)})")
    nl = "\n    "
    head = "FoamFile { version 2.0; format ascii; class dictionary; object blockMeshDict; }"
    (case / "system" / "blockMeshDict").write_text(f"""{head}
scale 1;
vertices
(
    {nl.join(f"({x!r} {y!r} {z!r})" for x, y, z in verts)}
);
blocks
(
    {nl.join(blocks)}
);
edges
(
    {nl.join(edges)}
);
boundary
(
    wall {{ type wall; faces ( {" ".join(wall)} ); }}
    farfield {{ type patch; faces ( {" ".join(far)} ); }}
    frontAndBack {{ type empty; faces ( {" ".join(empty)} ); }}
);
""")
    (case / "system" / "controlDict").write_text(
        "FoamFile { version 2.0; format ascii; class dictionary; object controlDict; }\n"
        "application blockMesh; startFrom startTime; startTime 0; stopAt endTime; endTime 1; deltaT 1;\n"
        "writeControl timeStep; writeInterval 1;\n")
    run_program(["blockMesh"], case)
    counts = polymesh_counts(case / "constant" / "polyMesh")
    info = {"format": "fragmodel.aero.openfoam.mesh", "format_version": 1, "two_dimensional": True,
            "reference_length_m": d_m, "farfield_radius_m": r2, "body_radius_m": r1,
            "wall_spacing_m": first_cell_m, "first_layer_m": first_cell_m, "span_m": span_m,
            "settings": {"kind": "cylinder O-grid", "n_theta": n_theta, "n_r": n_r, "far_d": far_d,
                         "first_cell_m": first_cell_m, "radial_expansion_ratio": g},
            **counts}
    return pack_polymesh(case, info)


def _append(results: Path, row: dict) -> None:
    results.parent.mkdir(parents=True, exist_ok=True)
    with open(results, "a") as fh:
        fh.write(json.dumps(row, sort_keys=True) + "\n")
    print(json.dumps(row, indent=1, sort_keys=True))


def _solver_settings(args) -> SolverSettings:
    return SolverSettings(flow_model=args.model, wall_treatment=args.wall, reconstruction=args.reconstruction,
                          max_courant=args.courant, startup_flow_times=args.startup,
                          settle_window_flow_times=args.window, settle_rel_tol=args.tol,
                          min_flow_times=args.min_flow_times, max_flow_times=args.max_flow_times,
                          max_steps=args.max_steps, max_wall_s=args.max_wall_s,
                          wake_at_rest=not args.uniform_start,
                          poll_s=2.0)


def cmd_cylinder(args) -> None:
    span = 0.1 * CYLINDER_D_M
    settings = _solver_settings(args)
    work = Path(tempfile.mkdtemp(prefix="cyl_", dir=args.workdir))
    archive = cylinder_mesh(work, CYLINDER_D_M, args.far_d, args.first_cell_m, args.n_theta, args.n_r, span)
    row = {"case": "cylinder", "mach": 1.7, "d_m": CYLINDER_D_M, "far_d": args.far_d,
           "first_cell_m": args.first_cell_m, "n_theta": args.n_theta, "n_r": args.n_r,
           "cells": mesh_info(archive)["cells"], "settings": settings.to_dict(), "label": args.label}
    t0 = time.time()
    try:
        r = run_orientation(archive, 0.0, 0.0, 1.7, CYLINDER_D_M * span, CYLINDER_D_M, settings, work / "run",
                            raise_unsettled=False)
    except CFDFailure as exc:
        row.update({"failed": exc.reason, "message": exc.message, "steps": exc.steps, "wall_s": exc.wall_s,
                    "log_tail": exc.log_tail[-1500:]})
        _append(Path(args.results), row)
        return
    cd = -float(r.coefficients[0])
    row.update({"cd": cd, "err_vs_literature_pct": 100 * (cd / LITERATURE_CD - 1),
                "cl": float(r.coefficients[1]),
                "settled": r.settled, "steps": r.steps, "wall_s": r.wall_s, "flow_throughs": r.flow_throughs,
                "relative_change": r.relative_change, "total_s": time.time() - t0, "workdir": str(work)})
    hist = work / "history.csv"
    hist.write_bytes(r.history_csv)
    _append(Path(args.results), row)
    if not args.keep:
        shutil.rmtree(work / "run", ignore_errors=True)


def _body(shape: str, size_m: float):
    from fragmodel.geometry.shapes import cube, sphere

    if shape == "sphere":
        return sphere(0.5 * size_m, 4), size_m, math.pi * size_m**2 / 4
    if shape == "cube":
        return cube(size_m), size_m, size_m**2
    if shape == "example":
        from fragmodel.aero.build import resolve_body
        from fragmodel.geometry import example_fragment

        body, _, length, _ = resolve_body(example_fragment())
        return body, length, float(body.area) / 4.0
    raise SystemExit(f"unknown shape {shape!r}")


def cmd_body(args) -> None:
    body, length, area = _body(args.shape, args.size_m)
    settings = _solver_settings(args)
    work = Path(tempfile.mkdtemp(prefix=f"{args.shape}_", dir=args.workdir))
    ms = MeshSettings.preset(args.preset)
    t0 = time.time()
    archive = mesh_fragment(body, length, ms, work / "mesh")
    mesh_s = time.time() - t0
    d = flight_direction(math.radians(args.alpha), math.radians(args.beta))
    newt = compute_coefficients(body, d[None], args.mach, area, length)[0]
    row = {"case": args.shape, "mach": args.mach, "alpha_deg": args.alpha, "beta_deg": args.beta,
           "preset": args.preset, "cells": mesh_info(archive)["cells"], "mesh_s": mesh_s,
           "reference_area_m2": area, "reference_length_m": length, "settings": settings.to_dict(),
           "newtonian": newt.tolist(), "newtonian_cd": float(-newt[:3] @ d), "label": args.label}
    try:
        r = run_orientation(archive, args.alpha, args.beta, args.mach, area, length, settings, work / "run",
                            raise_unsettled=False)
    except CFDFailure as exc:
        row.update({"failed": exc.reason, "message": exc.message, "steps": exc.steps, "wall_s": exc.wall_s,
                    "log_tail": exc.log_tail[-1500:]})
        _append(Path(args.results), row)
        return
    c = r.coefficients
    cd = float(-c[:3] @ d)
    side = c[:3] + cd * d
    row.update({"cfd": c.tolist(), "cd": cd, "side_over_drag": float(np.linalg.norm(side) / cd),
                "settled": r.settled, "steps": r.steps, "wall_s": r.wall_s, "flow_throughs": r.flow_throughs,
                "relative_change": r.relative_change, "ms_per_step": 1000 * r.wall_s / max(r.steps, 1)})
    _append(Path(args.results), row)
    shutil.rmtree(work / "run" / "case" / "constant", ignore_errors=True)


def cmd_summary(args) -> None:
    path = Path(args.results)
    for line in path.read_text().splitlines():
        r = json.loads(line)
        s = r.get("settings", {})
        what = (f"{r['case']:8s} {r.get('label', ''):14s} "
                f"{s.get('flow_model', '')}/{s.get('wall_treatment', '')}"
                f" {s.get('reconstruction', '')} Co {s.get('max_courant', '')}")
        geo = (f"cells {r.get('cells')} far {r.get('far_d', '')} h1 {r.get('first_cell_m', '')}"
               if r["case"] == "cylinder" else
               f"cells {r.get('cells')} M {r['mach']} a {r.get('alpha_deg')} b {r.get('beta_deg')}")
        if "failed" in r:
            print(f"{what} | {geo} | FAILED {r['failed']}: {r['message']} "
                  f"({r['steps']} steps, {r['wall_s']:.0f} s)")
        elif r["case"] == "cylinder":
            print(f"{what} | {geo} | Cd {r['cd']:.4f} ({r['err_vs_literature_pct']:+.1f} %) "
                  f"settled {r['settled']} "
                  f"{r['steps']} steps {r['wall_s']:.0f} s {r['flow_throughs']:.0f} D/U")
        else:
            print(f"{what} | {geo} | Cd {r['cd']:.4f} (Newtonian {r['newtonian_cd']:.4f}) side/drag "
                  f"{r['side_over_drag']:.4f} settled {r['settled']} {r['steps']} steps {r['wall_s']:.0f} s "
                  f"{r['ms_per_step']:.1f} ms/step")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)

    def common(p):
        p.add_argument("--model", default="laminar", choices=["laminar", "kOmegaSST", "inviscid"])
        p.add_argument("--wall", default="wall_functions", choices=["wall_functions", "low_re"])
        p.add_argument("--reconstruction", default="vanLeer")
        p.add_argument("--courant", type=float, default=0.3)
        p.add_argument("--startup", type=float, default=3.0, help="first-order start-up, flow-through times")
        p.add_argument("--window", type=float, default=5.0, help="settling window, flow-through times")
        p.add_argument("--tol", type=float, default=0.005)
        p.add_argument("--min-flow-times", type=float, default=20.0)
        p.add_argument("--max-flow-times", type=float, default=200.0)
        p.add_argument("--max-steps", type=int, default=200000)
        p.add_argument("--max-wall-s", type=float, default=900.0)
        p.add_argument("--uniform-start", action="store_true")
        p.add_argument("--label", default="")
        p.add_argument("--keep", action="store_true")
        p.add_argument("--workdir", default=None)
        p.add_argument("--results", default=str(ROOT / "bench" / "results" / "validate_cfd.jsonl"))

    c = sub.add_parser("cylinder")
    common(c)
    c.add_argument("--far-d", type=float, default=4.5)
    c.add_argument("--first-cell-m", type=float, default=40e-6)
    c.add_argument("--n-theta", type=int, default=160)
    c.add_argument("--n-r", type=int, default=120)
    b = sub.add_parser("body")
    common(b)
    b.add_argument("--shape", default="sphere", choices=["sphere", "cube", "example"])
    b.add_argument("--size-m", type=float, default=0.03)
    b.add_argument("--mach", type=float, default=3.0)
    b.add_argument("--alpha", type=float, default=0.0)
    b.add_argument("--beta", type=float, default=0.0)
    b.add_argument("--preset", default="coarse")
    s = sub.add_parser("summary")
    s.add_argument("--results", default=str(ROOT / "bench" / "results" / "validate_cfd.jsonl"))
    args = ap.parse_args(argv)
    {"cylinder": cmd_cylinder, "body": cmd_body, "summary": cmd_summary}[args.cmd](args)


if __name__ == "__main__":
    main()
