"""This tree's flight kernels against an earlier revision's, side by side (issue 13).

The speed-ratio guard (tests/flight/test_lanes.py) compares the lane and scalar kernels of one
tree in one process; since both kernels share the flow angles' branch-free atan2 they agree bit
for bit, so "today's kernel" of the issue (the scalar kernel with libm's atan2, before the lane
work) is no longer in the tree. This script puts it back beside the current code: it checks out
``--baseline`` (default: the last commit before the atan2 change) into a temporary git worktree
and runs the report's orientation study in a subprocess for each tree, interleaved, so load from
other work hits both alike; medians of wall and process CPU time (the steadier figure on a shared
machine). Each tree has its own numba cache directory. The members' results are compared too:
the kernels' flow angles differ in the last bits, so distances differ at rounding level.

``--study`` also runs the example study (``make demo``: ``fragmodel study
examples/report-study.toml``, default workers) in each tree, interleaved: the baseline with
``FRAGMODEL_FLIGHT_KERNEL=scalar`` (the issue's "today"), this tree with its default (lanes) and
with the scalar kernel; the figure is the summary's ``runtime.integration_wall_s``.

    .venv/bin/python bench/bench_vs_rev.py --runs 5
    .venv/bin/python bench/bench_vs_rev.py --baseline 091282e --runs 5 --json out.json
    .venv/bin/python bench/bench_vs_rev.py --runs 5 --study
    .venv/bin/python bench/bench_vs_rev.py --runs 5 --study --previous HEAD   # a change's effect too
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = "091282e"  # main before issue 11/13's work of 2026-12-20: libm atan2 in both kernels

# The measured program, run once per tree: the report's orientation study (100 members of the
# example fragment, zero spin, random attitude; 5-degree Newtonian table at Mach 2.5/4/7.5; RK4
# dt = 1e-5 s; 2.5 -> 1 km/s, no gravity), on one core, after a warm-up that compiles or loads
# the kernels. Only public names that every revision since issue 13 has.
PROGRAM = r"""
import json, sys, time
import numpy as np
from fragmodel.aero.build import build_table
from fragmodel.flight import Body, FlightConfig, IntegratorConfig, StopConditions, fly_batch
from fragmodel.frames import random_quaternions
from fragmodel.geometry import example_fragment

kernel, n = sys.argv[1], int(sys.argv[2])
frag = example_fragment()
table = build_table(frag, [2.5, 4.0, 7.5], 5.0)
body = Body(frag.mass.mass_kg, frag.mass.inertia_kg_m2)
cfg = FlightConfig(stops=StopConditions(horizontal_speed_m_s=1000.0),
                   integrator=IntegratorConfig(method="rk4", dt_s=1e-5))
y = np.zeros((n, 13)); y[:, 3] = 2500.0
for i in range(n):
    y[i, 6:10] = random_quaternions(np.random.default_rng(np.random.SeedSequence(2024, spawn_key=(i,))))
fly_batch(body, table, y[:2], cfg, workers=1, kernel=kernel)
w0, c0 = time.perf_counter(), time.process_time()
res = fly_batch(body, table, y, cfg, workers=1, kernel=kernel)
print(json.dumps({"wall": time.perf_counter() - w0, "cpu": time.process_time() - c0,
                  "steps": int(res.steps.sum()), "distance": res.distance_m.tolist(),
                  "steps_each": res.steps.tolist()}))
"""


def _run(tree: Path, cache: Path, kernel: str, n: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache))
    out = subprocess.run([sys.executable, "-c", PROGRAM, kernel, str(n)], cwd=tree, env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


STUDY = "from fragmodel.cli import main; raise SystemExit(main())"


def _study(tree: Path, cache: Path, kernel: str, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_CACHE_DIR=str(cache), FRAGMODEL_FLIGHT_KERNEL=kernel)
    subprocess.run([sys.executable, "-c", STUDY, "study", "examples/report-study.toml", "--out", str(out),
                    "--no-progress"], cwd=tree, env=env, capture_output=True, text=True, check=True)
    rt = json.loads((out / "summary.json").read_text())["runtime"]
    return {"integration": rt["integration_wall_s"], "wall": rt["wall_s"], "steps": rt["steps"]}


def study(base: Path, tmp: Path, caches: dict, runs: int, previous: tuple[str, Path] | None = None) -> dict:
    cases = [("baseline, scalar kernel", base, "scalar"), ("this tree, scalar kernel", ROOT, "scalar"),
             ("this tree, lanes (default)", ROOT, "lanes")]
    if previous is not None:  # another revision's default, to see one change's effect in the same run
        cases.insert(2, (f"{previous[0]}, lanes (default)", previous[1], "lanes"))
    rows: dict[str, list[dict]] = {name: [] for name, _, _ in cases}
    for _name, tree, kernel in cases:  # first run of each: compile / fill the cache, not counted
        _study(tree, caches[str(tree)], kernel, tmp / "study-warm")
    for r in range(runs):
        for name, tree, kernel in cases:
            rows[name].append(_study(tree, caches[str(tree)], kernel, tmp / f"study-{r}"))
        print(f"study run {r + 1}/{runs} done, load {os.getloadavg()[0]:.1f}", file=sys.stderr)
    print(f"\n## example study (make demo), default workers, {runs} interleaved runs")
    print("| case | integration median (runs) | study wall median | vs baseline |")
    print("|---|---|---|---|")
    ref = statistics.median(x["integration"] for x in rows[cases[0][0]])
    out = {}
    for name, xs in rows.items():
        i = statistics.median(x["integration"] for x in xs)
        w = statistics.median(x["wall"] for x in xs)
        out[name] = dict(integration_s=i, study_wall_s=w, integration_runs=[x["integration"] for x in xs],
                         steps=xs[0]["steps"])
        runs_s = ", ".join(f"{x['integration']:.2f}" for x in xs)
        print(f"| {name} | {i:.2f} s ({runs_s}) | {w:.1f} s | {ref / i:.2f}x |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline", default=DEFAULT_BASELINE, help="git revision to compare against")
    ap.add_argument("--runs", type=int, default=5, help="interleaved runs per case (median)")
    ap.add_argument("--n", type=int, default=100, help="trajectories (default 100, the report's)")
    ap.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    ap.add_argument("--study", action="store_true", help="also the example study (make demo) in each tree")
    ap.add_argument("--previous", metavar="REV", help="with --study: also the study in REV (its default "
                    "kernel), e.g. the commit before a change")
    args = ap.parse_args(argv)
    study_out = None

    with tempfile.TemporaryDirectory(prefix="bench-rev-") as tmp:
        tmp = Path(tmp)
        base = tmp / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(base),
                        args.baseline], check=True)
        prev = None
        if args.previous:
            prev = tmp / "previous"
            subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(prev),
                            args.previous], check=True)
        try:
            cases = [("baseline scalar", base, "scalar"), ("baseline lanes", base, "lanes"),
                     ("this tree scalar", ROOT, "scalar"), ("this tree lanes", ROOT, "lanes")]
            caches = {str(base): tmp / "cache-base", str(ROOT): tmp / "cache-here"}
            if prev is not None:
                caches[str(prev)] = tmp / "cache-previous"
            rows: dict[str, list[dict]] = {name: [] for name, _, _ in cases}
            for _name, tree, kernel in cases:  # compile once into each tree's own cache
                _run(tree, caches[str(tree)], kernel, 2)
            for r in range(args.runs):
                for name, tree, kernel in cases:
                    rows[name].append(_run(tree, caches[str(tree)], kernel, args.n))
                print(f"run {r + 1}/{args.runs} done, load {os.getloadavg()[0]:.1f}", file=sys.stderr)
            if args.study:
                study_out = study(base, tmp, caches, max(3, args.runs),
                                  None if prev is None else (args.previous, prev))
        finally:
            for tree in (base, prev):
                if tree is not None:
                    subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                                   check=False)

    import numpy as np

    print(f"\n## orientation study, {args.n} trajectories, one core; {args.runs} interleaved runs; "
          f"baseline {args.baseline}")
    print("| kernel | wall median | CPU median | M steps/s (CPU) | vs baseline scalar (CPU) |")
    print("|---|---|---|---|---|")
    ref_cpu = statistics.median(x["cpu"] for x in rows["baseline scalar"])
    out = {}
    for name, xs in rows.items():
        w = statistics.median(x["wall"] for x in xs)
        c = statistics.median(x["cpu"] for x in xs)
        steps = xs[0]["steps"]
        out[name] = dict(wall_s=w, cpu_s=c, steps=steps, wall_runs=[x["wall"] for x in xs],
                         cpu_runs=[x["cpu"] for x in xs])
        print(f"| {name} | {w * 1e3:.0f} ms | {c * 1e3:.0f} ms | {steps / c / 1e6:.2f} | "
              f"{ref_cpu / c:.2f}x |")
    a = np.array(rows["baseline scalar"][0]["distance"])
    b = np.array(rows["this tree lanes"][0]["distance"])
    rel = np.abs(b - a) / np.abs(a)
    same_steps = rows["baseline scalar"][0]["steps_each"] == rows["this tree lanes"][0]["steps_each"]
    print(f"\nthis tree's lanes vs the baseline's scalar kernel: distance max relative difference "
          f"{rel.max():.3g} (median {np.median(rel):.3g}); identical step counts: {same_steps}")
    if args.json:
        out["distance_rel_diff_max"] = float(rel.max())
        out["identical_steps"] = same_steps
        if study_out is not None:
            out["study"] = study_out
        Path(args.json).write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
