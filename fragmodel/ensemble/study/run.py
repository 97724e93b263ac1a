"""Running a parsed study: :func:`run_study` writes the figures, ``report.html``, ``summary.json``
and the members table (``members.parquet``, ``members.csv``)."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from fragmodel.ensemble.analyses import one_dof_block, size_one_dof, steady_tumbling
from fragmodel.ensemble.distributions import Distribution
from fragmodel.ensemble.results import MemberResults
from fragmodel.ensemble.run import RunInfo
from fragmodel.ensemble.spec import EnsembleSpec
from fragmodel.ensemble.study import policy
from fragmodel.ensemble.study.cases import _case_label, _decimate, _history_every, _run_cases
from fragmodel.ensemble.study.config import StudyConfig
from fragmodel.ensemble.study.summary import (
    _aero_summary,
    _orientation_summary,
    _reasons,
    _size_row,
    _spin_row,
)
from fragmodel.ensemble.tumbling import TumblingOptions
from fragmodel.jsonsafe import to_jsonable
from fragmodel.report.page import write_study_report

__all__ = ["run_study", "SUMMARY_KEYS"]

#: Top-level keys of summary.json.
SUMMARY_KEYS = ("fragment", "orientation_study", "spin_study", "size_study", "runtime")


def run_study(
    cfg: StudyConfig, out_dir, workers: int | None = None, progress: bool | None = None, log=None
) -> dict:
    """Run a parsed study and write its outputs into ``out_dir``.

    Writes the PNG figures, ``report.html``, ``summary.json``, ``members.parquet`` and
    ``members.csv``. Returns the summary dict (as written).

    Parameters
    ----------
    cfg : StudyConfig
    out_dir : directory (created)
    workers : processes for the integrations (None = all local cores)
    progress : tqdm bars on stderr (None = when stderr is a terminal)
    log : callable(str) or None, one line per stage (the CLI passes a stderr printer)
    """
    say = log or (lambda s: None)
    t_start = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        summary, figures, out = _compute_study(cfg, out_dir, workers, progress, say)
    seen = []
    for w in caught:
        msg = f"{w.category.__name__}: {w.message}"
        if msg not in seen:
            seen.append(msg)
    summary["warnings"] = list(summary["warnings"]) + seen
    summary["runtime"]["wall_s"] = time.perf_counter() - t_start  # everything but writing the page
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    write_study_report(out / "report.html", summary, figures)
    for w in summary["warnings"]:
        say(f"warning: {w}")
    return summary


def _compute_study(cfg: StudyConfig, out_dir, workers, progress, say):
    """Everything of :func:`run_study` but writing summary.json and the page."""
    from fragmodel.flight import FlightConfig, StopConditions
    from fragmodel.report import figures as F

    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frag = cfg.fragment
    mass = frag.mass
    base = dict(cfg.base)
    env, integ, stops = base.pop("environment"), base.pop("integrator"), base.pop("stops")
    damping = base.pop("rate_damping")
    v0 = float(np.linalg.norm(base["velocity_m_s"]))

    say("building the aerodynamic model ...")
    t0 = time.perf_counter()
    bar = None
    if progress or (progress is None and sys.stderr.isatty()):
        from tqdm import tqdm

        bar = tqdm(desc="coefficient table", unit="direction", file=sys.stderr)

    def table_progress(done, total):
        bar.total = total
        bar.n = done
        bar.refresh()

    try:
        aero = cfg.aero_builder(progress=table_progress if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    table_s = time.perf_counter() - t0
    info = RunInfo()
    decisions: list = []
    tum_opt = TumblingOptions()
    figures: dict[str, Path] = {}
    parts: list[MemberResults] = []
    summary: dict = {"schema": "fragmodel.study/1", "source": cfg.source, "seed": base["seed"]}
    summary["fragment"] = {
        "name": frag.name,
        "mass_kg": mass.mass_kg,
        "characteristic_length_m": mass.characteristic_length_m,
        "principal_moments_kg_m2": mass.principal_moments_kg_m2.tolist(),
        "principal_axes": mass.principal_axes.tolist(),
        "inertia_kg_m2": mass.inertia_kg_m2.tolist(),
    }
    summary["aero"] = _aero_summary(aero)
    hstop = stops.horizontal_speed_m_s if stops.horizontal_speed_m_s is not None else stops.speed_m_s
    one = one_dof_block(aero, mass.mass_kg, v0, hstop, env) if hstop is not None and hstop < v0 else None

    cases: dict = {}

    def spec_for(config, label, **changes):
        kw = dict(base)
        kw.update(changes)
        spec = EnsembleSpec(aero=aero, config=config, label=label, **kw)
        cases[label] = spec.to_dict()
        return spec

    # ------------------------------------------------------------ orientation ensemble
    orient = None
    orient_spec = None
    if cfg.orientation:
        b = 0.0
        if one is not None:
            b = 0.5 * one["mean_cd"] * one["density_kg_m3"] * one["reference_area_m2"]
        every = cfg.history_every or _history_every(integ, stops, mass.mass_kg, b, v0, cfg.history_points)
        conf = FlightConfig(
            stops=stops,
            environment=env,
            integrator=integ,
            rate_damping=damping,
            drift_stations_m=cfg.drift_stations_m,
            history_every=every,
        )
        orient_spec = spec_for(conf, "orientation")
        orient = _run_cases([orient_spec], None, None, workers, progress, info, say, decisions, tum_opt)[0]
        if orient.histories is None:  # flown with history_every >= 1 above
            raise RuntimeError("the orientation ensemble came back without histories")
        orient.histories = [_decimate(h, cfg.history_points) for h in orient.histories]
        parts.append(orient.with_case("orientation", "orientation"))
        summary["orientation_study"] = _orientation_summary(cfg, orient, one, tum_opt)
        figures.update(F.orientation_figures(cfg, out, orient, one, mass, summary["orientation_study"]))
    else:
        summary["orientation_study"] = None

    # ------------------------------------------------------------ spin sweep
    spin_rows = []
    if cfg.spin_speeds_deg_s:
        conf = FlightConfig(
            stops=stops,
            environment=env,
            integrator=integ,
            rate_damping=damping,
            drift_stations_m=(),
            history_every=0,
        )
        specs = [
            spec_for(conf, _case_label("spin", w), n=cfg.spin_n, angular_speed_deg_s=Distribution.fixed(w))
            for w in cfg.spin_speeds_deg_s
        ]
        results = _run_cases(specs, orient_spec, orient, workers, progress, info, say, decisions)
        for w, res in zip(cfg.spin_speeds_deg_s, results, strict=True):
            parts.append(res.with_case(_case_label("spin", w), "spin"))
            spin_rows.append(_spin_row(cfg, w, res))
        figures.update(F.spin_figures(out, cfg, results))
    summary["spin_study"] = spin_rows
    summary["steady_tumbling"] = steady_tumbling(spin_rows) if spin_rows else None

    # ------------------------------------------------------------ size sweep
    size_rows = []
    if cfg.size_lengths_m:
        d = cfg.size_stop_distance_m
        size_stops = StopConditions(
            distance_m=d, ground=stops.ground, time_s=stops.time_s if stops.time_s is not None else 10.0
        )
        conf = FlightConfig(
            stops=size_stops,
            environment=env,
            integrator=integ,
            rate_damping=damping,
            drift_stations_m=(),
            history_every=0,
        )
        L0 = mass.characteristic_length_m
        if L0 is None:  # parse_study refuses a size study of a fragment without it
            raise ValueError(f"{cfg.source}: [analyses.size] needs the fragment's characteristic length")
        specs = [
            spec_for(conf, _case_label("size", L), n=cfg.size_n, scale=Distribution.fixed(L / L0))
            for L in cfg.size_lengths_m
        ]
        results = _run_cases(specs, None, None, workers, progress, info, say, decisions)
        sd = size_one_dof(aero, mass.mass_kg, L0, cfg.size_lengths_m, d, v0, env, volume_m3=mass.volume_m3)
        for k, (L, res) in enumerate(zip(cfg.size_lengths_m, results, strict=True)):
            parts.append(res.with_case(_case_label("size", L), "size"))
            size_rows.append(_size_row(cfg, L, L0, mass.mass_kg, res, sd, k))
        figures.update(F.size_figures(out, cfg, results, aero, mass, env, v0))
    summary["size_study"] = size_rows

    # ------------------------------------------------------------ outputs
    members = MemberResults.concat(parts)
    members.to_parquet(out / "members.parquet")
    members.to_csv(out / "members.csv")
    bad = {r: c for r, c in _reasons(members).items() if r in ("max_steps", "failed", "time", "running")}
    wall = time.perf_counter() - t_start
    summary["runtime"] = {
        "wall_s": wall,
        "integration_wall_s": info.wall_s,
        "table_build_s": table_s,
        "trajectories": info.trajectories,
        "steps": info.steps,
        "workers": workers if workers is not None else "auto",
        "cores": policy.cores(),
        "batches": decisions,
        "cpu_count": os.cpu_count(),
        "python": platform.python_version(),
        "machine": platform.machine(),
    }
    summary["warnings"] = [f"{c} members stopped with reason {r!r}" for r, c in bad.items()]
    # every case's canonical spec: EnsembleSpec.from_dict(cases[label], fragment, table) and
    # run_members(spec, [i]) re-fly member i of that case bit for bit (members table: case column)
    summary["cases"] = cases
    summary["outputs"] = {
        "figures": {k: p.name for k, p in figures.items()},
        "members": ["members.parquet", "members.csv"],
        "report": "report.html",
    }
    summary["inputs"] = to_jsonable(cfg.raw)
    return to_jsonable(summary), figures, out
