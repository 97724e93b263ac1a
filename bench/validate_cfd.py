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
import re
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
from fragmodel.frames import fibonacci_directions, flight_direction  # noqa: E402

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
                  span_m: float, half: bool = False) -> bytes:
    """O-grid around a circular cylinder (axis z), one cell thick, archived like a 3D mesh.

    Blocks span 90 degrees each, corners at 0, 90, 180, 270 degrees; ``half`` keeps the two
    blocks of y >= 0 with a ``symmetry`` patch (symmetryPlane) on y = 0, which forbids an
    antisymmetric (shedding) wake.
    """
    r1, r2 = 0.5 * d_m, far_d * d_m
    case = Path(workdir) / "cylmesh"
    (case / "system").mkdir(parents=True, exist_ok=True)
    nq = 2 if half else 4
    ncorner = nq + 1 if half else 4
    ang = np.deg2rad(90.0 * np.arange(ncorner))
    verts = []
    for z in (0.0, span_m):
        for r in (r1, r2):
            for a in ang:
                verts.append((r * math.cos(a), r * math.sin(a), z))

    def vid(layer, outer, q):  # layer 0/1 (z), outer 0/1 (far field), corner q
        return layer * 2 * ncorner + outer * ncorner + (q % ncorner)

    g = _grading(first_cell_m, r2 - r1, n_r)
    nt = n_theta // 4
    blocks, edges, wall, far, empty, sym = [], [], [], [], [], []
    for q in range(nq):
        a, b = q, q + 1
        blocks.append(f"hex ({vid(0,0,a)} {vid(0,1,a)} {vid(0,1,b)} {vid(0,0,b)} {vid(1,0,a)} {vid(1,1,a)} "
                      f"{vid(1,1,b)} {vid(1,0,b)}) ({n_r} {nt} 1) simpleGrading ({g!r} 1 1)")
        mid = math.radians(90.0 * q + 45.0)
        for layer, z in ((0, 0.0), (1, span_m)):
            for outer, r in ((0, r1), (1, r2)):
                edges.append(f"arc {vid(layer,outer,a)} {vid(layer,outer,b)} "
                             f"({r * math.cos(mid)!r} {r * math.sin(mid)!r} {z!r})")
        wall.append(f"({vid(0,0,a)} {vid(1,0,a)} {vid(1,0,b)} {vid(0,0,b)})")
        far.append(f"({vid(0,1,a)} {vid(0,1,b)} {vid(1,1,b)} {vid(1,1,a)})")
        empty.append(f"({vid(0,0,a)} {vid(0,0,b)} {vid(0,1,b)} {vid(0,1,a)})")
        empty.append(f"({vid(1,0,a)} {vid(1,1,a)} {vid(1,1,b)} {vid(1,0,b)})")
    if half:
        for q in (0, nq):
            sym.append(f"({vid(0,0,q)} {vid(0,1,q)} {vid(1,1,q)} {vid(1,0,q)})")
    nl = "\n    "
    head = "FoamFile { version 2.0; format ascii; class dictionary; object blockMeshDict; }"
    sym_patch = f"symmetry {{ type symmetryPlane; faces ( {' '.join(sym)} ); }}" if half else ""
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
    {sym_patch}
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
                         "first_cell_m": first_cell_m, "radial_expansion_ratio": g, "half": half},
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
                          write_fields=getattr(args, "write_fields", False),
                          poll_s=2.0)


def cmd_cylinder(args) -> None:
    span = 0.1 * CYLINDER_D_M
    settings = _solver_settings(args)
    work = Path(tempfile.mkdtemp(prefix="cyl_", dir=args.workdir))
    archive = cylinder_mesh(work, CYLINDER_D_M, args.far_d, args.first_cell_m, args.n_theta, args.n_r, span,
                            half=args.half)
    area = CYLINDER_D_M * span * (0.5 if args.half else 1.0)  # a half domain carries half the drag
    row = {"case": "cylinder", "mach": 1.7, "d_m": CYLINDER_D_M, "far_d": args.far_d,
           "first_cell_m": args.first_cell_m, "n_theta": args.n_theta, "n_r": args.n_r,
           "cells": mesh_info(archive)["cells"], "settings": settings.to_dict(), "label": args.label,
           "half": args.half}
    t0 = time.time()
    try:
        r = run_orientation(archive, 0.0, 0.0, 1.7, area, CYLINDER_D_M, settings, work / "run",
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
    if args.write_fields:
        row.update(wall_pressure(work / "run" / "case"))
    hist = work / "history.csv"
    hist.write_bytes(r.history_csv)
    _append(Path(args.results), row)
    if not args.keep:
        shutil.rmtree(work / "run", ignore_errors=True)


def _ascii_list(text: str, start: int = 0) -> list[str]:
    m = re.search(r"^(\d+)\s*\n\(\s*\n", text[start:], re.M)
    n = int(m.group(1))
    return text[start + m.end():].splitlines()[:n]


def wall_pressure(case: Path) -> dict:
    """Pressure coefficient in the wall cells of a written 2D cylinder case: front, base, minimum."""
    from fragmodel.aero.openfoam.case import read_boundary

    times = sorted((d for d in case.iterdir() if d.is_dir() and re.fullmatch(r"[0-9.e+-]+", d.name)
                    and float(d.name) > 0), key=lambda d: float(d.name))
    if not times:
        return {"wall_pressure": "no fields written"}
    rec = json.loads((case / "fragmodel_case.json").read_text())
    fs = rec["free_stream"]
    poly = case / "constant" / "polyMesh"
    wall = read_boundary(poly)["wall"]
    owner = np.array(_ascii_list((poly / "owner").read_text(), (poly / "owner").read_text().index("}")), int)
    cells = owner[wall["startFace"]:wall["startFace"] + wall["nFaces"]]
    ptext = (times[-1] / "p").read_text()
    p = np.array(_ascii_list(ptext, ptext.index("internalField")), float)[cells]
    ctext = (poly / "points").read_text()
    pts = np.array([ln.strip("()").split() for ln in _ascii_list(ctext, ctext.index("}"))], float)
    ftext = (poly / "faces").read_text()
    faces = _ascii_list(ftext, ftext.index("}"))[wall["startFace"]:wall["startFace"] + wall["nFaces"]]
    cen = np.array([pts[np.array(f[f.index("(") + 1:-1].split(), int)].mean(axis=0) for f in faces])
    theta = np.degrees(np.arctan2(cen[:, 1], cen[:, 0]))  # 0 = front (the flow comes from +x)
    cp = (p - fs["pressure_pa"]) / fs["dynamic_pressure_pa"]
    order = np.argsort(np.abs(theta))
    th, c = np.abs(theta)[order], cp[order]
    base = float(np.mean(c[th > 175]))
    return {"cp_front": float(np.mean(c[th < 5])), "cp_base": base, "cp_min": float(c.min()),
            "theta_cp_min_deg": float(th[np.argmin(c)]), "fields_time_s": float(times[-1].name),
            "cp_wall_theta_deg": th[::4].round(2).tolist(), "cp_wall": c[::4].round(4).tolist()}


def _body(shape: str, size_m: float):
    from fragmodel.geometry.shapes import cube, sphere

    if shape == "sphere":
        return sphere(0.5 * size_m, 2), size_m, math.pi * size_m**2 / 4  # 320 faces ~ coarse spacing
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
    retried = []
    try:
        try:
            r = run_orientation(archive, args.alpha, args.beta, args.mach, area, length, settings,
                                work / "run", raise_unsettled=False)
        except CFDFailure as first:  # the one retry with the safer settings, as the service does
            retried.append({"reason": first.reason, "message": first.message, "steps": first.steps,
                            "wall_s": first.wall_s})
            r = run_orientation(archive, args.alpha, args.beta, args.mach, area, length, settings.safer(),
                                work / "run2", raise_unsettled=False)
    except CFDFailure as exc:
        row.update({"failed": exc.reason, "message": exc.message, "steps": exc.steps, "wall_s": exc.wall_s,
                    "log_tail": exc.log_tail[-1500:], "retried": retried})
        _append(Path(args.results), row)
        return
    row["retried"] = retried
    c = r.coefficients
    cd = float(-c[:3] @ d)
    side = c[:3] + cd * d
    row.update({"cfd": c.tolist(), "cd": cd, "side_over_drag": float(np.linalg.norm(side) / cd),
                "settled": r.settled, "steps": r.steps, "wall_s": r.wall_s, "flow_throughs": r.flow_throughs,
                "relative_change": r.relative_change, "ms_per_step": 1000 * r.wall_s / max(r.steps, 1)})
    _append(Path(args.results), row)
    shutil.rmtree(work / "run" / "case" / "constant", ignore_errors=True)




def cmd_fragment_set(args) -> None:
    """The example fragment (or a shape) at K Fibonacci directions on one mesh, one run after another."""
    from fragmodel.frames import alpha_beta_from_direction

    body, length, area = _body(args.shape, args.size_m)
    settings = _solver_settings(args)
    work = Path(args.workdir or tempfile.mkdtemp(prefix="set_"))
    work.mkdir(parents=True, exist_ok=True)
    mesh_path = work / "mesh.tar.gz"
    if mesh_path.exists():
        archive = mesh_path.read_bytes()
    else:
        archive = mesh_fragment(body, length, MeshSettings.preset(args.preset), work / "mesh")
        mesh_path.write_bytes(archive)
    dirs = fibonacci_directions(args.k)
    done = set()
    results = Path(args.results)
    if results.exists():
        for line in results.read_text().splitlines():
            r = json.loads(line)
            if r.get("case") == f"{args.shape}-set" and r.get("set_label") == args.label:
                done.add(r["index"])
    for i in range(args.start, args.k):
        if i in done:
            continue
        a, b = (math.degrees(float(x)) for x in alpha_beta_from_direction(dirs[i]))
        newt = compute_coefficients(body, dirs[i:i + 1], args.mach, area, length)[0]
        row = {"case": f"{args.shape}-set", "set_label": args.label, "index": i, "k": args.k,
               "mach": args.mach,
               "alpha_deg": a, "beta_deg": b, "direction": dirs[i].tolist(), "preset": args.preset,
               "cells": mesh_info(archive)["cells"], "reference_area_m2": area, "reference_length_m": length,
               "newtonian": newt.tolist(), "newtonian_cd": float(-newt[:3] @ dirs[i]),
               "settings": settings.to_dict(), "label": args.label}
        run_dir = work / f"o{i:03d}"
        shutil.rmtree(run_dir, ignore_errors=True)
        failures = []
        try:
            # an unsettled run is kept (flagged) rather than retried, to bound the cost on a shared
            # machine; a diverged one is retried once with the safer settings
            try:
                r = run_orientation(archive, a, b, args.mach, area, length, settings, run_dir / "a1",
                                    raise_unsettled=False)
            except CFDFailure as first:
                failures.append(first)
                r = run_orientation(archive, a, b, args.mach, area, length, settings.safer(), run_dir / "a2",
                                    raise_unsettled=False)
        except CFDFailure as exc:
            row.update({"failed": exc.reason, "message": exc.message, "steps": exc.steps,
                        "wall_s": exc.wall_s, "log_tail": exc.log_tail[-800:]})
            _append(results, row)
            continue
        c = r.coefficients
        cd = float(-c[:3] @ dirs[i])
        side = c[:3] + cd * dirs[i]
        nside = newt[:3] + row["newtonian_cd"] * dirs[i]
        row.update({"cfd": c.tolist(), "cd": cd, "side_over_drag": float(np.linalg.norm(side) / cd),
                    "newtonian_side_over_drag": float(np.linalg.norm(nside) / row["newtonian_cd"]),
                    "settled": r.settled, "steps": r.steps, "wall_s": r.wall_s,
                    "flow_throughs": r.flow_throughs,
                    "relative_change": r.relative_change, "retried": [f.reason for f in failures],
                    "ms_per_step": 1000 * r.wall_s / max(r.steps, 1)})
        _append(results, row)
        shutil.rmtree(run_dir, ignore_errors=True)


def cmd_correct(args) -> None:
    """Fit the CFD correction to a fragment set; held-out errors and side-to-drag ratios."""
    from fragmodel.aero.correction import fit_correction, newtonian_parts

    rows = [json.loads(x) for x in Path(args.results).read_text().splitlines()]
    rows = [r for r in rows if r.get("case") == f"{args.shape}-set" and r.get("set_label") == args.label
            and "cfd" in r]
    if not rows:
        raise SystemExit("no CFD rows for that set")
    body, length, area = _body(args.shape, args.size_m)
    d = np.array([r["direction"] for r in rows])
    cfd = np.array([r["cfd"] for r in rows])
    sur, base = newtonian_parts(body, d, rows[0]["mach"], area, length)
    fit = fit_correction(d, cfd, sur, base)
    print(f"{len(rows)} CFD directions ({sum(r['settled'] for r in rows)} settled), Mach {rows[0]['mach']}")
    print(f"side/drag: CFD mean {np.mean([r['side_over_drag'] for r in rows]):.3f}, Newtonian mean "
          f"{np.mean([r['newtonian_side_over_drag'] for r in rows]):.3f}")
    print(f"drag: CFD mean {np.mean([r['cd'] for r in rows]):.4f}, Newtonian mean "
          f"{np.mean([r['newtonian_cd'] for r in rows]):.4f}")
    print(f"wall s per orientation: median {np.median([r['wall_s'] for r in rows]):.1f}, steps median "
          f"{np.median([r['steps'] for r in rows]):.0f}, cells {rows[0]['cells']}")
    print(f"chosen {fit.chosen}; physical scale (windward, base) {np.round(fit.scale, 4).tolist()}")
    for key in ["surrogate", "physical"] + [fit.chosen]:
        if key in fit.cv:
            e = fit.cv[key]
            print(f"  held-out {key:32s} rmse {e['rmse']:.4f} per coefficient "
                  f"{np.round(e['rmse_per_coefficient'], 4).tolist()} max {e['max_abs']:.4f}")
    best_sh = min((k for k in fit.cv if k.startswith("sh ")), key=lambda k: fit.cv[k]["rmse"], default=None)
    if best_sh:
        print(f"  held-out {best_sh:32s} rmse {fit.cv[best_sh]['rmse']:.4f}")


def cmd_window(args) -> None:
    """Drag at equal flow times: the mean of -C_x over a window ending at each given time, from a
    run's ``history.csv`` (time_s,Cx,...), in flow-through times."""
    # default: D/U of the report's cylinder (D = 6 mm, Mach 1.7 in the Table 3-1 gas at 298 K)
    flow_time = args.flow_time_s or CYLINDER_D_M / (1.7 * math.sqrt(1.4 * 287.097 * 298.0))
    for path in args.history:
        h = np.loadtxt(path, delimiter=",", skiprows=1)
        tau = h[:, 0] / flow_time
        out = []
        for t_end in args.at:
            sel = (tau > t_end - args.window) & (tau <= t_end)
            if tau[-1] < t_end or sel.sum() < 2:
                out.append(f"{t_end:g} D/U: -")
                continue
            w = np.gradient(h[sel, 0])  # time-weighted (the adjustable time step varies)
            out.append(f"{t_end:g} D/U: {float(-np.sum(h[sel, 1] * w) / np.sum(w)):.4f}")
        print(f"{path}: {tau[-1]:.1f} D/U simulated; " + ", ".join(out))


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
        p.add_argument("--write-fields", action="store_true", help="write the final fields (SIGUSR1)")
        p.add_argument("--workdir", default=None)
        p.add_argument("--results", default=str(ROOT / "bench" / "results" / "validate_cfd.jsonl"))

    c = sub.add_parser("cylinder")
    common(c)
    c.add_argument("--far-d", type=float, default=4.5)
    c.add_argument("--first-cell-m", type=float, default=40e-6)
    c.add_argument("--n-theta", type=int, default=160)
    c.add_argument("--n-r", type=int, default=120)
    c.add_argument("--half", action="store_true", help="half domain with a symmetry plane on y = 0")
    b = sub.add_parser("body")
    common(b)
    b.add_argument("--shape", default="sphere", choices=["sphere", "cube", "example"])
    b.add_argument("--size-m", type=float, default=0.03)
    b.add_argument("--mach", type=float, default=3.0)
    b.add_argument("--alpha", type=float, default=0.0)
    b.add_argument("--beta", type=float, default=0.0)
    b.add_argument("--preset", default="coarse")
    fs = sub.add_parser("fragment-set")
    common(fs)
    fs.add_argument("--shape", default="example", choices=["sphere", "cube", "example"])
    fs.add_argument("--size-m", type=float, default=0.03)
    fs.add_argument("--mach", type=float, default=3.0)
    fs.add_argument("--k", type=int, default=20)
    fs.add_argument("--start", type=int, default=0)
    fs.add_argument("--preset", default="coarse")
    co = sub.add_parser("correct")
    co.add_argument("--shape", default="example", choices=["sphere", "cube", "example"])
    co.add_argument("--size-m", type=float, default=0.03)
    co.add_argument("--label", default="")
    co.add_argument("--results", default=str(ROOT / "bench" / "results" / "validate_cfd.jsonl"))
    w = sub.add_parser("window", help="drag at equal flow times from history.csv files")
    w.add_argument("history", nargs="+")
    w.add_argument("--at", type=float, nargs="+", default=[10, 20, 30, 40, 50])
    w.add_argument("--window", type=float, default=5.0, help="flow-through times")
    w.add_argument("--flow-time-s", type=float, default=None,
                   help="the flow-through time L_r/U in s (default: the Mach 1.7 cylinder's D/U)")
    s = sub.add_parser("summary")
    s.add_argument("--results", default=str(ROOT / "bench" / "results" / "validate_cfd.jsonl"))
    args = ap.parse_args(argv)
    {"cylinder": cmd_cylinder, "body": cmd_body, "fragment-set": cmd_fragment_set, "correct": cmd_correct,
     "summary": cmd_summary, "window": cmd_window}[args.cmd](args)


if __name__ == "__main__":
    main()
