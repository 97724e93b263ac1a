"""Flying trajectories: :func:`fly_batch` (many members of one body, model and configuration,
in chunks on one core, on threads or on the shared process pool) and :func:`fly` (one).

The inputs are checked and turned into kernel arrays by :mod:`fragmodel.flight.marshal`, the
chunks run there too; the pools and the progress bar are :mod:`fragmodel.flight.pool`'s. This
module chooses the kernel, the workers and the chunking and gathers the results into a
:class:`~fragmodel.flight.results.BatchResult`. It does no per-step work.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import warnings

import numpy as np

from fragmodel.aero.table import MachClampWarning
from fragmodel.flight import kernels as K
from fragmodel.flight import lanes as _lanes
from fragmodel.flight import pool as _pool
from fragmodel.flight.body import Body
from fragmodel.flight.config import FlightConfig
from fragmodel.flight.marshal import ChunkPlan, member_rows, member_slice, prepare, run_chunk
from fragmodel.flight.results import BatchResult, FlightResult
from fragmodel.flight.state import OMEGA, POSITION, QUATERNION, VELOCITY, InitialState, pack_states

__all__ = ["fly_batch", "fly", "KERNELS", "PARALLEL"]

_CHUNK_MEMBERS = 64  # members per kernel call (progress granularity, process work unit)
_LANE_CHUNK_MEMBERS = 256  # members per lane-kernel call: lanes refill within a call (docs/benchmarks.md)
KERNELS = ("lanes", "scalar")
PARALLEL = ("threads", "processes")
_MIN_MEMBERS_FOR_PROCESSES = 32  # below this a process pool costs more than it saves


def fly_batch(body: Body, aero, initial_states, config: FlightConfig, scale=None, workers: int | None = None,
              progress=None, kernel: str | None = None, lanes: int | None = None,
              parallel: str | None = None) -> BatchResult:
    """Integrate many trajectories (same body shape, aerodynamics and configuration).

    Parameters
    ----------
    body : Body
    aero : CoefficientTable, ConstantDrag or NoAero
    initial_states : (n, 13) float, rows ``[position_m (3), velocity_m_s (3), quaternion (4),
        omega_body_rad_s (3)]`` (quaternions normalised here)
    config : FlightConfig
    scale : (n,) float or None
        Per-member length factors s (report section 5.4): mass s^3, inertia s^5, reference area
        s^2, reference length s; coefficients unchanged.
    workers : int or None
        Cores: None = all local cores (in-process for fewer than 32 members), 1 = in this
        process. A member's result does not depend on the chunking, the kernel's lanes or the
        workers (each member is integrated on its own with the same arithmetic).
    progress : bool, None or a tqdm-like bar
        True/False: a tqdm bar on stderr or none (None: only when stderr is a terminal); an object
        with ``update(k)`` is advanced by the members flown and left open for its owner.
    kernel : None, "lanes" or "scalar"
        None: the batched-lane kernel (:mod:`fragmodel.flight.lanes`, several members advanced
        together, the same results bit for bit) when the configuration allows it, else the
        scalar kernel (the adaptive integrator: ``BatchResult.kernel_note`` says why). "lanes"
        insists (ValueError naming the reason when impossible); "scalar" is the
        one-member-at-a-time kernel of :mod:`fragmodel.flight.kernels`. With None the
        environment variable ``FRAGMODEL_FLIGHT_KERNEL`` (lanes / scalar), when set, chooses: a
        way to compare whole studies (``fragmodel study``) kernel against kernel.
    lanes : int or None
        Members per lane group of the lane kernel (None: ``lanes.DEFAULT_LANES``).
    parallel : None, "threads" or "processes"
        How ``workers > 1`` run: threads of this process (both kernels release the GIL; one
        table and one copy of the inputs, nothing pickled) or the shared process pool (started
        once per process and reused, :func:`shutdown_pool` ends it). None: threads (measured
        faster than the process pool for both kernels: the pool pickles the table and the
        results of every chunk; docs/benchmarks.md, issue 13).

    Returns
    -------
    BatchResult
    """
    y0 = pack_states(initial_states)
    n = y0.shape[0]
    inputs = prepare(body, aero, config, n, scale)
    if kernel is None:
        env_kernel = os.environ.get("FRAGMODEL_FLIGHT_KERNEL") or None
        if env_kernel not in (None,) + KERNELS:
            raise ValueError(f"FRAGMODEL_FLIGHT_KERNEL must be one of {list(KERNELS)} or unset, "
                             f"got {env_kernel!r}")
        kernel = "scalar" if env_kernel == "scalar" else None  # "lanes" there: lanes where possible
    if kernel not in (None, "auto") + KERNELS:
        raise ValueError(f"kernel must be one of {list(KERNELS)} or None, got {kernel!r}")
    if parallel not in (None,) + PARALLEL:
        raise ValueError(f"parallel must be one of {list(PARALLEL)} or None, got {parallel!r}")
    if lanes is None:
        lanes = _lanes.DEFAULT_LANES
    if not (isinstance(lanes, (int, np.integer)) and 1 <= lanes <= 4096):
        raise ValueError(f"lanes must be an integer in [1, 4096], got {lanes!r}")
    note = None
    if kernel != "scalar":
        note = _lanes.lane_support(config, inputs.aero)
        if note is not None and kernel == "lanes":
            raise ValueError(f"kernel='lanes' is not possible for this batch: {note}")
    used = "lanes" if (kernel != "scalar" and note is None) else "scalar"
    plan = ChunkPlan(inputs.aero, inputs.environment, inputs.integration)
    if used == "lanes":
        plan = plan._replace(kernel="lanes", lanes=int(lanes), coefp=_lanes.pad_table(inputs.aero.coef))
    daemon = multiprocessing.current_process().daemon
    if workers is None:
        # A daemonic process (e.g. a Celery prefork child) may not start children: stay in-process.
        workers = _pool.available_cores() if (n >= _MIN_MEMBERS_FOR_PROCESSES and not daemon) else 1
    if not (isinstance(workers, (int, np.integer)) and workers >= 1):
        raise ValueError(f"workers must be a positive integer or None, got {workers!r}")
    if parallel is None:
        parallel = "threads"
    if workers > 1 and daemon and parallel == "processes":
        raise ValueError("workers > 1 with processes is not possible inside a daemonic process (e.g. a "
                         "Celery worker child); use workers=1 or parallel='threads'")
    workers = int(min(workers, max(1, n)))
    if used == "lanes":
        # threads: one chunk per worker up to _LANE_CHUNK_MEMBERS, so that the lanes refill within
        # a chunk for longer and a batch has one masked tail per worker (measured in the example
        # study, docs/benchmarks.md issue 13); processes: two per worker, as before
        chunks_per_worker = 1 if parallel == "threads" else 2
        per_call = _LANE_CHUNK_MEMBERS if workers == 1 else max(
            min(int(lanes), _lanes.MAX_LANES),
            min(_LANE_CHUNK_MEMBERS, math.ceil(n / (chunks_per_worker * workers))))
    else:
        per_call = _CHUNK_MEMBERS if workers == 1 else max(
            1, min(_CHUNK_MEMBERS, math.ceil(n / (4 * workers))))
    nchunks = max(1, math.ceil(n / per_call))
    # a chunk's rows: a slice (views) on one worker, else interleaved (chunk j: members j,
    # j + nchunks, ...) so that members that take long (a fast spin case, a large size) spread over
    # all the chunks instead of filling the last ones and the workers finish together (measured in
    # the example study: docs/benchmarks.md, issue 13); no members: one empty chunk, so that the
    # result has its shapes
    parts: list[slice | np.ndarray]
    if workers == 1:
        parts = [slice(a, min(n, a + per_call)) for a in range(0, n, per_call)] or [slice(0, 0)]
    else:
        parts = [np.arange(j, n, nchunks) for j in range(nchunks)]
    chunks = [np.arange(n)[p] for p in parts]  # member indices of each chunk

    def chunk_args(j):
        return y0[parts[j]], member_rows(inputs.members, parts[j]), plan

    bar = _pool.progress_bar(n, progress)
    results: list[dict | None] = [None] * len(chunks)
    try:
        if workers == 1:
            for j, idx in enumerate(chunks):
                results[j] = run_chunk(*chunk_args(j))
                if bar is not None:
                    bar.update(idx.size)
        elif parallel == "threads":
            from concurrent.futures import as_completed

            threads = _pool.shared_threads(workers)
            futures = {threads.submit(run_chunk, *chunk_args(j)): j for j in range(len(chunks))}
            for fut in as_completed(futures):
                j = futures[fut]
                results[j] = fut.result()
                if bar is not None:
                    bar.update(chunks[j].size)
        else:
            from concurrent.futures import as_completed
            from concurrent.futures.process import BrokenProcessPool

            if _pool.pool_start_method(workers) == "fork":
                # Load (or compile) this kernel here before the pool forks, so that the workers
                # inherit it: otherwise each of them loads it from numba's cache on its first
                # chunk, inside the batch's time (measured in the example study: docs/benchmarks.md,
                # issue 13).
                run_chunk(y0[:0], member_slice(inputs.members, 0, 0), plan)
            for attempt in range(2):
                pool = _pool.shared_pool(workers)
                try:
                    futures = {pool.submit(run_chunk, *chunk_args(j)): j
                               for j in range(len(chunks)) if results[j] is None}
                    for fut in as_completed(futures):
                        j = futures[fut]
                        results[j] = fut.result()
                        if bar is not None:
                            bar.update(chunks[j].size)
                    break
                except BrokenProcessPool:
                    # a worker died (e.g. killed): replace the pool once and fly what is missing
                    if attempt == 1:
                        raise
    finally:
        if bar is not None and bar is not progress:
            bar.close()

    done = [r for r in results if r is not None]
    assert len(done) == len(chunks), "every chunk flown"
    order = np.concatenate(chunks)  # member index of each concatenated row

    def cat(key):
        rows = np.concatenate([r[key] for r in done])
        out = np.empty_like(rows)
        out[order] = rows
        return out

    y = cat("y")
    st = cat("st_out")
    clamps = cat("clamps")
    if np.any(clamps):
        warnings.warn(f"{int(np.count_nonzero(clamps))} of {n} trajectories evaluated the coefficient "
                      "table outside its Mach range (end values used)", MachClampWarning, stacklevel=2)
    histories = None
    if config.history_every > 0:
        histories = [None] * n
        for idx, r in zip(chunks, done, strict=True):
            for m, h in zip(idx, r["histories"], strict=True):
                histories[m] = h
    return BatchResult(
        stop_code=cat("status"), time_s=cat("t"), position_m=y[:, POSITION].copy(),
        velocity_m_s=y[:, VELOCITY].copy(), quaternion=y[:, QUATERNION].copy(),
        omega_body_rad_s=y[:, OMEGA].copy(), steps=cat("steps"), rejected_steps=cat("rejected"),
        mach_clamped_evaluations=clamps, stations_m=inputs.integration.stations.copy(),
        station_drift_m=st[:, :, K.ST_DRIFT], station_speed_m_s=st[:, :, K.ST_SPEED],
        station_angular_speed_rad_s=st[:, :, K.ST_OMEGA], station_time_s=st[:, :, K.ST_TIME],
        ranges_m=inputs.integration.ranges.copy(), range_crossings=cat("rs_out"), histories=histories,
        kernel=used, kernel_note=note,
        parallel="none" if workers == 1 else parallel,
    )


def fly(body: Body, aero, initial: InitialState, config: FlightConfig) -> FlightResult:
    """Integrate one trajectory in this process; see :func:`fly_batch`."""
    if not isinstance(initial, InitialState):
        raise ValueError(f"initial must be an InitialState, got {type(initial).__name__}")
    res = fly_batch(body, aero, initial.to_array()[None, :], config, workers=1, progress=False)
    return res.member(0)
