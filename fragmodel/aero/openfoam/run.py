"""Running one orientation: write the case, start rhoCentralFoam, watch the forces, stop it.

The solver runs as a child process. Every ``poll_s`` seconds the force history is read
(``postProcessing/forces``) and judged by the settling criterion of
:class:`~fragmodel.aero.openfoam.case.SolverSettings`; the child is stopped as soon as the
coefficients have settled or a budget (steps, wall time, flow-through times) is spent. After
the first-order start-up the loop rewrites ``system/fvSchemes`` with the second-order
reconstruction; OpenFOAM re-reads it (``runTimeModifiable``) and says so in the log.

Failures raise :class:`CFDFailure` with the log's tail: the solver stopping with an error
(divergence as a floating-point exception, "negative temperature" from the thermophysical
model), non-finite or exploding forces, or the budget spent before the forces settled.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fragmodel.aero.openfoam.case import SolverSettings, fv_schemes, write_case
from fragmodel.aero.openfoam.forces import (
    coefficients_from_loads,
    history_to_csv,
    read_force_history,
    windowed_means,
)
from fragmodel.aero.openfoam.programs import openfoam_env, run_program, tail

__all__ = ["OrientationResult", "CFDFailure", "run_orientation", "run_orientation_with_retry"]

#: Coefficients larger than this are a diverging run (a blunt body's force coefficient is O(1)).
EXPLODED = 1.0e3


class CFDFailure(RuntimeError):
    """A run that gave no usable coefficients: ``message`` says why, ``log_tail`` shows the solver's end.

    Attributes
    ----------
    reason : "diverged", "negative_temperature", "solver_error", "unsettled"
    log : bytes, the whole solver log (for the catalogue's blob store)
    history_csv : bytes, the coefficient history up to the failure
    """

    def __init__(self, message: str, log_tail: str = "", *, reason: str = "solver_error", log: bytes = b"",
                 history_csv: bytes = b"", steps: int = 0, wall_s: float = 0.0):
        super().__init__(message)
        self.message = message
        self.log_tail = log_tail
        self.reason = reason
        self.log = log
        self.history_csv = history_csv
        self.steps = steps
        self.wall_s = wall_s

    def __str__(self) -> str:
        return f"{self.message}\n--- solver log tail ---\n{self.log_tail}" if self.log_tail else self.message


@dataclass
class OrientationResult:
    """Coefficients of one orientation and Mach number, and how they were obtained.

    Attributes
    ----------
    coefficients : (6,) float, ``[Cx, Cy, Cz, Cl, Cm, Cn]`` body axes on ``q A_r`` and
        ``q A_r L_r``, moments about the centre of mass: the normalisation of
        :func:`fragmodel.aero.newtonian.compute_coefficients`. The mean over the last settling
        window (or, when unsettled and not raised, the last window anyway).
    settled : bool
    steps : int, solver time steps taken
    wall_s : float, wall time of the solver (s)
    cells : int
    flow_time_s : float, simulated time; ``flow_throughs`` the same over L_r/U
    relative_change : float, the settling measure at the end (see SolverSettings)
    history_csv : bytes, ``time_s,Cx,...,Cn`` per step
    log : bytes, the solver's log (setFields and rhoCentralFoam)
    settings : dict, the SolverSettings used
    alpha_deg, beta_deg, mach : the inputs
    """

    coefficients: np.ndarray
    settled: bool
    steps: int
    wall_s: float
    cells: int
    flow_time_s: float
    flow_throughs: float
    relative_change: float
    history_csv: bytes
    log: bytes
    settings: dict
    alpha_deg: float
    beta_deg: float
    mach: float
    extra: dict = field(default_factory=dict)


def _classify(log_text: str) -> tuple[str, str]:
    """Why a solver stopped, from its log (the banner's "trapFpe: Floating point exception
    trapping enabled" is not a failure; the handler's stack trace is)."""
    low = log_text.lower()
    if "negative initial temperature" in low or "negative temperature" in low:
        return "negative_temperature", "the solver stopped on a negative temperature"
    if "sigfpe::sighandler" in low or re.search(r"(deltat|time) = -?nan", low):
        return "diverged", "the solver diverged (floating-point exception)"
    if "foam fatal" in low:
        return "solver_error", "the solver stopped with a FOAM FATAL ERROR"
    return "solver_error", "the solver stopped with an error"


def _settle_state(t: np.ndarray, c: np.ndarray, settings: SolverSettings, t_flow: float, t_switch: float):
    """(settled, relative_change, last_window_mean) of a coefficient history."""
    w = settings.settle_window_flow_times * t_flow
    m1, m2 = windowed_means(t, c, w)
    if not np.all(np.isfinite(m2)):
        return False, math.inf, m2
    scale = max(float(np.linalg.norm(m2[:3])), 1e-12)
    change = float(np.max(np.abs(m2 - m1))) / scale
    enough = t[-1] >= settings.min_flow_times * t_flow and t[-1] - 2 * w >= t_switch
    return bool(enough and change <= settings.settle_rel_tol), change, m2


def _stop(proc: subprocess.Popen, write: bool = False) -> None:
    if write and proc.poll() is None:
        proc.send_signal(signal.SIGUSR1)  # stopAtWriteNowSignal: write the fields, then stop
        try:
            proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            pass
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_orientation(mesh_archive: bytes, alpha_deg: float, beta_deg: float, mach: float,
                    reference_area_m2: float, reference_length_m: float, settings: SolverSettings,
                    workdir: Path, *, raise_unsettled: bool = True) -> OrientationResult:
    """Solve one orientation and return its six coefficients.

    Parameters
    ----------
    mesh_archive : bytes, from :func:`fragmodel.aero.openfoam.mesh.mesh_fragment`
    alpha_deg, beta_deg : float, degrees (eq. 3.1: the free stream flows along ``-d``)
    mach : float
    reference_area_m2, reference_length_m : A_r (m^2), L_r (m)
    settings : SolverSettings
    workdir : Path, a fresh scratch directory (the case is written in ``workdir/case`` and
        left there; the caller removes it)
    raise_unsettled : bool, raise :class:`CFDFailure` (reason "unsettled") when the budget is
        spent before the forces settle (default); False returns the result with ``settled=False``

    Returns
    -------
    OrientationResult

    Raises
    ------
    CFDFailure on divergence, a negative temperature, another solver error, or (by default) a
    budget spent unsettled. ValueError for bad inputs (from :func:`write_case`).
    """
    case = write_case(mesh_archive, alpha_deg, beta_deg, mach, reference_area_m2, reference_length_m,
                      settings, workdir)
    record = json.loads((case / "fragmodel_case.json").read_text())
    fs = record["free_stream"]
    t_flow = float(record["flow_through_time_s"])
    t_switch = settings.startup_flow_times * t_flow if settings.reconstruction != "upwind" else 0.0
    cells = int(record["mesh"].get("cells", 0))
    log_path = case / "log.solver"
    with open(log_path, "wb") as log:
        if settings.wake_at_rest:
            log.write(run_program(["setFields"], case, timeout_s=600).encode())
        log.flush()
    t0 = time.monotonic()
    switched = settings.startup_flow_times <= 0
    settled, change, mean = False, math.inf, np.full(6, np.nan)
    t, c = np.zeros(0), np.zeros((0, 6))
    budget = None
    raise_failure: tuple[str, str] | tuple[str] | None = None
    with open(log_path, "ab") as log:
        proc = subprocess.Popen([shutil.which("rhoCentralFoam") or "rhoCentralFoam"], cwd=case,
                                env={**openfoam_env(), "PWD": str(case.resolve())}, stdout=log,
                                stderr=subprocess.STDOUT)
        try:
            while True:
                finished = proc.poll() is not None
                time.sleep(0 if finished else settings.poll_s)
                t, f, m = read_force_history(case)
                c = coefficients_from_loads(f, m, fs["dynamic_pressure_pa"], reference_area_m2,
                                            reference_length_m)
                if c.size and (not np.all(np.isfinite(c[-5:])) or np.max(np.abs(c[-5:])) > EXPLODED):
                    _stop(proc)
                    raise_failure = ("diverged", f"the forces diverged (|C| > {EXPLODED:g} or not finite) "
                                                 f"after {len(t)} steps")
                    break
                if not switched and t.size and t[-1] >= t_switch:
                    (case / "system" / "fvSchemes").write_text(fv_schemes(settings, first_order=False))
                    switched = True
                if t.size:
                    settled, change, mean = _settle_state(t, c, settings, t_flow, t_switch)
                if settled:
                    _stop(proc, settings.write_fields)
                    raise_failure = None
                    break
                wall = time.monotonic() - t0
                if len(t) >= settings.max_steps:
                    budget = f"{settings.max_steps} steps"
                elif wall >= settings.max_wall_s:
                    budget = f"{settings.max_wall_s:g} s wall time"
                elif finished and proc.returncode == 0:
                    budget = f"{settings.max_flow_times:g} flow-through times"
                if budget:
                    _stop(proc, settings.write_fields)
                    raise_failure = ("unsettled",
                                     f"budget of {budget} spent before the forces settled (relative change "
                                     f"{change:.3g} > {settings.settle_rel_tol:g})")
                    break
                if finished:
                    _stop(proc)
                    raise_failure = ("solver",)
                    break
        finally:
            _stop(proc)
    wall = time.monotonic() - t0
    log_bytes = log_path.read_bytes()
    hist = history_to_csv(t, c)
    if raise_failure is not None and raise_failure[0] == "solver":
        reason, msg = _classify(log_bytes.decode("utf-8", "replace"))
        raise CFDFailure(f"{msg} (exit code {proc.returncode}) after {len(t)} steps", tail(log_bytes),
                         reason=reason, log=log_bytes, history_csv=hist, steps=len(t), wall_s=wall)
    if raise_failure is not None and len(raise_failure) == 2 and (
            raise_failure[0] != "unsettled" or raise_unsettled):
        raise CFDFailure(raise_failure[1], tail(log_bytes), reason=raise_failure[0], log=log_bytes,
                         history_csv=hist, steps=len(t), wall_s=wall)
    if not np.all(np.isfinite(mean)):  # unsettled and too short for a window: the last value
        mean = c[-1] if c.size else np.full(6, np.nan)
    return OrientationResult(
        coefficients=np.asarray(mean, dtype=float), settled=bool(settled), steps=int(len(t)), wall_s=wall,
        cells=cells, flow_time_s=float(t[-1]) if t.size else 0.0,
        flow_throughs=float(t[-1] / t_flow) if t.size else 0.0, relative_change=float(change),
        history_csv=hist, log=log_bytes, settings=settings.to_dict(), alpha_deg=float(alpha_deg),
        beta_deg=float(beta_deg), mach=float(mach),
        extra={"free_stream": fs, "flow_through_time_s": t_flow, "second_order_from_s": t_switch})


def run_orientation_with_retry(mesh_archive: bytes, alpha_deg: float, beta_deg: float, mach: float,
                               reference_area_m2: float, reference_length_m: float, settings: SolverSettings,
                               workdir: Path) -> tuple[OrientationResult, list[CFDFailure]]:
    """:func:`run_orientation`, and once more with ``settings.safer()`` after a :class:`CFDFailure`.

    Returns ``(result, failures)``: the failures met on the way (0 or 1) for the record.
    Raises the second CFDFailure (its ``__context__`` is the first) when the retry fails too.
    """
    workdir = Path(workdir)
    try:
        return run_orientation(mesh_archive, alpha_deg, beta_deg, mach, reference_area_m2, reference_length_m,
                               settings, workdir / "attempt1"), []
    except CFDFailure as first:
        result = run_orientation(mesh_archive, alpha_deg, beta_deg, mach, reference_area_m2,
                                 reference_length_m, settings.safer(), workdir / "attempt2")
        return result, [first]
