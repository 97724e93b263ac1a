"""The hazard study's scaled RK4 step against the report's fixed step (issue 22), statistically.

Full flights of tumbling fragments are chaotic in their attitude: two fixed steps (1e-5 and
2e-5 s) already send single members to impact ranges a factor of 2 apart, so member-by-member
agreement is no test of a step rule. What a hazard study uses are distributions (impact ranges
and energies, energies at the range spheres) and the distances made from them; those are what
is compared here, the same members (the first ``--n`` of ``examples/hazard-cylinder.toml``,
same shapes, masses, directions, attitudes) flown with:

- the fixed step ``dt = 1e-5 s`` (the report's; the reference) and ``dt = 2e-5 s``;
- the scaled step with several ``lengths_per_step`` / ``rad_per_step``.

For each: integration steps per member, wall time, two-sample Kolmogorov-Smirnov p-values
against the reference (impact range, impact energy, the energy at three range spheres), the
hazardous fragment distance with its 95 % bootstrap interval and the furthest hazardous
fragment. A step rule passes when its distributions are indistinguishable from the reference's
(KS p > 0.01) and its distance lies inside the reference's interval.

    .venv/bin/python bench/bench_hazard_step.py --n 400 --json bench/results/hazard_step.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.stats import ks_2samp

from fragmodel.hazard import analysis as A
from fragmodel.hazard.config import load_hazard
from fragmodel.hazard.run import build_shapes, fly_members

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", default=str(ROOT / "examples" / "hazard-cylinder.toml"))
    ap.add_argument("--n", type=int, default=400, help="members (default 400)")
    ap.add_argument("--rules", default="fixed:2e-5,scaled:4:0.2,scaled:4:0.4,scaled:8:0.4,scaled:8:0.8",
                    help="comma-separated: fixed:DT or scaled:LENGTHS:RAD")
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    cfg = load_hazard(args.config).with_overrides(n=args.n)
    source = cfg.source_object()
    grid = cfg.grid_object()
    crit = cfg.criteria_object()
    shapes = build_shapes(cfg)
    idx = np.arange(args.n)

    def fly(rule: str):
        kind, *vals = rule.split(":")
        if kind == "fixed":
            flight = dataclasses.replace(cfg.flight, step="fixed", dt_s=float(vals[0]))
        else:
            flight = dataclasses.replace(cfg.flight, step="scaled", lengths_per_step=float(vals[0]),
                                         rad_per_step=float(vals[1]))
        c = dataclasses.replace(cfg, flight=flight)
        t0 = time.perf_counter()
        members, _ = fly_members(c, source, shapes, grid, idx, progress=False)
        wall = time.perf_counter() - t0
        an = A.analyse(members, grid, crit, bootstrap=200, seed=1)
        return members, an, wall

    ref_rule = "fixed:1e-5"
    ref, ref_an, ref_wall = fly(ref_rule)
    spheres = [int(np.searchsorted(grid.centres_m, r)) for r in (20.0, 60.0, 150.0)]
    rows = [_row(ref_rule, ref, ref_an, ref_wall, ref, spheres, grid)]
    for rule in args.rules.split(","):
        m, an, wall = fly(rule)
        rows.append(_row(rule, m, an, wall, ref, spheres, grid))
        _print(rows[-1])
    _print(rows[0])
    if args.json:
        Path(args.json).write_text(json.dumps({"n": args.n, "config": args.config, "rows": rows}, indent=1))


def _row(rule, m, an, wall, ref, spheres, grid) -> dict:
    d = an.to_dict()

    def ks(a, b):
        a = a[np.isfinite(a)]
        b = b[np.isfinite(b)]
        return float(ks_2samp(a, b).pvalue) if a.size > 5 and b.size > 5 else None

    out = {"rule": rule, "wall_s": wall, "steps_per_member": float(np.mean(m.steps)),
           "ks_impact_range": ks(m.impact_range_m, ref.impact_range_m),
           "ks_impact_energy": ks(m.impact_energy_j, ref.impact_energy_j),
           "median_impact_range_m": float(np.nanmedian(m.impact_range_m)),
           "hfd_m": d["hfd_m"]["value"], "hfd_ci95": d["hfd_m"]["ci95"],
           "furthest_hazardous_m": d["furthest_hazardous_m"]["value"]}
    for k in spheres:
        out[f"ks_energy_at_{grid.centres_m[k]:.0f}m"] = ks(m.cross_energy_j[:, k], ref.cross_energy_j[:, k])
    return out


def _print(r: dict) -> None:
    ks = " ".join(f"{k[3:]}={v:.3f}" for k, v in r.items() if k.startswith("ks_") and v is not None)
    print(f"{r['rule']:>16s}: {r['steps_per_member']:9.0f} steps/member {r['wall_s']:7.1f} s  HFD "
          f"{r['hfd_m']:.1f} m {np.round(r['hfd_ci95'], 1).tolist()}  "
          f"furthest {r['furthest_hazardous_m']:.0f} m  "
          f"median impact {r['median_impact_range_m']:.0f} m  KS p: {ks}", flush=True)


if __name__ == "__main__":
    main()
