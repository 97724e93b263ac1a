"""The worker pools of :func:`fragmodel.flight.fly_batch` and its progress bar.

One process pool and one thread pool per process, started on first use and reused by every
parallel batch with the same number of workers (:func:`shutdown_pool` ends them; they are shut
down at exit); :func:`pool_start_method` tells what the next parallel batch would pay to get its
pool. The batch logic itself is in :mod:`fragmodel.flight.batch`.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from multiprocessing import get_context

__all__ = ["available_cores", "shared_pool", "shared_threads", "pool_start_method", "shutdown_pool",
           "progress_bar"]


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _pool_context():
    """'fork' when this process runs a single thread (fast: the compiled kernels are inherited,
    and no ``if __name__ == "__main__"`` guard is needed in user scripts); 'spawn' otherwise,
    since forking a multi-threaded process can deadlock (the workers then load the kernels from
    numba's on-disk cache instead of compiling)."""
    if threading.active_count() == 1 and "fork" in multiprocessing.get_all_start_methods():
        return get_context("fork")
    return get_context("spawn")


_POOL_LOCK = threading.Lock()
_POOL: dict = {}  # {"pool": ProcessPoolExecutor, "workers": int, "pid": int, "method": str}


def shared_pool(workers: int) -> ProcessPoolExecutor:
    """One process pool per process, reused by every :func:`fly_batch` call with the same
    number of workers (a study or a service process flies many batches; starting a pool costs
    0.03 s with fork and 3-4 s with spawn, see docs/benchmarks.md). A pool inherited through a
    fork (another pid) or broken by a dead worker is replaced; it is shut down at exit."""
    with _POOL_LOCK:
        cur = _POOL.get("pool")
        if cur is not None and _POOL["workers"] == workers and _POOL["pid"] == os.getpid() \
                and not getattr(cur, "_broken", False):
            return cur
        if cur is not None and _POOL["pid"] == os.getpid():
            cur.shutdown(wait=False, cancel_futures=True)
        ctx = _pool_context()
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
        _POOL.update(pool=pool, workers=workers, pid=os.getpid(), method=ctx.get_start_method())
        return pool


def pool_start_method(workers: int) -> str:
    """How a parallel :func:`fly_batch` with ``workers`` processes would get its pool now:
    ``"running"`` (the shared pool exists: no start cost), ``"fork"`` (~0.03 s) or ``"spawn"``
    (fresh interpreters importing numpy/numba: 3-4 s). :func:`fly_batch` uses the process pool
    only with ``parallel="processes"``; its default runs parallel batches on threads."""
    with _POOL_LOCK:
        cur = _POOL.get("pool")
        if cur is not None and _POOL["workers"] == workers and _POOL["pid"] == os.getpid() \
                and not getattr(cur, "_broken", False):
            return "running"
    return _pool_context().get_start_method()


_THREADS: dict = {}  # {"pool": ThreadPoolExecutor, "workers": int, "pid": int}


def shared_threads(workers: int) -> ThreadPoolExecutor:
    """One thread pool per process for parallel lane batches (the kernels release the GIL, so
    the threads share the table and the inputs; no start cost worth measuring)."""
    with _POOL_LOCK:
        cur = _THREADS.get("pool")
        if cur is not None and _THREADS["workers"] == workers and _THREADS["pid"] == os.getpid():
            return cur
        if cur is not None and _THREADS["pid"] == os.getpid():
            cur.shutdown(wait=False)
        pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="fly-batch")
        _THREADS.update(pool=pool, workers=workers, pid=os.getpid())
        return pool


def shutdown_pool() -> None:
    """Shut down the shared process pool and thread pool of :func:`fly_batch` (if any); the
    next parallel call starts a new one."""
    with _POOL_LOCK:
        cur = _POOL.pop("pool", None)
        if cur is not None and _POOL.get("pid") == os.getpid():
            cur.shutdown(wait=True, cancel_futures=True)
        _POOL.clear()
        cur = _THREADS.pop("pool", None)
        if cur is not None and _THREADS.get("pid") == os.getpid():
            cur.shutdown(wait=True)
        _THREADS.clear()


atexit.register(shutdown_pool)


def progress_bar(total: int, progress):
    """A tqdm bar over ``total`` trajectories on stderr, or None: ``progress`` True/False shows one
    or not (None: only when stderr is a terminal); an object with ``update(k)`` (a bar owned by
    the caller) is returned as it is."""
    if hasattr(progress, "update"):  # a bar owned by the caller (e.g. one bar over several calls)
        return progress
    show = progress if progress is not None else sys.stderr.isatty()
    if not show:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="traj", desc="trajectories", file=sys.stderr)
