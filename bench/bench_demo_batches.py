"""The example study's integration broken down by batch: each kernel on one and on all cores.

Runs the study once (``--config``, default ``make demo``'s examples/report-study.toml) with
:func:`fragmodel.flight.fly_batch` recorded, then flies every recorded batch again in this process:
the scalar and the lane kernel, on one worker and on ``os.cpu_count()`` threads (``fly_batch``'s
default for ``workers > 1``), the cases in alternating order over ``--runs`` rounds. Prints the
median seconds and M steps/s per batch and the totals: where `make demo`'s integration goes, and
how well each kernel uses the second core (issue 13; docs/benchmarks.md).

    .venv/bin/python bench/bench_demo_batches.py --runs 5
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

import fragmodel.flight as FL
from fragmodel.ensemble.study.config import load_study
from fragmodel.ensemble.study.run import run_study


def record(config_path):
    """The study's fly_batch calls: (body, aero, states, config, scale) each."""
    calls = []
    original = FL.fly_batch

    def spy(body, aero, states, config, **kw):
        calls.append((body, aero, np.array(states), config, kw.get("scale")))
        return original(body, aero, states, config, **kw)

    FL.fly_batch = spy  # the study imports it from fragmodel.flight at call time
    try:
        with tempfile.TemporaryDirectory() as out:
            run_study(load_study(config_path), out, progress=False)
    finally:
        FL.fly_batch = original
    return calls


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default="examples/report-study.toml")
    ap.add_argument("--runs", type=int, default=5, help="rounds of every case (median)")
    args = ap.parse_args()
    calls = record(args.config)
    cores = os.cpu_count() or 1
    cases = [("scalar", 1), ("lanes", 1), ("scalar", cores), ("lanes", cores)]
    times: dict = {(k, w, b): [] for k, w in cases for b in range(len(calls))}
    steps: dict = {}
    for r in range(args.runs):
        for k, w in cases if r % 2 == 0 else cases[::-1]:
            for b, (body, aero, states, config, scale) in enumerate(calls):
                t0 = time.perf_counter()
                res = FL.fly_batch(body, aero, states, config, scale=scale, workers=w, kernel=k)
                times[(k, w, b)].append(time.perf_counter() - t0)
                steps[b] = int(res.steps.sum())
    print(f"{len(calls)} batches ({', '.join(str(len(c[2])) for c in calls)} members; "
          f"{', '.join(f'{steps[b]:,}' for b in range(len(calls)))} steps), {args.runs} rounds, "
          f"load average {os.getloadavg()[0]:.2f}")
    print("| kernel, workers | " + " | ".join(f"batch {b + 1} s (M steps/s)" for b in range(len(calls)))
          + " | total s |")
    print("|---" * (len(calls) + 2) + "|")
    totals = {}
    for k, w in cases:
        med = [float(np.median(times[(k, w, b)])) for b in range(len(calls))]
        totals[(k, w)] = sum(med)
        cells = " | ".join(f"{m:.3f} ({steps[b] / m / 1e6:.2f})" for b, m in enumerate(med))
        print(f"| {k}, {w} | {cells} | {sum(med):.3f} |")
    for k in ("scalar", "lanes"):
        print(f"{k}: {cores} workers {totals[(k, 1)] / totals[(k, cores)]:.2f}x one worker")
    print(f"lanes on {cores} workers: {totals[('scalar', cores)] / totals[('lanes', cores)]:.2f}x the scalar "
          f"kernel on {cores} workers")


if __name__ == "__main__":
    main()
