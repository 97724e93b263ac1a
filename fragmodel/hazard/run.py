"""Flying a hazard study: a source's fragment field -> fragments of given shapes with their
coefficient tables, random attitudes and spins -> full 6DOF flights to the ground that record
their crossings of the grid's range spheres -> :class:`~fragmodel.hazard.result.HazardMembers`
-> the densities and distances of :mod:`fragmodel.hazard.analysis`.

Randomness: member ``i`` of a study with seed ``s`` draws its zone, mass and launch direction
from ``SeedSequence(s, spawn_key=(i,))`` (:meth:`Source.sample`) and its shape, attitude and spin
from ``SeedSequence(s, spawn_key=(i, 1))``: a member is the same whatever the study's size, so
the first n members of a study of 4n are a study of n, and a study grows by flying more members.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from fragmodel.hazard.result import HazardMembers, HazardResult

__all__ = ["ShapeModel", "run_hazard", "fly_members", "member_draws", "build_shapes", "flight_config",
           "assemble_result", "member_warnings", "shape_fragment", "shape_table", "shape_model",
           "study_flight_config"]

GROUND_SOUND_SPEED_M_S = 340.294  # US-1976 at sea level: the speed that "subsonic" is judged by
CHUNK_MIN, CHUNK_MAX = 64, 1024  # members per flight chunk (about 4 chunks per core, within these)


@dataclass
class ShapeModel:
    """One fragment shape of a study: its science fragment (mass properties at its own size),
    its aerodynamic model and a description for hazard.json."""

    name: str
    fragment: Any  # fragmodel.geometry.Fragment
    aero: Any  # CoefficientTable, ConstantDrag or NoAero
    info: dict


def build_shapes(config, *, base_dir=None, progress=None, resolve=None) -> list[ShapeModel]:
    """The shapes of ``config.shapes`` with their aerodynamic models (tables built with the
    Newtonian surrogate unless a table file is given).

    ``resolve(shape_config) -> (Fragment, CoefficientTable or None)``: how a ``catalogue`` shape
    (a stored fragment and table) becomes a science fragment and table; only the catalogue can,
    so without it such a shape is refused."""
    out: list[ShapeModel] = []
    for j, sh in enumerate(config.shapes):
        if sh.kind == "catalogue":
            if resolve is None:
                raise ValueError(f"shapes[{j}]: kind 'catalogue' (fragment {sh.fragment_id}) is a fragment "
                                 "stored in the catalogue: submit the study to it (fragcat hazard submit)")
            frag, table = resolve(sh)
        else:
            frag = shape_fragment(sh, base_dir=base_dir)
            table = shape_table(sh, frag, config.aero, base_dir=base_dir)
        out.append(shape_model(sh, frag, table, config.aero))
        if progress is not None:
            progress(j + 1, len(config.shapes))
    return out


def shape_fragment(sh, *, base_dir=None):
    """The science fragment (mass properties at its own size) of a bundled, synthetic or mesh
    shape (:class:`~fragmodel.hazard.config.ShapeConfig`)."""
    from pathlib import Path

    from fragmodel.geometry import Fragment, example_fragment
    from fragmodel.geometry.plausibility import check_loaded
    from fragmodel.geometry.shapes import synthetic_fragment

    kind = sh.kind
    density = float(sh.density_kg_m3)
    if kind == "example":
        frag = example_fragment()
        if frag.mesh is not None and abs(density - (frag.density_kg_m3 or density)) > 1e-9:
            frag = Fragment.from_mesh(frag.mesh, density, name="example")
        return frag
    if kind == "mesh":
        path = Path(sh.mesh)
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        frag = Fragment.from_mesh_file(path, sh.length_unit, density, name=path.stem)
        try:
            check_loaded(frag, length_unit=sh.length_unit, allow_implausible=sh.allow_implausible)
        except ValueError as exc:
            raise ValueError(f"shape {sh.name!r} ({path.name}): {exc}") from None
        return frag
    if kind in ("chunky", "plate", "rod"):
        mesh = synthetic_fragment(int(sh.seed), 0.03, kind=kind, density_kg_m3=density)
        return Fragment.from_mesh(mesh, density, name=sh.name)
    raise ValueError(f"shape {sh.name!r}: kind {kind!r} has no bundled fragment")


def shape_table(sh, frag, aero_cfg, *, base_dir=None):
    """The shape's coefficient table as the study flies it before it is moved to the fragment
    (its ``table`` file, or built by the Newtonian surrogate from ``[aero]``), or None when
    ``aero.kind`` is not ``table``."""
    from pathlib import Path

    from fragmodel.aero.build import build_table
    from fragmodel.aero.table import CoefficientTable

    if aero_cfg.kind != "table":
        return None
    table_file = getattr(sh, "table", None)
    if table_file:
        tp = Path(table_file)
        if base_dir is not None and not tp.is_absolute():
            tp = Path(base_dir) / tp
        return CoefficientTable.load(tp)
    return build_table(frag, list(aero_cfg.mach), float(aero_cfg.step_deg),
                       options={"rate_damping": bool(aero_cfg.rate_damping)})


def shape_model(sh, frag, table, aero_cfg) -> ShapeModel:
    """A :class:`ShapeModel` from its fragment and table (``None`` unless ``aero.kind`` is
    ``table``): the table moved to the fragment, or the analytic model of ``[aero]``."""
    from fragmodel.aero import table_for_fragment
    from fragmodel.aero.analytic import ConstantDrag, NoAero

    aero: Any
    if aero_cfg.kind == "none":
        aero = NoAero()
    elif aero_cfg.kind == "constant_drag":
        area = float(frag.mass.surface_area_m2 or 0.0) / 4.0  # Cauchy: mean presented area S/4
        aero = ConstantDrag(float(aero_cfg.cd), area)
    else:
        if table is None:
            raise ValueError(f"shape {sh.name!r}: aero.kind = 'table' needs a coefficient table")
        aero = table_for_fragment(table, frag, warn=False)
    density: float | None = float(sh.density_kg_m3)
    if sh.kind == "catalogue":  # the stored fragment's (None for one given by its mass properties)
        density = float(frag.density_kg_m3) if getattr(frag, "density_kg_m3", None) else None
    info = {"name": sh.name, "kind": sh.kind, "mass_kg": frag.mass.mass_kg,
            "characteristic_length_m": frag.mass.characteristic_length_m,
            "surface_area_m2": frag.mass.surface_area_m2, "density_kg_m3": density,
            "fraction": float(sh.fraction), "aero": _aero_info(aero)}
    if sh.kind == "catalogue":
        info.update(fragment_id=sh.fragment_id, aero_database_id=sh.aero_database_id)
    return ShapeModel(sh.name, frag, aero, info)


def _aero_info(aero) -> dict:
    from fragmodel.aero.table import CoefficientTable

    if isinstance(aero, CoefficientTable):
        flags = aero.flags or {}
        extrap = [float(m) for m in flags.get("subsonic_extrapolated_mach", [])]
        computed = [float(m) for m in aero.mach if float(m) not in extrap]
        return {"kind": "table", "method": aero.method, "mach": [float(m) for m in aero.mach],
                "computed_mach_min": min(computed) if computed else float(aero.mach[0]),
                "subsonic_extrapolated_mach": extrap, "rate_damping": aero.damping is not None}
    return {"kind": type(aero).__name__}


def member_draws(indices, seed: int, fractions, angular_speed_deg_s) -> dict:
    """Each member's shape index, attitude quaternion and body rates from its own stream
    ``SeedSequence(seed, spawn_key=(i, 1))``.

    ``fractions`` (k,) shares of the shapes (normalised here); ``angular_speed_deg_s`` a number
    or ``(lo, hi)`` (uniform), about a random axis. Returns ``shape (n,) int64``,
    ``quaternion (n, 4)``, ``omega_body_rad_s (n, 3)``, ``angular_speed_deg_s (n,)``.
    """
    from fragmodel.frames import random_quaternions

    idx = np.asarray(indices, dtype=np.int64)
    n = idx.size
    cum = np.cumsum(np.asarray(fractions, dtype=float))
    cum = cum / cum[-1]
    shape = np.empty(n, dtype=np.int64)
    quat = np.empty((n, 4))
    omega = np.zeros((n, 3))
    speed = np.empty(n)
    lo, hi = (float(angular_speed_deg_s), float(angular_speed_deg_s)) if np.ndim(angular_speed_deg_s) == 0 \
        else (float(angular_speed_deg_s[0]), float(angular_speed_deg_s[1]))
    for k, i in enumerate(idx):
        rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(i), 1)))
        u = rng.random(3)
        shape[k] = min(int(np.searchsorted(cum, u[0], side="right")), cum.size - 1)
        quat[k] = random_quaternions(rng, 1)[0]
        speed[k] = lo + (hi - lo) * u[1]
        axis = rng.standard_normal(3)
        omega[k] = np.deg2rad(speed[k]) * axis / np.linalg.norm(axis)
    return {"shape": shape, "quaternion": quat, "omega_body_rad_s": omega, "angular_speed_deg_s": speed}


def flight_config(config, grid, height_m: float, slowest_launch_m_s: float):
    """The :class:`~fragmodel.flight.FlightConfig` of a study's flights: full flights to the
    ground (or, without gravity and aerodynamics, until the slowest member, at
    ``slowest_launch_m_s``, is past the last ring), the range spheres at the grid's ring centres."""
    from fragmodel.flight import EnvironmentConfig, FlightConfig, IntegratorConfig, StopConditions

    f = config.flight
    time_s = float(f.time_s)
    if config.aero.kind == "none" and not f.gravity:
        # straight lines at constant speed: stop just past the last ring
        time_s = min(time_s, 1.01 * float(grid.edges_m[-1]) / max(float(slowest_launch_m_s), 1e-9))
    stops = StopConditions(ground=bool(f.ground), time_s=time_s)
    env = EnvironmentConfig(atmosphere=f.atmosphere, start_altitude_m=float(height_m),
                            gravity=bool(f.gravity))
    if f.step == "scaled":
        integ = IntegratorConfig(step="scaled", lengths_per_step=float(f.lengths_per_step),
                                 rad_per_step=float(f.rad_per_step), dt_max_s=float(f.dt_max_s))
    else:
        integ = IntegratorConfig(dt_s=float(f.dt_s))
    damping = bool(config.aero.rate_damping) and config.aero.kind == "table"
    return FlightConfig(stops=stops, environment=env, integrator=integ, rate_damping=damping,
                        range_stations_m=tuple(float(r) for r in grid.centres_m))


def study_flight_config(config, source, grid):
    """:func:`flight_config` of a study: the slowest launch is the source's slowest zone (not the
    slowest member drawn), so a member's flight does not depend on which others fly with it."""
    speeds = [float(z.speed_m_s) for z in getattr(source, "zones", ()) if z.count > 0]
    return flight_config(config, grid, source.height_m, min(speeds) if speeds else 1.0)


def fly_members(config, source, shapes: list[ShapeModel], grid, indices, *, workers=None,
                progress=None) -> tuple[HazardMembers, list[str]]:
    """Sample and fly members ``indices`` of a study. Returns the members (weights for this set
    of members) and the flights' warnings."""
    from fragmodel.flight import Body, fly_batch
    from fragmodel.flight import kernels as K
    from fragmodel.flight import pool as _pool
    from fragmodel.flight.state import STATE_SIZE, STOP_REASONS

    idx = np.asarray(indices, dtype=np.int64)
    n = idx.size
    seed = int(config.ensemble.seed)
    field = source.sample(idx, seed)
    draws = member_draws(idx, seed, [s.info["fraction"] for s in shapes], config.flight.angular_speed_deg_s)
    y0 = np.zeros((n, STATE_SIZE))
    y0[:, 3:6] = field.speed_m_s[:, None] * field.direction
    y0[:, 6:10] = draws["quaternion"]
    y0[:, 10:13] = draws["omega_body_rad_s"]
    cfg = study_flight_config(config, source, grid)
    nr = grid.centres_m.size
    stop = np.zeros(n, dtype=np.int64)
    t = np.zeros(n)
    pos = np.zeros((n, 3))
    vel = np.zeros((n, 3))
    omega_f = np.zeros((n, 3))
    steps = np.zeros(n, dtype=np.int64)
    clamps = np.zeros(n, dtype=np.int64)
    rc = np.full((n, nr, K.RS_SIZE), np.nan)
    scale = np.ones(n)
    subsonic = np.zeros(n, dtype=bool)
    notes: list[str] = []
    # Every shape's members in chunks, all chunks on one pool of threads, each chunk flown on
    # one core (the kernels release the GIL): the long flights of one shape overlap with the
    # others' instead of leaving a core idle at the end of each shape's batch. A member's result
    # does not depend on its chunk (fly_batch flies every member on its own).
    cores = _pool.available_cores() if workers is None else int(workers)
    tasks = []
    for j, sh in enumerate(shapes):
        sel = np.flatnonzero(draws["shape"] == j)
        if sel.size == 0:
            continue
        scale[sel] = np.cbrt(field.mass_kg[sel] / sh.fragment.mass.mass_kg)
        # on one core, one chunk per shape: the lanes of the kernel stay full longer (the long
        # flights of a few members idle fewer lanes at a chunk's end): 10 % less CPU per member
        # for a batch of 1000 of the example cylinder (10.7 s against 11.9 s)
        per = sel.size if cores <= 1 else int(min(CHUNK_MAX, max(CHUNK_MIN, -(-sel.size // (4 * cores)))))
        # interleaved chunks (members j, j + k, ...): slow members spread over the chunks
        k = max(1, math.ceil(sel.size / per))
        tasks += [(j, sel[c::k]) for c in range(k)]
    bodies = [Body(sh.fragment.mass.mass_kg, sh.fragment.mass.inertia_kg_m2) for sh in shapes]

    def fly_chunk(task):
        j, sel = task
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Mach clamps are counted per member below
            return fly_batch(bodies[j], shapes[j].aero, y0[sel], cfg, scale=scale[sel], workers=1,
                             progress=False)

    def store(task, res):
        j, sel = task
        stop[sel] = res.stop_code
        t[sel] = res.time_s
        pos[sel] = res.position_m
        vel[sel] = res.velocity_m_s
        omega_f[sel] = res.omega_body_rad_s
        steps[sel] = res.steps
        clamps[sel] = res.mach_clamped_evaluations
        rc[sel] = res.range_crossings
        mach_min = shapes[j].info["aero"].get("computed_mach_min")
        if mach_min is not None:
            speeds = np.concatenate([res.range_crossings[:, :, K.RS_SPEED],
                                     np.linalg.norm(res.velocity_m_s, axis=1)[:, None]], axis=1)
            subsonic[sel] = np.nanmin(speeds, axis=1) / GROUND_SOUND_SPEED_M_S < mach_min
        if hasattr(progress, "update"):
            progress.update(sel.size)

    if cores <= 1 or len(tasks) <= 1:
        for task in tasks:
            store(task, fly_chunk(task))
    else:
        from concurrent.futures import ThreadPoolExecutor, as_completed

        with ThreadPoolExecutor(max_workers=cores, thread_name_prefix="hazard") as pool:
            futures = {pool.submit(fly_chunk, task): task for task in tasks}
            for fut in as_completed(futures):
                store(futures[fut], fut.result())
    reasons = np.array(STOP_REASONS, dtype=object)[stop].astype(str)
    landed = reasons == "ground"
    mass = field.mass_kg
    speed_f = np.linalg.norm(vel, axis=1)
    horiz = np.hypot(vel[:, 0], vel[:, 1])

    def where_landed(v):
        return np.where(landed, v, np.nan)

    rng_imp = np.hypot(pos[:, 0], pos[:, 1])
    cross_speed = rc[:, :, K.RS_SPEED]
    r_k = grid.centres_m[None, :]
    members = HazardMembers(
        member=idx.copy(), shape=np.array([shapes[k].name for k in draws["shape"]], dtype=object).astype(str),
        zone=field.zone.astype(np.int64), weight=field.weight.astype(float), mass_kg=mass.astype(float),
        scale=scale, launch_speed_m_s=field.speed_m_s.astype(float),
        launch_azimuth_deg=_azimuth_deg(field.direction[:, 0], field.direction[:, 1]),
        launch_elevation_deg=np.degrees(np.arcsin(np.clip(field.direction[:, 2], -1.0, 1.0))),
        launch_angular_speed_deg_s=draws["angular_speed_deg_s"], stop_reason=reasons, time_s=t, steps=steps,
        landed=landed, impact_x_m=where_landed(pos[:, 0]), impact_y_m=where_landed(pos[:, 1]),
        impact_range_m=where_landed(rng_imp),
        impact_azimuth_deg=where_landed(_azimuth_deg(pos[:, 0], pos[:, 1])),
        impact_speed_m_s=where_landed(speed_f), impact_energy_j=where_landed(0.5 * mass * speed_f ** 2),
        impact_angle_deg=where_landed(np.degrees(np.arctan2(-vel[:, 2], horiz))),
        final_angular_speed_deg_s=np.degrees(np.linalg.norm(omega_f, axis=1)),
        mach_clamped=clamps > 0, subsonic=subsonic, range_m=np.asarray(grid.centres_m, dtype=float).copy(),
        cross_time_s=rc[:, :, K.RS_TIME], cross_speed_m_s=cross_speed,
        cross_energy_j=0.5 * mass[:, None] * cross_speed ** 2,
        cross_azimuth_deg=_azimuth_deg(rc[:, :, K.RS_X], rc[:, :, K.RS_Y]),
        cross_elevation_deg=np.degrees(np.arcsin(np.clip(rc[:, :, K.RS_Z] / r_k, -1.0, 1.0))),
        cross_path_angle_deg=np.degrees(np.arctan2(-rc[:, :, K.RS_VZ],
                                                   np.hypot(rc[:, :, K.RS_VX], rc[:, :, K.RS_VY]))),
    )
    notes.extend(str(w) for w in getattr(field, "warnings", ()))
    notes.extend(_flight_warnings(members, cfg))
    return members, notes


def member_warnings(config, source, grid, members: HazardMembers) -> list[str]:
    """The warnings of a set of members as :func:`fly_members` gives them for the same set in
    one call (zones that drew no member, Mach clamps, subsonic, stops): what a study assembled
    from batches of members reports."""
    out = list(source.missing_zone_warnings(members.zone)) if hasattr(source, "missing_zone_warnings") else []
    return out + _flight_warnings(members, study_flight_config(config, source, grid))


def _azimuth_deg(x, y):
    """Azimuth in degrees counter-clockwise from +x (east), in [0, 360)."""
    a = np.mod(np.degrees(np.arctan2(y, x)), 360.0)
    return np.where(a >= 360.0, 0.0, a)  # mod of a tiny negative angle rounds to 360


def _flight_warnings(m: HazardMembers, cfg) -> list[str]:
    out = []
    n = m.n
    k = int(np.count_nonzero(m.mach_clamped))
    if k:
        out.append(f"{k} of {n} members left their coefficient table's Mach range (end values used)")
    k = int(np.count_nonzero(m.subsonic))
    if k:
        out.append(f"{k} of {n} members flew below the tables' lowest computed Mach number, on "
                   "coefficients extrapolated by the empirical subsonic drag law (flagged in the tables)")
    for reason, what in (("time", f"still flying at the time limit of {cfg.stops.time_s:g} s"),
                         ("failed", "failed (non-finite state)"), ("max_steps", "hit the step limit")):
        k = int(np.count_nonzero(m.stop_reason == reason))
        if k and not (reason == "time" and not cfg.stops.ground):
            out.append(f"{k} of {n} members {what}")
    return out


def run_hazard(config, *, progress=None, workers=None, base_dir=None) -> HazardResult:
    """Run a hazard study: sample, fly, analyse.

    Parameters
    ----------
    config : :class:`fragmodel.hazard.config.HazardConfig`
    progress : None, bool or a tqdm-like bar (``update(k)`` per member flown)
    workers : cores for the flights (None: all)
    base_dir : directory that relative mesh and table paths are resolved against

    Returns
    -------
    HazardResult
    """
    from fragmodel.flight.pool import progress_bar

    t_all = time.perf_counter()
    source = config.source_object()
    grid = config.grid_object()
    crit = config.criteria_object()
    n = int(config.ensemble.n)
    timing: dict[str, float] = {}
    t0 = time.perf_counter()
    shapes = build_shapes(config, base_dir=base_dir or getattr(config, "base_dir", None))
    timing["shapes_and_tables"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    bar = progress_bar(n, progress)
    try:
        members, _notes = fly_members(config, source, shapes, grid, np.arange(n), workers=workers,
                                     progress=bar if bar is not None else False)
    finally:
        if bar is not None and bar is not progress:
            bar.close()
    timing["flights"] = time.perf_counter() - t0
    result = assemble_result(config, members, [s.info for s in shapes], source=source, grid=grid,
                             criteria=crit, timing=timing)
    result.timing_s["total"] = time.perf_counter() - t_all
    return result


def assemble_result(config, members: HazardMembers, shapes_info: list[dict], *, source=None, grid=None,
                    criteria=None, timing: dict | None = None) -> HazardResult:
    """The study of ``members`` (all of a study's, in member order, however and wherever they
    were flown): their weights for this set, the analysis of all of them and of the first
    quarter, the baselines and every warning. :func:`run_hazard` ends here, and so does a study
    whose members were flown in batches (the catalogue): the same members give the same result.
    """
    from fragmodel.hazard import analysis as A

    source = config.source_object() if source is None else source
    grid = config.grid_object() if grid is None else grid
    crit = config.criteria_object() if criteria is None else criteria
    timing = dict(timing or {})
    n = members.n
    seed = int(config.ensemble.seed)
    members.weight = source.weights(members.zone).astype(float)
    notes = member_warnings(config, source, grid, members)
    t0 = time.perf_counter()
    boot = int(config.output.bootstrap)
    p_target = float(config.criteria.p_hit)
    analysis = A.analyse(members, grid, crit, bootstrap=boot, seed=seed, p_hit_target=p_target)
    quarter = members.subset(slice(0, max(1, n // 4)))
    a4 = A.analyse(quarter, grid, crit, weights=source.weights(quarter.zone), bootstrap=boot, seed=seed,
                   p_hit_target=p_target)
    timing["analysis"] = time.perf_counter() - t0
    d4, d1 = a4.to_dict()["hfd_m"], analysis.to_dict()["hfd_m"]
    convergence = {"n": [quarter.n, n], "hfd_m": [d4.get("value"), d1.get("value")],
                   "ci95": [d4.get("ci95"), d1.get("ci95")]}
    desc = source.describe()
    tp12 = _tp12(source, desc, crit, config)
    policy = _policy(source)
    warns = [str(w) for w in getattr(config, "warnings", ())] + list(analysis.warnings) + notes
    if _disagree(d4, d1):
        warns.append(f"the hazardous fragment distance of the first {quarter.n} members "
                     f"({_fmt(d4.get('value'))} m) lies outside the 95 % interval of all {n} "
                     f"({_fmt_ci(d1.get('ci95'))} m): not converged, fly more members")
    return HazardResult(config=config, source=desc, grid=grid, criteria=crit, members=members,
                        analysis=analysis, convergence=convergence, tp12=tp12, policy=policy,
                        shapes=list(shapes_info), warnings=warns, timing_s=timing, seed=seed, n=n)


def _fmt(v) -> str:
    return "none" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{float(v):.0f}"


def _fmt_ci(ci) -> str:
    if not ci:
        return "none"
    return f"{_fmt(ci[0])}-{_fmt(ci[1])}"


def _disagree(d4: dict, d1: dict) -> bool:
    v, ci = d4.get("value"), d1.get("ci95")
    if v is None or not ci or ci[0] is None or ci[1] is None:
        return False
    v = float(v)
    return math.isfinite(v) and not (float(ci[0]) <= v <= float(ci[1]))


def _tp12(source, desc: dict, crit, config) -> dict:
    from fragmodel.hazard import baselines as B

    mott = desc.get("mott") or {}
    mean = mott.get("mean_mass_kg")
    if mean is None:
        return {"hfd_m": None,
                "note": "TP-12's closed form needs a Mott mass distribution; this source has none"}
    try:
        out = B.tp12_hfd(initial_speed_m_s=float(source.initial_speed_m_s), mean_mass_kg=float(mean),
                         fragments_per_steradian=float(source.fragments_per_steradian()), criteria=crit)
    except ValueError as exc:
        return {"hfd_m": None, "note": f"TP-12 closed form not solvable: {exc}"}
    return out


def _policy(source) -> dict:
    from fragmodel.hazard import baselines as B

    new = getattr(source, "net_explosive_weight_kg", None)
    if new is None:
        return {"hfd_m": None, "label": "policy", "note": "no explosive charge: no default distance"}
    return B.dod_default_hfd_m(float(new))
