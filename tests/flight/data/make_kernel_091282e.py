"""Makes kernel_091282e.json: run from a worktree of commit 091282e (libm's atan2), e.g.

    git worktree add --detach /tmp/base091 091282e && cd /tmp/base091 && \
    NUMBA_CACHE_DIR=/tmp/nbc091 PYTHONPATH=. python /path/to/make_kernel_091282e.py out.json
"""

import json
import sys

import numpy as np

from fragmodel.aero.build import build_table
from fragmodel.flight import Body, FlightConfig, IntegratorConfig, StopConditions, fly_batch
from fragmodel.frames import random_quaternions
from fragmodel.geometry import example_fragment

frag = example_fragment()
table = build_table(frag, [2.5, 4.0, 7.5], 5.0)
body = Body(frag.mass.mass_kg, frag.mass.inertia_kg_m2)
n = 32
y = np.zeros((n, 13))
y[:, 3] = 2500.0
for i in range(n):
    rng = np.random.default_rng(np.random.SeedSequence(2024, spawn_key=(i,)))
    y[i, 6:10] = random_quaternions(rng)
    y[i, 10:13] = rng.normal(size=3) * 500.0  # some spin too
out = {"states": y.tolist()}
for t in (0.002, 0.01):
    cfg = FlightConfig(stops=StopConditions(time_s=t), integrator=IntegratorConfig(method="rk4", dt_s=1e-5))
    r = fly_batch(body, table, y, cfg, workers=1, kernel="scalar")
    out[str(t)] = {k: np.asarray(getattr(r, k)).tolist()
                   for k in ("position_m", "velocity_m_s", "quaternion", "omega_body_rad_s", "steps",
                             "time_s")}
json.dump(out, open(sys.argv[1], "w"))
