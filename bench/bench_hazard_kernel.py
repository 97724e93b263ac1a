"""Where a hazard study's flights spend their time (issue 22): the lane kernel's speed, one core,
on the hazard members' flights with each costly feature switched off in turn.

The first ``--n`` members of ``examples/hazard-cylinder.toml`` flown as its first shape (the
bundled example fragment, scaled to their Mott masses), random attitudes, launched in the belt at
1.5 km/s, for ``--time`` seconds of flight (no ground: every member flies the same time):

- rate-damped table (24 columns per corner) or the same table without its derivatives (6);
- standard atmosphere (exp/pow per lane and derivative) or constant air;
- the scaled step (8 lengths, 0.8 rad: the fragments tumble through a table cell nearly every
  stage) or the report's fixed 1e-5 s step (a fraction of a degree per step).

Each case ``--runs`` times, median of the process CPU time (the steadier figure on a shared
machine), M steps per CPU second.

``--code-path`` separates the damped code path's cost from the damped dynamics: the fixed step in
constant air with the real rate derivatives, with the same table's derivatives set to zero (the
damped code path, the undamped dynamics) and without them (the undamped path).

    .venv/bin/python bench/bench_hazard_kernel.py --runs 3
    .venv/bin/python bench/bench_hazard_kernel.py --code-path --time 0.1
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--time", type=float, default=0.3, help="seconds of flight per member (default 0.3)")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--code-path", action="store_true",
                    help="only the damped code path against the undamped one (zeroed derivatives)")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from fragmodel.flight import (
        Body,
        EnvironmentConfig,
        FlightConfig,
        IntegratorConfig,
        StopConditions,
        fly_batch,
    )
    from fragmodel.flight.state import STATE_SIZE
    from fragmodel.hazard.config import load_hazard
    from fragmodel.hazard.run import build_shapes, member_draws

    cfg = load_hazard(ROOT / "examples" / "hazard-cylinder.toml")
    src = cfg.source_object()
    shape = build_shapes(cfg)[0]
    idx = np.arange(args.n)
    field = src.sample(idx, 1)
    draws = member_draws(idx, 1, [1.0], (0.0, 0.0))
    y0 = np.zeros((args.n, STATE_SIZE))
    y0[:, 3:6] = field.speed_m_s[:, None] * field.direction
    y0[:, 6:10] = draws["quaternion"]
    m0 = shape.fragment.mass.mass_kg
    scale = np.cbrt(field.mass_kg / m0)
    body = Body(m0, shape.fragment.mass.inertia_kg_m2)
    stop = StopConditions(time_s=args.time)

    def cpu_rate(aero, c) -> tuple[int, float]:
        fly_batch(body, aero, y0[:4], c, scale=scale[:4], workers=1, progress=False)
        cpu = []
        for _ in range(args.runs):
            t0 = time.process_time()
            r = fly_batch(body, aero, y0, c, scale=scale, workers=1, progress=False)
            cpu.append(time.process_time() - t0)
        return int(r.steps.sum()), statistics.median(cpu)

    print(f"{args.n} members, {args.time} s of flight each, one core, CPU median of {args.runs}")
    if args.code_path:
        from fragmodel.aero.table import CoefficientTable

        t = shape.aero
        zero = CoefficientTable(t.mach, t.alpha_deg, t.beta_deg, t.coefficients, t.reference_area_m2,
                                t.reference_length_m, moment_center_m=t.moment_center_m,
                                damping=np.zeros_like(t.damping))
        env = EnvironmentConfig(atmosphere="constant", start_altitude_m=1.0, gravity=True)
        print("| case | steps | CPU | ns per step |")
        print("|---|---|---|---|")
        cases = (("rate derivatives", t, True), ("zeroed derivatives, damped path", zero, True),
                 ("undamped path", t, False))
        for name, aero, damping in cases:
            c = FlightConfig(stops=stop, integrator=IntegratorConfig(dt_s=1e-5), rate_damping=damping,
                             environment=env)
            steps, med = cpu_rate(aero, c)
            print(f"| {name} | {steps:,} | {med:.2f} s | {med / steps * 1e9:.0f} |", flush=True)
        return
    print("| table | atmosphere | step | steps | CPU | M steps/s |")
    print("|---|---|---|---|---|---|")
    for damping in (True, False):
        for atm in ("standard", "constant"):
            for step in ("scaled", "fixed"):
                integ = (IntegratorConfig(step="scaled", lengths_per_step=8.0, rad_per_step=0.8)
                         if step == "scaled" else IntegratorConfig(dt_s=1e-5))
                c = FlightConfig(stops=stop, integrator=integ, rate_damping=damping,
                                 environment=EnvironmentConfig(atmosphere=atm, start_altitude_m=1.0,
                                                               gravity=True))
                steps, med = cpu_rate(shape.aero, c)
                print(f"| {'damped' if damping else 'undamped'} | {atm} | {step} | {steps:,} | {med:.2f} s "
                      f"| {steps / med / 1e6:.2f} |", flush=True)


if __name__ == "__main__":
    main()
