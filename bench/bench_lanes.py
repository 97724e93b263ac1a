"""Benchmark of the batched-lane RK4 kernel against the scalar kernel (issue 13), side by side.

Every comparison runs both kernels in the same process (the study: the same command), runs
interleaved so that load from other work hits both alike, medians reported, the load average
printed before each run. Wall time and process CPU time are both given: on a shared machine the
CPU time is the steadier figure (it does not count the time another process held the core).

1. The report's orientation study on one core: 100 trajectories of the example fragment, its
   5-degree Newtonian table at Mach 2.5 / 4 / 7.5, RK4 dt = 1e-5 s, 2.5 -> 1 km/s, ``workers=1``;
   results checked bit-identical between the kernels.
2. ``--lanes-sweep``: the same with 8, 16 and 32 lanes (how DEFAULT_LANES was chosen; the lane
   arrays' row stride ``lanes.KS`` = 32 is a compile-time constant, the most lanes one batch flies).
3. Both cores, ``--parallel-n`` (default 1000) trajectories: the lane kernel on 2 threads, on the
   2-process pool, on one core, and the issue's "today" (scalar kernel, process pool).
4. ``--study``: ``fragmodel study examples/report-study.toml`` with ``FRAGMODEL_FLIGHT_KERNEL``
   = scalar and = lanes, the summary's integration time.
5. ``--asm``: compile the lane kernel afresh in a subprocess (empty numba cache) and count the
   vector instructions in its machine code (gathers, ymm/zmm registers).
6. A paper projection of core-hours for 10^7 trajectories with both kernels.
7. ``--profile N``: only the lane kernel on the orientation study, N times, after writing
   ``/tmp/perf-<pid>.map`` for the compiled functions, so that ``perf`` names numba's JIT code (the
   llvmlite wheel has no perf JIT listener: ``NUMBA_ENABLE_PROFILING`` writes no map). Functions
   loaded from numba's cache are mapped from their object code's symbol table; run it under
   ``perf record -e cpu-clock`` (software event: hardware counters are not available in this VM).

    .venv/bin/python bench/bench_lanes.py --runs 5 --lanes-sweep --study --asm
    .venv/bin/python bench/bench_lanes.py --quick
    perf record -e cpu-clock -F 4000 -o lanes.perf .venv/bin/python bench/bench_lanes.py --profile 40
    perf report -i lanes.perf --sort sym
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fragmodel.aero.build import build_table
from fragmodel.flight import Body, FlightConfig, IntegratorConfig, StopConditions, fly_batch
from fragmodel.flight import lanes as L
from fragmodel.frames import random_quaternions
from fragmodel.geometry import example_fragment

ROOT = Path(__file__).resolve().parents[1]
V0, V_STOP, DT = 2500.0, 1000.0, 1e-5
FIELDS = ("stop_code", "time_s", "position_m", "velocity_m_s", "quaternion", "omega_body_rad_s", "steps",
          "mach_clamped_evaluations")


def _states(n: int, seed: int = 2024) -> np.ndarray:
    """The orientation study's members (bench_flight.py's): zero spin, random attitude."""
    y = np.zeros((n, 13))
    y[:, 3] = V0
    for i in range(n):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))
        y[i, 6:10] = random_quaternions(rng)
    return y


def _load() -> float:
    return os.getloadavg()[0]


def _timed(fn):
    loads = _load()
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - w0, time.process_time() - c0, loads, out


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in FIELDS)


def _med(xs):
    return statistics.median(xs)


def _fmt(xs, digits=3):
    return ", ".join(f"{x:.{digits}f}" for x in xs)


def one_core(body, table, cfg, n, runs, lanes_list):
    y = _states(n)
    cases = [("scalar", dict(kernel="scalar"))] + [(f"lanes K={k}", dict(kernel="lanes", lanes=k))
                                                   for k in lanes_list]
    for _, kw in cases:
        fly_batch(body, table, y[:2], cfg, workers=1, **kw)  # compile / load the cache
    rows = {name: {"wall": [], "cpu": [], "load": []} for name, _ in cases}
    ref = None
    same = True
    for _ in range(runs):
        for name, kw in cases:
            wall, cpu, load, res = _timed(lambda kw=kw: fly_batch(body, table, y, cfg, workers=1, **kw))
            rows[name]["wall"].append(wall)
            rows[name]["cpu"].append(cpu)
            rows[name]["load"].append(load)
            if ref is None:
                ref = res
            same = same and _same(res, ref)
    steps = int(ref.steps.sum())
    print(f"\n## {n} trajectories, one core (workers=1), {steps} RK4 steps, {runs} interleaved runs")
    print("| kernel | wall median (runs) | CPU median | M steps/s (wall) | M steps/s (CPU) | load avg |")
    print("|---|---|---|---|---|---|")
    out = {}
    for name, r in rows.items():
        mw, mc = _med(r["wall"]), _med(r["cpu"])
        out[name] = dict(wall_s=mw, cpu_s=mc, wall_runs=r["wall"], steps_per_s_wall=steps / mw,
                         steps_per_s_cpu=steps / mc)
        print(f"| {name} | {mw * 1e3:.0f} ms ({_fmt([x * 1e3 for x in r['wall']], 0)}) | {mc * 1e3:.0f} ms | "
              f"{steps / mw / 1e6:.2f} | {steps / mc / 1e6:.2f} | {_fmt(r['load'], 1)} |")
    base = out["scalar"]["cpu_s"]
    for name in out:
        if name != "scalar":
            print(f"{name}: {base / out[name]['cpu_s']:.2f}x the scalar kernel (CPU), "
                  f"{out['scalar']['wall_s'] / out[name]['wall_s']:.2f}x (wall)")
    print(f"every member bit-identical across kernels and lane counts: {same}")
    return dict(trajectories=n, steps=steps, cases=out, identical=same,
                steps_per_trajectory=steps / n)


def two_cores(body, table, cfg, n, runs):
    y = _states(n)
    cores = len(os.sched_getaffinity(0))
    cases = [("scalar, process pool (the issue's 'today')", dict(kernel="scalar", workers=cores,
                                                            parallel="processes")),
             ("lanes, threads", dict(kernel="lanes", workers=cores, parallel="threads")),
             ("lanes, process pool", dict(kernel="lanes", workers=cores, parallel="processes")),
             ("lanes, one core", dict(kernel="lanes", workers=1))]
    for _, kw in cases:  # start the pools, compile / load
        fly_batch(body, table, y[:64], cfg, **kw)
    rows = {name: {"wall": [], "cpu": [], "load": []} for name, _ in cases}
    ref = None
    same = True
    for _ in range(runs):
        for name, kw in cases:
            wall, cpu, load, res = _timed(lambda kw=kw: fly_batch(body, table, y, cfg, **kw))
            rows[name]["wall"].append(wall)
            rows[name]["load"].append(load)
            if ref is None:
                ref = res
            same = same and _same(res, ref)
    steps = int(ref.steps.sum())
    print(f"\n## {n} trajectories on {cores} cores, {steps} RK4 steps, {runs} interleaved runs "
          "(pools started before the runs)")
    print("| case | wall median (runs) | M steps/s | load avg |")
    print("|---|---|---|---|")
    out = {}
    for name, r in rows.items():
        mw = _med(r["wall"])
        out[name] = dict(wall_s=mw, wall_runs=r["wall"], steps_per_s=steps / mw)
        print(f"| {name} | {mw:.3f} s ({_fmt(r['wall'])}) | {steps / mw / 1e6:.2f} | {_fmt(r['load'], 1)} |")
    print(f"every member bit-identical across the cases: {same}")
    return dict(trajectories=n, steps=steps, cores=cores, cases=out, identical=same)


def study(runs: int, config: str):
    def once(kernel):
        with tempfile.TemporaryDirectory() as out:
            env = dict(os.environ, FRAGMODEL_FLIGHT_KERNEL=kernel)
            cmd = [str(ROOT / ".venv" / "bin" / "fragmodel"), "study", config, "--out", out, "--json",
                   "--no-progress"]
            load = _load()
            t0 = time.perf_counter()
            p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
            wall = time.perf_counter() - t0
            if p.returncode != 0:
                sys.exit(f"study failed ({p.returncode}): {p.stderr.strip()}")
            s = json.loads(p.stdout)
            rt = s["runtime"]
        return dict(command_s=wall, study_s=rt["wall_s"], integration_s=rt["integration_wall_s"],
                    steps=rt["steps"], trajectories=rt["trajectories"], load=load)

    once("lanes")  # warm caches (not counted)
    once("scalar")
    rows: dict[str, list[dict]] = {"scalar": [], "lanes": []}
    for _ in range(runs):
        for k in rows:
            rows[k].append(once(k))
    print(f"\n## fragmodel study {config} (make demo), default workers, {runs} interleaved runs per kernel")
    print("| kernel | integration median (runs) | study wall | command wall | steps | load avg |")
    print("|---|---|---|---|---|---|")
    out = {}
    for k, rs in rows.items():
        integ = [r["integration_s"] for r in rs]
        out[k] = dict(integration_s=_med(integ), integration_runs=integ,
                      study_s=_med([r["study_s"] for r in rs]), command_s=_med([r["command_s"] for r in rs]),
                      steps=rs[0]["steps"], trajectories=rs[0]["trajectories"])
        print(f"| {k} | {_med(integ):.2f} s ({_fmt(integ, 2)}) | {out[k]['study_s']:.1f} s | "
              f"{out[k]['command_s']:.1f} s | {rs[0]['steps']} | {_fmt([r['load'] for r in rs], 1)} |")
    print(f"integration {out['scalar']['integration_s'] / out['lanes']['integration_s']:.2f}x faster with "
          f"lanes; whole study {out['scalar']['study_s'] / out['lanes']['study_s']:.2f}x")
    return out


_ASM_SCRIPT = r"""
import re, numpy as np, warnings
from fragmodel.flight import Body, FlightConfig, StopConditions, fly_batch, lanes
from fragmodel.aero.table import CoefficientTable, direction_grid
a, b = direction_grid(10.0)
t = CoefficientTable([2.0, 4.0], a, b, np.zeros((2, a.size, b.size, 6)), 1e-4, 0.01)
y = np.zeros((2, 13)); y[:, 3] = 1000.0; y[:, 6] = 1.0
fly_batch(Body(0.01, np.eye(3) * 1e-6), t, y, FlightConfig(stops=StopConditions(time_s=1e-4)), workers=1)
asm = "\n".join(lanes.run_lanes.inspect_asm(s) for s in lanes.run_lanes.signatures)
print(len(re.findall(r"\bvgather", asm)), len(re.findall(r"%ymm", asm)), len(re.findall(r"%zmm", asm)),
      len(re.findall(r"\bv(add|mul|sub|div)pd", asm)), lanes.NOALIAS)
"""


def asm_check():
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        p = subprocess.run([sys.executable, "-c", _ASM_SCRIPT], capture_output=True, text=True, env=env,
                           cwd=ROOT, timeout=600)
    if p.returncode != 0:
        print(f"asm check failed: {p.stderr.strip()[-500:]}")
        return None
    g, ymm, zmm, packed, noalias = p.stdout.split()
    print(f"\n## machine code of run_lanes (fresh compile): {g} gathers, {ymm} ymm and {zmm} zmm operands, "
          f"{packed} packed double add/mul/sub/div; noalias option on: {noalias}")
    return dict(gathers=int(g), ymm=int(ymm), zmm=int(zmm), packed_double_ops=int(packed), noalias=noalias)


def projection(one, study_out, n_total=1e7):
    spt = one["steps_per_trajectory"]
    print(f"\n## paper projection: {n_total:.0e} trajectories like the orientation study's "
          f"({spt:.0f} steps each)")
    print("| kernel | steps/s per core (CPU, measured above) | core-hours integrating |")
    print("|---|---|---|")
    res = {}
    for name, c in one["cases"].items():
        ch = n_total * spt / c["steps_per_s_cpu"] / 3600
        res[name] = ch
        print(f"| {name} | {c['steps_per_s_cpu'] / 1e6:.2f} M | {ch:.0f} |")
    if study_out:
        for k, s in study_out.items():
            rest = (s["study_s"] - s["integration_s"]) / s["trajectories"]
            print(f"study, {k}: everything but the integration (table, statistics, figures, files) "
                  f"{rest * 1e3:.2f} ms per trajectory over {s['trajectories']} -> "
                  f"{rest * n_total / 3600:.0f} h per 1e7 if it scaled per trajectory")
    return res


def _keep_objects() -> dict:
    """Record the object code of every numba library compiled or loaded from here on."""
    import numba.core.codegen as cg

    kept: dict = {}
    orig = cg.CPUCodeLibrary._set_compiled_object

    def keep(self, value):
        kept[id(self)] = (self, bytes(value))
        return orig(self, value)

    cg.CPUCodeLibrary._set_compiled_object = keep  # type: ignore[method-assign]
    return kept


def write_perf_map(kept: dict) -> Path:
    """/tmp/perf-<pid>.map with every function (also linked-in leaves) of the recorded objects."""
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (lib, obj) in enumerate(kept.values()):
            path = Path(tmp) / f"{k}.o"
            path.write_bytes(obj)
            nm = subprocess.run(["nm", "-S", "--defined-only", str(path)], capture_output=True,
                                text=True).stdout
            ents, base = [], None
            for ln in nm.splitlines():
                parts = ln.split()
                if len(parts) != 4 or parts[2] not in "tTwW":
                    continue
                ents.append((int(parts[0], 16), int(parts[1], 16), parts[3]))
                if base is None and parts[2] == "T":
                    try:
                        addr = lib.codegen._engine.get_function_address(parts[3])
                    except Exception:
                        addr = 0
                    if addr:
                        base = addr - int(parts[0], 16)
            if base is not None:  # one .text section per object: symbols keep their offsets
                lines += [f"{base + v:x} {size:x} {name}" for v, size, name in ents]
    out = Path(f"/tmp/perf-{os.getpid()}.map")
    out.write_text("\n".join(sorted(set(lines))) + "\n")
    return out


def profile(body, table, cfg, n, reps, kept):
    y = _states(n)
    fly_batch(body, table, y[:2], cfg, workers=1, kernel="lanes")  # compile / load the cache
    print(f"perf map: {write_perf_map(kept)} ({len(kept)} objects)")
    cpu = []
    for _ in range(reps):
        c0 = time.process_time()
        res = fly_batch(body, table, y, cfg, workers=1, kernel="lanes")
        cpu.append(time.process_time() - c0)
    steps = int(res.steps.sum())
    med = _med(cpu)
    print(f"{reps} runs of the lane kernel, {n} trajectories, {steps} steps: CPU median {med * 1e3:.1f} ms "
          f"({steps / med / 1e6:.2f} M steps/s), load {_fmt(os.getloadavg(), 1)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100, help="trajectories on one core (default 100)")
    ap.add_argument("--runs", type=int, default=5, help="interleaved runs per case (median)")
    ap.add_argument("--parallel-n", type=int, default=1000, help="trajectories on all cores (0: skip)")
    ap.add_argument("--lanes-sweep", action="store_true", help="also 8 and 16 lanes on one core")
    ap.add_argument("--study", action="store_true", help="also the whole example study, both kernels")
    ap.add_argument("--study-config", default="examples/report-study.toml")
    ap.add_argument("--asm", action="store_true", help="count vector instructions in a fresh compile")
    ap.add_argument("--quick", action="store_true", help="3 runs, 400 parallel trajectories")
    ap.add_argument("--json", metavar="FILE", help="also write the figures to FILE")
    ap.add_argument("--profile", type=int, metavar="N", help="only the lane kernel, N runs, with a perf map")
    args = ap.parse_args()
    kept = _keep_objects() if args.profile else None
    if args.quick:
        args.runs, args.parallel_n = 3, 400
    print(f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, numba noalias option "
          f"{L.NOALIAS}, default lanes {L.DEFAULT_LANES}, load average at start {_fmt(os.getloadavg(), 2)}")
    fragment = example_fragment()
    table = build_table(fragment, [2.5, 4.0, 7.5], 5.0)
    body = Body.from_fragment(fragment)
    cfg = FlightConfig(stops=StopConditions(horizontal_speed_m_s=V_STOP),
                       integrator=IntegratorConfig(method="rk4", dt_s=DT))
    if args.profile:
        profile(body, table, cfg, args.n, args.profile, kept)
        return
    lanes_list = [k for k in (8, 16, 32, 64) if k <= L.MAX_LANES] if args.lanes_sweep else [L.DEFAULT_LANES]
    figures = {"one_core": one_core(body, table, cfg, args.n, args.runs, lanes_list)}
    if args.parallel_n:
        figures["two_cores"] = two_cores(body, table, cfg, args.parallel_n, max(3, args.runs - 2))
    if args.study:
        figures["study"] = study(max(3, args.runs - 2), args.study_config)
    if args.asm:
        figures["asm"] = asm_check()
    figures["projection_core_hours_1e7"] = projection(figures["one_core"], figures.get("study"))
    print(f"\nload average at the end {_fmt(os.getloadavg(), 2)}")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2, default=float))


if __name__ == "__main__":
    main()
