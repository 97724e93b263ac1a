"""Speed of a hazard study (issue 22): ``examples/hazard-cylinder.toml`` with ``--n`` members on
this machine's cores, beside the plain ensemble's per-member cost measured in the same run.

- the hazard study: ``run_hazard`` (tables for the four shapes, flights to the ground with the
  scaled step, the analysis with its bootstrap), its parts' wall times, members/s, integration
  steps per member and steps/s;
- the plain ensemble: the report's orientation study (100 members of the example fragment, its
  5-degree Newtonian table at Mach 2.5 / 4 / 7.5, RK4 dt = 1e-5 s, 2.5 -> 1 km/s, no gravity),
  ``--plain-runs`` times before and after the hazard study, median.

    .venv/bin/python bench/bench_hazard.py --n 100000 --json bench/results/hazard_100k.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def plain_ensemble_ms_per_member(runs: int) -> list[float]:
    from fragmodel.aero.build import build_table
    from fragmodel.flight import Body, FlightConfig, IntegratorConfig, StopConditions, fly_batch
    from fragmodel.flight.state import STATE_SIZE
    from fragmodel.frames import random_quaternions
    from fragmodel.geometry import example_fragment

    frag = example_fragment()
    table = build_table(frag, [2.5, 4.0, 7.5], 5.0)
    body = Body(frag.mass.mass_kg, frag.mass.inertia_kg_m2)
    n = 100
    y = np.zeros((n, STATE_SIZE))
    y[:, 3] = 2500.0
    y[:, 6:10] = random_quaternions(np.random.default_rng(1), n)
    cfg = FlightConfig(stops=StopConditions(horizontal_speed_m_s=1000.0),
                       integrator=IntegratorConfig(dt_s=1e-5))
    fly_batch(body, table, y[:4], cfg, progress=False)
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fly_batch(body, table, y, cfg, progress=False)
        out.append((time.perf_counter() - t0) / n * 1e3)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(ROOT / "examples" / "hazard-cylinder.toml"))
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--plain-runs", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from fragmodel.hazard.config import load_hazard
    from fragmodel.hazard.run import run_hazard

    print(f"load {os.getloadavg()[0]:.2f}; plain ensemble first", flush=True)
    plain = plain_ensemble_ms_per_member(args.plain_runs)
    cfg = load_hazard(args.config).with_overrides(n=args.n)
    t0 = time.perf_counter()
    res = run_hazard(cfg, progress=True)
    wall = time.perf_counter() - t0
    plain += plain_ensemble_ms_per_member(args.plain_runs)
    m = res.members
    steps = int(np.sum(m.steps))
    s = res.to_summary()
    out = {
        "n": args.n, "config": args.config, "wall_s": wall, "timing_s": res.timing_s,
        "members_per_s_flights": args.n / res.timing_s["flights"],
        "ms_per_member_flights": res.timing_s["flights"] / args.n * 1e3,
        "steps_per_member_mean": steps / args.n, "steps_per_member_median": float(np.median(m.steps)),
        "steps_per_member_p99": float(np.quantile(m.steps, 0.99)),
        "steps_per_s": steps / res.timing_s["flights"],
        "plain_ensemble_ms_per_member": plain, "plain_median_ms": statistics.median(plain),
        "hfd_m": s["hfd_m"]["value"], "hfd_ci95": s["hfd_m"]["ci95"], "tp12_hfd_m": s["tp12"]["hfd_m"],
        "policy_hfd_m": s["policy"]["hfd_m"], "convergence": s["convergence"], "warnings": s["warnings"],
        "flights": s["flights"], "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(), "load_after": os.getloadavg()[0],
    }
    print(json.dumps(out, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
