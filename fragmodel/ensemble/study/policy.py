"""When the study spreads a batch of trajectories over cores: :class:`ParallelPolicy`."""

from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = ["ParallelPolicy", "POLICY", "cores"]


@dataclass(frozen=True)
class ParallelPolicy:
    """When the study spreads a batch over cores (``--workers`` not given).

    :func:`fragmodel.flight.fly_batch` runs a parallel batch on threads of this process (both
    kernels release the GIL), so there is no pool to start: every batch larger than
    ``one_core_up_to`` uses all local cores, a smaller one stays on one. Until 2026-12-21 the
    batches went to a process pool, and this policy timed a pilot of a batch to decide whether
    a spawned pool (3-4 s to start) was worth it; threads measured faster than the pool in the
    example study (docs/benchmarks.md, issue 13). Results do not depend on the choice (members
    are integrated independently; tests check this).

    Attributes
    ----------
    one_core_up_to : int, batches of at most this many members stay on one core
    """

    one_core_up_to: int = 16


POLICY = ParallelPolicy()


def cores() -> int:
    """Cores this process may run on (its CPU affinity), the study's default number of workers."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        return os.cpu_count() or 1
