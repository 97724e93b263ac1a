"""Reading the ``forces`` function object's output and turning it into coefficients.

OpenFOAM v1912's ``forces`` object writes ``postProcessing/<name>/<startTime>/force.dat`` and
``moment.dat``: comment lines starting with ``#``, then one row per time step::

    <time> \t(total_x total_y total_z)\t(pressure_x pressure_y pressure_z)\t(viscous_x viscous_y viscous_z)

in newtons (force) and newton metres (moment about ``CofR``), in the mesh's axes. (The
``forceCoeffs`` object of this version gives only drag, lift and pitch about fixed axes, not
the six body-axis coefficients, so the forces are read and normalised here.) A restarted run
writes a new ``<startTime>`` directory; :func:`read_force_history` concatenates them in time
order (a later start-time directory supersedes an earlier one's rows after its start).

Normalisation (``docs/architecture.md``, the same as
:func:`fragmodel.aero.newtonian.compute_coefficients`): ``C_F = F / (q A_r)``,
``C_M = M / (q A_r L_r)``, ``q = 0.5 rho_inf U_inf^2``, body axes, moments about the centre of
mass (the mesh origin, CofR).
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

__all__ = ["parse_force_file", "read_force_history", "parse_force_coeffs", "coefficients_from_loads",
           "history_to_csv",
           "windowed_means"]

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?nan|[-+]?inf"
_ROW = re.compile(rf"^\s*({_NUM})\s+\(\s*({_NUM})\s+({_NUM})\s+({_NUM})\s*\)", re.I)


def parse_force_file(text: str | bytes) -> tuple[np.ndarray, np.ndarray]:
    """Times and totals of one ``force.dat`` or ``moment.dat``.

    Parameters
    ----------
    text : the file's content

    Returns
    -------
    time_s : (n,) float ; total : (n, 3) float (the first vector of each row: pressure +
    viscous). A last row cut short by a running solver is ignored.

    Raises
    ------
    ValueError when a non-comment row cannot be read (other than a truncated last row).
    """
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    times, totals = [], []
    for k, ln in enumerate(lines):
        m = _ROW.match(ln)
        if not m:
            if k == len(lines) - 1:
                break  # the solver is writing this row
            raise ValueError(f"force file row {k + 1} is not '<time> (x y z) ...': {ln[:80]!r}")
        vals = [float(x) for x in m.groups()]
        times.append(vals[0])
        totals.append(vals[1:])
    return np.array(times, dtype=float), np.array(totals, dtype=float).reshape(-1, 3)


def read_force_history(case_dir: Path, name: str = "forces") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Force and moment history of a case (all start-time directories, time-ordered).

    Returns
    -------
    time_s : (n,) ; force_n : (n, 3) ; moment_n_m : (n, 3). Empty arrays before the first step.
    """
    root = Path(case_dir) / "postProcessing" / name
    ts: list[np.ndarray] = []  # per time directory: times (n,), forces (n, 3), moments (n, 3)
    fs: list[np.ndarray] = []
    ms: list[np.ndarray] = []
    dirs = sorted((d for d in root.iterdir() if d.is_dir()), key=lambda d: float(d.name)) \
        if root.is_dir() else []
    for d in dirs:
        ff, mf = d / "force.dat", d / "moment.dat"
        if not (ff.is_file() and mf.is_file()):
            continue
        t1, f = parse_force_file(ff.read_bytes())
        t2, m = parse_force_file(mf.read_bytes())
        n = min(len(t1), len(t2))
        if n and not np.array_equal(t1[:n], t2[:n]):
            raise ValueError(f"{d}: force.dat and moment.dat rows do not have the same times")
        start = float(d.name)
        # a restart from `start` supersedes what an earlier run wrote after that time
        for k in range(len(ts)):
            keep = ts[k] <= start
            ts[k], fs[k], ms[k] = ts[k][keep], fs[k][keep], ms[k][keep]
        ts.append(t1[:n])
        fs.append(f[:n])
        ms.append(m[:n])
    if not ts:
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    return np.concatenate(ts), np.concatenate(fs), np.concatenate(ms)


def parse_force_coeffs(force_text: str | bytes, moment_text: str | bytes, dynamic_pressure_pa: float,
                       reference_area_m2: float, reference_length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Coefficient history from a ``force.dat`` / ``moment.dat`` pair.

    Parameters
    ----------
    force_text, moment_text : contents of the two files
    dynamic_pressure_pa : float, ``0.5 rho_inf U_inf^2``
    reference_area_m2, reference_length_m : A_r, L_r

    Returns
    -------
    time_s : (n,) ; coefficients : (n, 6) ``[Cx, Cy, Cz, Cl, Cm, Cn]`` (body axes = mesh axes,
    moments about CofR, which the case puts at the centre of mass)
    """
    t1, f = parse_force_file(force_text)
    t2, m = parse_force_file(moment_text)
    n = min(len(t1), len(t2))
    if n and not np.array_equal(t1[:n], t2[:n]):
        raise ValueError("force and moment files do not have the same times")
    return t1[:n], coefficients_from_loads(f[:n], m[:n], dynamic_pressure_pa, reference_area_m2,
                                           reference_length_m)


def coefficients_from_loads(force_n, moment_n_m, dynamic_pressure_pa: float, reference_area_m2: float,
                            reference_length_m: float) -> np.ndarray:
    """``[F / (q A_r), M / (q A_r L_r)]`` for (n, 3) forces and moments -> (n, 6)."""
    q, a, ell = float(dynamic_pressure_pa), float(reference_area_m2), float(reference_length_m)
    if not (q > 0 and a > 0 and ell > 0):
        raise ValueError(f"dynamic pressure, reference area and length must be positive, got {q}, {a}, {ell}")
    f = np.asarray(force_n, dtype=float).reshape(-1, 3)
    m = np.asarray(moment_n_m, dtype=float).reshape(-1, 3)
    return np.concatenate([f / (q * a), m / (q * a * ell)], axis=1)


def windowed_means(time_s: np.ndarray, coefficients: np.ndarray,
                   window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Time-weighted means over the last window ``[t - W, t]`` and the one before ``[t - 2W, t - W]``.

    Each row's value holds over the step that ends at its time (rhoCentralFoam writes the
    forces at the end of each step). Returns ``(m_previous, m_last)``, each (6,); NaN when the
    history is shorter than 2W.
    """
    t = np.asarray(time_s, dtype=float)
    c = np.asarray(coefficients, dtype=float)
    nan = np.full(c.shape[1] if c.ndim == 2 else 6, np.nan)
    if t.size < 3 or t[-1] - t[0] < 2 * window_s:
        return nan, nan.copy()
    dt = np.diff(t)
    tc, cc = t[1:], c[1:]

    def mean(lo, hi):
        w = np.clip(np.minimum(tc, hi) - np.maximum(tc - dt, lo), 0.0, None)
        return (w[:, None] * cc).sum(axis=0) / w.sum()

    end = t[-1]
    return mean(end - 2 * window_s, end - window_s), mean(end - window_s, end)


def history_to_csv(time_s: np.ndarray, coefficients: np.ndarray) -> bytes:
    """``time_s,Cx,Cy,Cz,Cl,Cm,Cn`` rows (one per solver step) as CSV bytes."""
    buf = io.StringIO()
    buf.write("time_s,Cx,Cy,Cz,Cl,Cm,Cn\n")
    for t, row in zip(np.asarray(time_s), np.asarray(coefficients), strict=True):
        buf.write(f"{t:.10g}," + ",".join(f"{x:.8g}" for x in row) + "\n")
    return buf.getvalue().encode()
