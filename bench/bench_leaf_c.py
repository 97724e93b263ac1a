"""One lane-kernel leaf in numba and in C, side by side (issue 13: would a C kernel be faster?).

The issue allows writing the lane kernel in C if numba cannot be made to vectorise it. This measures
the question on the kernel's largest leaf, ``fragmodel.flight.lanes._lane_table_back`` (corner
blend, Newton and Euler for 32 lanes; ~27 % of the lane kernel's time): ``bench/c/table_back.c`` is
the same operations in the same order. Each compiler found on PATH builds it (-O3 -march=native
-ffp-contract=off -fopenmp-simd: no fused multiply-add, so the results must equal numba's bit for
bit, which is checked), and its vector instructions are counted in the binary. Every build and the
numba leaf then run in turns (``--rounds``), each timing 7 repetitions of ``--reps`` calls on the
same inputs hot in L1; the figure is nanoseconds per lane, the minimum (the steadier figure on a
shared machine) and the median.

    .venv/bin/python bench/bench_leaf_c.py
    .venv/bin/python bench/bench_leaf_c.py --rounds 5 --json bench/results/leaf_c.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numba as nb
import numpy as np

from fragmodel.flight import lanes as L

KS = L.KS
SOURCE = Path(__file__).with_name("c") / "table_back.c"
FLAGS = ["-O3", "-march=native", "-ffp-contract=off", "-fopenmp-simd"]
# gcc turns the state-copy rows into memcpy calls (loop distribution) unless told not to, and keeps
# the selects as branches (no vector loop: "control flow in loop") while it must preserve FP traps;
# clang, like numba's LLVM, assumes no traps by default. Neither flag changes a result.
EXTRA = {"gcc": ["-fno-tree-loop-distribute-patterns", "-fno-trapping-math"]}


def inputs():
    """The C program's inputs (bench/c/table_back.c main), the same values."""
    return (0.1 + np.arange(13 * KS) * 1e-3, np.zeros(13 * KS), 0.3 + np.arange(L.NS * KS) * 1e-4,
            0.2 + np.arange(L.NPAR * KS) * 1e-4, 0.01 * np.arange(48 * KS))


@nb.njit(cache=False)
def _loop(reps, Y, OUT, S, P, CC):
    for _ in range(reps):
        L._lane_table_back(Y, OUT, S, P, CC, KS, False)


def numba_leaf(reps):
    Y, OUT, S, P, CC = inputs()
    _loop(10, Y, OUT, S, P, CC)
    ns = []
    for _ in range(7):
        t0 = time.perf_counter()
        _loop(reps, Y, OUT, S, P, CC)
        ns.append((time.perf_counter() - t0) / reps / KS * 1e9)
    return sorted(ns), OUT


def build(tmp):
    builds = {}
    for cc in ("gcc", "clang", "clang-14", "clang-15", "clang-16"):
        exe = shutil.which(cc)
        if not exe or any(Path(b["exe"]).resolve() == Path(exe).resolve() for b in builds.values()):
            continue
        out = Path(tmp) / cc
        p = subprocess.run([exe, *FLAGS, *EXTRA.get(cc, []), str(SOURCE), "-o", str(out)],
                           capture_output=True, text=True)
        if p.returncode:
            print(f"{cc}: build failed: {p.stderr.strip()[:300]}")
            continue
        dis = subprocess.run(["objdump", "-d", "--no-show-raw-insn", str(out)], capture_output=True,
                             text=True).stdout
        body = dis.split("<back>:", 1)[1].split("\n\n", 1)[0] if "<back>:" in dis else ""
        builds[cc] = {"exe": exe, "bin": str(out), "ymm": body.count("%ymm"), "zmm": body.count("%zmm")}
    return builds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reps", type=int, default=1_000_000, help="calls per timed repetition")
    ap.add_argument("--rounds", type=int, default=3, help="turns of every case (median of the medians)")
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args()
    print(f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; {KS} lanes per call")
    with tempfile.TemporaryDirectory() as tmp:
        builds = build(tmp)
        rows = {"numba": {"min": [], "median": []}, **{k: {"min": [], "median": []} for k in builds}}
        equal = {}
        for _ in range(args.rounds):
            ns, ref = numba_leaf(args.reps)
            rows["numba"]["min"].append(ns[0])
            rows["numba"]["median"].append(ns[3])
            for cc, b in builds.items():
                outf = Path(tmp) / f"{cc}.out"
                p = subprocess.run([b["bin"], str(args.reps), str(outf)], capture_output=True, text=True,
                                   check=True)
                lo, med = (float(v) for v in p.stdout.split())
                rows[cc]["min"].append(lo)
                rows[cc]["median"].append(med)
                equal[cc] = bool(np.array_equal(np.fromfile(outf, dtype=np.float64), ref))
    print("| leaf | vector registers in the function | ns per lane, min | ns per lane, median "
          "| vs numba (min) | vs numba (median) |")
    print("|---|---|---|---|---|---|")
    base = float(np.median(rows["numba"]["median"]))
    base_min = float(np.min(rows["numba"]["min"]))
    figures = {}
    for name, r in rows.items():
        lo, med = float(np.min(r["min"])), float(np.median(r["median"]))
        regs = "numba's LLVM (see bench_lanes.py --asm)" if name == "numba" else (
            f"{builds[name]['ymm']} ymm, {builds[name]['zmm']} zmm; bits equal to numba's: {equal[name]}")
        print(f"| {name} | {regs} | {lo:.2f} | {med:.2f} | {base_min / lo:.2f}x | {base / med:.2f}x |")
        figures[name] = {"min_ns": lo, "median_ns": med, **({k: builds[name][k] for k in ("ymm", "zmm")}
                                                             if name in builds else {}),
                         **({"bits_equal": equal[name]} if name in equal else {})}
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + "\n")


if __name__ == "__main__":
    main()
