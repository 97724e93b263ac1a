"""The study's figures (report section 5), drawn from its members and summary blocks.

Each function writes its PNGs into ``out`` through :mod:`fragmodel.plots.ensemble` and returns
``{figure name: path}`` (the names are summary.json's ``outputs.figures`` keys).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fragmodel.ensemble.analyses import one_dof_curve, size_one_dof
from fragmodel.ensemble.results import MemberResults
from fragmodel.ensemble.study.summary import RAD_S_TO_DEG_S
from fragmodel.ensemble.tumbling import TumblingOptions
from fragmodel.plots import ensemble as P

__all__ = ["orientation_figures", "spin_figures", "size_figures"]


def orientation_figures(cfg, out: Path, res: MemberResults, one, mass, s: dict) -> dict:
    """Figures 5-2 to 5-7 and the convergence figure of the orientation ensemble; {name: path}."""
    if res.histories is None:
        raise ValueError("the orientation figures need the members' histories (history_every > 0)")
    figs = {}
    k = min(cfg.trajectories_plotted, len(res))
    hist = res.histories[:k]
    figs["trajectories"] = P.plot_trajectories(
        out / "fig_5_2_trajectories.png",
        [h["position_m"] for h in hist],
        title=f"Figure 5-2: {k} trajectories",
    )
    curves = None
    if one is not None:
        xmax = float(np.nanmax(res["distance_m"])) * 1.15
        curves = {}
        for key, lab in (("mean_cd", "mean"), ("min_cd", "min"), ("max_cd", "max")):
            curves[f"{lab} drag (C_D = {one[key]:.3f})"] = one_dof_curve(one, key, mass.mass_kg, xmax)
    figs["velocity_distance"] = P.plot_velocity_distance(
        out / "fig_5_3_velocity_distance.png",
        [h["position_m"][:, 0] for h in hist],
        [h["velocity_m_s"][:, 0] for h in hist],
        curves,
        title="Figure 5-3: horizontal velocity vs distance",
    )
    figs["distance_histogram"] = P.plot_distance_histogram(
        out / "fig_5_4_distance_histogram.png",
        res["distance_m"],
        s["distance_m"],
        title=f"Figure 5-4: distance to the stop condition ({len(res)} members)",
    )
    if res.stations_m.size:
        figs["drift"] = P.plot_drift_boxplots(
            out / "fig_5_5_lateral_drift.png",
            res["station_drift_m"],
            res.stations_m,
            title="Figure 5-5: lateral drift",
        )
    figs["angular_speed_histogram"] = P.plot_angular_speed_histogram(
        out / "fig_5_6_final_angular_speed.png",
        res["final_angular_speed_rad_s"],
        title="Figure 5-6: final angular speed",
    )
    if cfg.tumbling:
        labels = list(res["tumbling"][:k])
        # the late half of each flight, as classified
        om = []
        for h in hist:
            t = h["time_s"]
            om.append(h["omega_body_rad_s"][t >= t[-1] - TumblingOptions().window_fraction * (t[-1] - t[0])])
        figs["omega_body"] = P.plot_omega_body(
            out / "fig_5_7_omega_body.png",
            om,
            mass.principal_axes,
            labels,
            title="Figure 5-7: body-axis angular velocity (late half)",
        )
    if "convergence" in s:
        conv = {
            r["n"]: {
                key: (r[key]["value"], r[key]["low"], r[key]["high"]) for key in ("p05", "median", "p95")
            }
            for r in s["convergence"]
        }
        figs["convergence"] = P.plot_convergence(
            out / "fig_convergence_distance.png",
            res["distance_m"],
            conv,
            "distance to stop (m)",
            title="Convergence: distance quantiles, 95 % bootstrap intervals",
        )
    return figs


def spin_figures(out: Path, cfg, results) -> dict:
    """Figures 5-9 and 5-10 of the spin cases; {name: path}."""
    ticks = [f"{w:.0e}".replace("+0", "").replace("+", "") if w else "0" for w in cfg.spin_speeds_deg_s]
    ref = np.array([w if w > 0 else np.nan for w in cfg.spin_speeds_deg_s])
    return {
        "spin_final_angular_speed": P.plot_sweep_boxplots(
            out / "fig_5_9_spin_final_angular_speed.png",
            [r["final_angular_speed_rad_s"] * RAD_S_TO_DEG_S for r in results],
            ticks,
            "initial angular speed (deg/s)",
            "final angular speed (deg/s)",
            title="Figure 5-9: final angular speed vs initial angular speed",
            logy=True,
            reference=ref,
        ),
        "spin_distance": P.plot_sweep_boxplots(
            out / "fig_5_10_spin_distance.png",
            [r["distance_m"] for r in results],
            ticks,
            "initial angular speed (deg/s)",
            "distance to stop (m)",
            title="Figure 5-10: distance vs initial angular speed",
        ),
    }


def size_figures(out: Path, cfg, results, aero, mass, env, v0) -> dict:
    """Figures 5-11 to 5-13 of the size cases (with the 1DOF speed curve); {name: path}."""
    d = cfg.size_stop_distance_m
    L = np.array(cfg.size_lengths_m)
    Lc = np.linspace(L.min() * 0.8, L.max() * 1.1, 60)
    curve = size_one_dof(
        aero, mass.mass_kg, mass.characteristic_length_m, Lc, d, v0, env, volume_m3=mass.volume_m3
    )
    ticks = [f"{x * 100:g}" for x in L]

    def reached(r, key):
        return np.where(r["stop_reason"] == "distance", r[key], np.nan)

    return {
        "size_speed": P.plot_size_speed(
            out / "fig_5_11_size_speed.png",
            L,
            [reached(r, "final_speed_m_s") for r in results],
            None if curve is None else (curve["lengths_m"], curve["speed_m_s"]),
            title=f"Figure 5-11: speed after {d:g} m vs size",
        ),
        "size_drift": P.plot_sweep_boxplots(
            out / "fig_5_12_size_drift.png",
            [reached(r, "final_drift_m") for r in results],
            ticks,
            "fragment size L (cm)",
            f"lateral drift at {d:g} m (m)",
            title=f"Figure 5-12: lateral drift after {d:g} m vs size",
        ),
        "size_angular_speed": P.plot_sweep_boxplots(
            out / "fig_5_13_size_angular_speed.png",
            [reached(r, "final_angular_speed_rad_s") * RAD_S_TO_DEG_S for r in results],
            ticks,
            "fragment size L (cm)",
            f"angular speed at {d:g} m (deg/s)",
            title=f"Figure 5-13: angular speed after {d:g} m vs size",
        ),
    }
