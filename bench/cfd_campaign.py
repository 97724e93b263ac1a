"""A CFD-corrected coefficient table of the example fragment, computed through the catalogue
service (issue 14): the fragment is uploaded, a ``method = "openfoam"`` aero database with K
directions is requested, the aero workers mesh it once and run one rhoCentralFoam orientation
per job, and the assembled table (CFD at the K nodes, the corrected surrogate elsewhere) is
downloaded with every orientation's outcome.

Needs a running API in Celery mode and workers on the ``aero`` queue (README, "The catalogue
service"); for example::

    export FRAGCAT_DATABASE_URL=postgresql://postgres@127.0.0.1:5432/fragcat_cfd
    export FRAGCAT_BLOB_DIR=/var/tmp/fragcat_cfd/blobs FRAGCAT_JOB_RUNNER=celery
    export FRAGCAT_BROKER_URL=redis://127.0.0.1:6379/5
    .venv/bin/fragcat db upgrade && .venv/bin/fragcat serve --port 8765 &
    .venv/bin/fragcat worker --queues aero --concurrency 2 &
    .venv/bin/python bench/cfd_campaign.py --api http://127.0.0.1:8765 --k 30 --mach 4 \\
        --out bench/results/cfd_campaign

Writes ``OUT/orientations.json`` (the API's orientation list), ``OUT/corrected.csv`` (the
table, the CSV of ``GET .../coefficients?format=csv``), ``OUT/surrogate.csv`` (the Newtonian
table of the same grid, for the side-by-side study) and prints one line per orientation:
CFD and surrogate drag and side-to-drag ratio. Resubmitting resumes: the service deduplicates
the requests by their input hash.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fragmodel.frames import flight_direction  # noqa: E402
from services.client import CatalogueClient  # noqa: E402

EXAMPLE = ROOT / "fragmodel" / "data" / "example_fragment.stl"


def solver_options(args) -> dict:
    return {
        "mesh": args.preset,
        "solver": {
            "reconstruction": args.reconstruction,
            "max_courant": args.courant,
            "startup_flow_times": args.startup,
            "settle_window_flow_times": args.window,
            "settle_rel_tol": args.tol,
            "min_flow_times": args.min_flow_times,
            "max_flow_times": args.max_flow_times,
            "max_wall_s": args.max_wall_s,
            "max_steps": args.max_steps,
        },
        "directions": args.k,
    }


def wind_axes(c, alpha_deg, beta_deg) -> tuple[float, float]:
    """(drag C_D = -C_F . d, |side force| = |C_F + C_D d|) of a body-axis coefficient row."""
    d = flight_direction(np.deg2rad(alpha_deg), np.deg2rad(beta_deg))
    f = np.asarray(c[:3], dtype=float)
    cd = float(-f @ d)
    return cd, float(np.linalg.norm(f + cd * d))


def solver_cpu_s(log: str) -> float:
    """The solver's own CPU time, the last ``ExecutionTime = X s`` line of its log (wall time on a
    shared machine says little; ``ClockTime`` is the wall time)."""
    m = re.findall(r"^ExecutionTime = ([0-9.eE+-]+) s", log, flags=re.M)
    return float(m[-1]) if m else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--api", required=True, help="the API's base URL")
    ap.add_argument("--key", default=None, help="X-API-Key, if the server requires one")
    ap.add_argument("--k", type=int, default=30, help="CFD directions, spread over the sphere")
    ap.add_argument("--mach", type=float, default=4.0)
    ap.add_argument("--step-deg", type=float, default=5.0, help="the table's grid spacing, degrees")
    ap.add_argument("--preset", default="coarse", help="mesh preset")
    ap.add_argument("--reconstruction", default="upwind")
    ap.add_argument("--courant", type=float, default=0.3)
    ap.add_argument("--startup", type=float, default=1.0,
                    help="first-order start-up, flow-through times L_r/U")
    ap.add_argument("--window", type=float, default=1.0, help="settling window, L_r/U")
    ap.add_argument("--tol", type=float, default=0.01, help="settling tolerance, relative to |C_F|")
    ap.add_argument("--min-flow-times", type=float, default=4.0)
    ap.add_argument("--max-flow-times", type=float, default=6.0)
    ap.add_argument("--max-wall-s", type=float, default=600.0, help="per orientation run, s")
    ap.add_argument("--max-steps", type=int, default=40000)
    ap.add_argument("--timeout-s", type=float, default=4 * 3600.0, help="wait for the whole table, s")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "cfd_campaign"))
    ap.add_argument("--only-done", action="store_true",
                    help="do not wait for the K runs: request the table of the directions whose runs "
                         "are done so far (a list of [alpha, beta]; the service reuses those runs and "
                         "the mesh, runs nothing and assembles it at once)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    client = CatalogueClient(args.api, args.key, timeout_s=120)
    frag = client.create_fragment_from_mesh(EXAMPLE, length_unit="mm", density_kg_m3=7800.0,
                                            name="example fragment (CFD campaign)")
    sur = client.create_aero_database(frag.id, mach=[args.mach], step_deg=args.step_deg, method="newtonian")
    db = client.create_aero_database(frag.id, mach=[args.mach], step_deg=args.step_deg, method="openfoam",
                                     options=solver_options(args))
    print(f"fragment {frag.id}; surrogate table {sur.id}; openfoam table {db.id}: "
          f"{db.chunks_total} orientation runs", flush=True)
    if args.only_done:
        listed = client.request("GET", f"/fragments/{frag.id}/aero-databases/{db.id}/orientations").json()
        done = [[o["alpha_deg"], o["beta_deg"]] for o in listed["data"] if o["status"] == "done"]
        options = {**solver_options(args), "directions": done}
        db = client.create_aero_database(frag.id, mach=[args.mach], step_deg=args.step_deg,
                                         method="openfoam", options=options)
        print(f"openfoam table {db.id} of the {len(done)} directions done so far: "
              f"{db.chunks_done}/{db.chunks_total} reused", flush=True)
    base = f"/fragments/{frag.id}/aero-databases/{db.id}"
    t0 = time.monotonic()
    last = None
    while True:
        row = client.get_aero_database(frag.id, db.id)
        if (row.chunks_done, row.status) != last:
            last = (row.chunks_done, row.status)
            print(f"  {time.monotonic() - t0:7.0f} s  {row.status:8s} {row.chunks_done}/{row.chunks_total}",
                  flush=True)
        if row.status in ("ready", "failed"):
            break
        if time.monotonic() - t0 > args.timeout_s:
            print("timed out waiting for the table", file=sys.stderr)
            return 2
        time.sleep(5.0)
    orient = client.request("GET", f"{base}/orientations").json()
    (out / "orientations.json").write_text(json.dumps(orient, indent=1))
    if row.status != "ready":
        print(f"table failed: {row.error}", file=sys.stderr)
        return 1
    (out / "corrected.csv").write_bytes(client.get_coefficients_csv(frag.id, db.id))
    client.wait_aero_database(sur, timeout_s=600)
    (out / "surrogate.csv").write_bytes(client.get_coefficients_csv(frag.id, sur.id))
    sur_coef = client.get_coefficients(frag.id, sur.id)
    alphas, betas = list(sur_coef.alpha_deg), list(sur_coef.beta_deg)
    arr = np.asarray(sur_coef.coefficients)
    print(f"{'alpha':>7s} {'beta':>6s} {'status':7s} {'CD cfd':>7s} {'CD sur':>7s} "
          f"{'s/d cfd':>7s} {'s/d sur':>7s} {'steps':>6s} {'wall s':>6s} {'CPU s':>6s} settled")
    ratios = []
    for o in orient["data"]:
        a, b = o["alpha_deg"], o["beta_deg"]
        ia, ib = (int(np.argmin(np.abs(np.subtract(grid, v)))) for grid, v in ((alphas, a), (betas, b)))
        s = arr[0, ia, ib]
        cd_s, side_s = wind_axes(s, a, b)
        if o["status"] != "done":
            print(f"{a:7.1f} {b:6.1f} {o['status']:7s} {'':7s} {cd_s:7.3f} {'':7s} {side_s / cd_s:7.3f} "
                  f"{o.get('reason') or ''}")
            continue
        cd_c, side_c = wind_axes(o["coefficients"], a, b)
        cpu = solver_cpu_s(client.request("GET", o["log_url"]).text) if o.get("log_url") else float("nan")
        ratios.append((cd_c, side_c, cd_s, side_s, o["steps"], o["wall_s"], cpu, o["flow_throughs"]))
        print(f"{a:7.1f} {b:6.1f} {o['status']:7s} {cd_c:7.3f} {cd_s:7.3f} {side_c / cd_c:7.3f} "
              f"{side_s / cd_s:7.3f} {o['steps']:6d} {o['wall_s']:6.0f} {cpu:6.0f} {o['settled']}")
    if ratios:
        r = np.asarray(ratios)
        summary = {
            "runs": len(r), "cd_cfd_mean": r[:, 0].mean(), "cd_surrogate_mean": r[:, 2].mean(),
            "side_over_drag_cfd_mean": np.mean(r[:, 1] / r[:, 0]),
            "side_over_drag_surrogate_mean": np.mean(r[:, 3] / r[:, 2]),
            "steps_median": np.median(r[:, 4]), "wall_s_median": np.median(r[:, 5]),
            "solver_cpu_s_median": np.median(r[:, 6]), "flow_throughs_median": np.median(r[:, 7]),
        }
        (out / "summary.json").write_text(json.dumps({k: float(v) for k, v in summary.items()}, indent=1))
        sm = summary
        print(f"mean over {len(r)} runs: CD cfd {sm['cd_cfd_mean']:.3f} surrogate "
              f"{sm['cd_surrogate_mean']:.3f}; side/drag cfd {sm['side_over_drag_cfd_mean']:.3f} surrogate "
              f"{sm['side_over_drag_surrogate_mean']:.3f}; median {sm['steps_median']:.0f} steps, "
              f"{sm['wall_s_median']:.0f} s wall, {sm['solver_cpu_s_median']:.0f} s solver CPU")
    if orient.get("correction"):
        print(json.dumps(orient["correction"], indent=1)[:4000])
    print(f"wrote {out}/orientations.json, corrected.csv, surrogate.csv")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
