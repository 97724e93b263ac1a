"""The report's orientation study (section 5.1) flown with several coefficient tables side by side
(issue 14): the Newtonian surrogate and the CFD-corrected table from ``bench/cfd_campaign.py``.

Each table is a CSV of ``GET .../coefficients?format=csv`` (or a ``.npz`` of ``fragmodel aero
build``). For each, a study file is written with the report's set-up (example fragment, 100
uniformly random attitudes with the same seed, 2.5 km/s, no spin, RK4 dt = 1e-5 s, stop at 1 km/s
horizontal velocity, constant atmosphere, no gravity, drift stations every 20 m) and run with
``fragmodel study``; the lines printed compare the distance spread, the mean lateral drift as a
fraction of the downrange distance (the report's 0.8 % at 20 m and 1.5 % at 100 m) and the
final tumbling rates. The same seed gives every table the same 100 initial attitudes, so the
differences are the tables'.

    .venv/bin/python bench/cfd_study.py surrogate=OUT/surrogate.csv corrected=OUT/corrected.csv \\
        --out bench/results/cfd_study --json bench/results/cfd_study.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REPORT = {"drift_20m_pct": 0.8, "drift_100m_pct": 1.5}

STUDY = """\
[fragment]
example = true

[aero]
method = "table"
table = "{table}"

[initial]
velocity_m_s = [2500.0, 0.0, 0.0]

[stop]
horizontal_speed_m_s = 1000.0
time_s = 1.0

[environment]
atmosphere = "constant"
gravity = false

[integrator]
method = "rk4"
dt_s = 1e-5

[ensemble]
n = {n}
seed = 20200905
attitude = "uniform"
angular_speed_deg_s = 0.0

[analyses]
orientation = true
tumbling = false
drift_stations_m = [20.0, 40.0, 60.0, 80.0, 100.0]
bootstrap = 1000
"""


def run(name: str, table: Path, out: Path, n: int) -> dict:
    case = out / name
    case.mkdir(parents=True, exist_ok=True)
    toml = case / "study.toml"
    toml.write_text(STUDY.format(table=table.resolve(), n=n))
    cmd = [sys.executable, "-m", "fragmodel.cli", "study", str(toml), "--out", str(case / "out"),
           "--no-progress"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{name}: fragmodel study failed ({done.returncode}):\n{done.stderr[-3000:]}")
    s = json.loads((case / "out" / "summary.json").read_text())["orientation_study"]
    drift = {round(d["x_m"]): d for d in s["lateral_drift"]}
    return {
        "table": str(table),
        "distance_m": {k: s["distance_m"][k] for k in ("p05", "median", "p95", "mean")},
        "drift_mean_pct": {x: 100 * d["mean_ratio"] for x, d in drift.items()},
        "drift_max_pct": {x: 100 * d["max_ratio"] for x, d in drift.items()},
        "n_reached": {x: d["n_reached"] for x, d in drift.items()},
        "final_angular_speed_deg_s_median": s["final_angular_speed_deg_s"]["median"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("tables", nargs="+", help="NAME=PATH of a coefficient table (.csv or .npz)")
    ap.add_argument("--n", type=int, default=100, help="members (the report's 100)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "cfd_study"))
    ap.add_argument("--json", default=None, help="write the comparison here")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rows = {}
    for spec in args.tables:
        name, sep, path = spec.partition("=")
        if not sep or not Path(path).is_file():
            raise SystemExit(f"{spec!r}: give NAME=PATH of an existing table file")
        rows[name] = run(name, Path(path), out, args.n)
    print(f"{'table':12s} {'dist p05':>8s} {'median':>7s} {'p95':>7s} {'drift20':>8s} {'drift100':>8s} "
          f"{'(n100)':>6s} {'max20':>6s} {'omega50 deg/s':>13s}")
    print(f"{'report 5.1':12s} {'':8s} {'':7s} {'':7s} {REPORT['drift_20m_pct']:7.2f}% "
          f"{REPORT['drift_100m_pct']:7.2f}%")
    for name, r in rows.items():
        d = r["distance_m"]
        print(f"{name:12s} {d['p05']:8.1f} {d['median']:7.1f} {d['p95']:7.1f} "
              f"{r['drift_mean_pct'][20]:7.2f}% "
              f"{r['drift_mean_pct'][100]:7.2f}% {r['n_reached'][100]:6d} {r['drift_max_pct'][20]:5.2f}% "
              f"{r['final_angular_speed_deg_s_median']:13.0f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"report": REPORT, "tables": rows}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
