"""When the study spreads a batch of trajectories over processes: :class:`ParallelPolicy`."""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = ["ParallelPolicy", "POLICY", "cores"]


@dataclass(frozen=True)
class ParallelPolicy:
    """When the study spreads a batch over processes (``--workers`` not given).

    Measured on this project's 2-core machine (docs/benchmarks.md): the whole example study's
    integration takes about half as long with both cores, and :func:`fragmodel.flight.fly_batch`
    keeps one process pool per process, started once (0.03-0.04 s when it can fork). So when
    the pool is already running or can fork, every batch larger than ``pilot_members`` uses all
    local cores. A spawned pool (the caller runs several threads, so forking is unsafe) costs
    3-4 s, longer than a small batch takes serially: then the study flies a pilot of the batch
    in this process, times it, and uses the pool for the rest only when the predicted serial time
    saved, ``t_rest * (1 - 1/cores)``, exceeds ``spawn_start_s``. Results do not depend on the
    choice (members are integrated independently; tests check this).

    Attributes
    ----------
    spawn_start_s : float, s, the spawned-pool start cost to beat (4 s, measured 3-4 s)
    pilot_members : int, batches this small stay in-process; also the pilot's size
    pool_start_s : float or None, s, override the start cost whatever the start method (tests)
    """

    spawn_start_s: float = 4.0
    pilot_members: int = 16
    pool_start_s: float | None = None


POLICY = ParallelPolicy()


def cores() -> int:
    """Cores this process may run on (its CPU affinity), the study's default number of workers."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1
