"""Make the v1 fixtures of ``tests/schema``: ensemble specs as ``EnsembleSpec.to_dict()`` wrote
them before issue 11 (version 1), and v1 API bodies (stop/sampling/options) with the spec the
service's ``build_spec`` made of them.

Run ONCE with the code before the v2 codec (commit 77c8175):
``.venv/bin/python tests/schema/data/make_v1_fixtures.py``. Kept to say how the files were made;
with today's code ``to_dict`` writes v2 trees and this must not be re-run.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))


def main() -> None:
    from fragmodel.aero.build import build_table
    from fragmodel.ensemble.distributions import Distribution
    from fragmodel.ensemble.spec import EnsembleSpec
    from fragmodel.flight import (
        ConstantDrag,
        EnvironmentConfig,
        FlightConfig,
        IntegratorConfig,
        NoAero,
        StepControl,
        StopConditions,
    )
    from fragmodel.geometry import example_fragment
    from services.catalog.ensembles.spec import build_spec

    fragment = example_fragment()
    table = build_table(fragment, [2.5, 7.5], 15.0)
    specs = {
        "table_quick": EnsembleSpec(
            fragment=fragment, aero=table, n=12, seed=7, angular_speed_deg_s=Distribution.fixed(0.0),
            config=FlightConfig(stops=StopConditions(horizontal_speed_m_s=1500.0, time_s=1.0),
                                integrator=IntegratorConfig(method="adaptive", rtol=1e-8, atol=1e-8),
                                drift_stations_m=(10.0, 20.0, 30.0))),
        "drag_everything": EnsembleSpec(
            fragment=fragment, aero=ConstantDrag(1.1, 2.5e-4), n=40, seed=123, label="everything",
            position_m=[1.0, -2.0, 3.5], velocity_m_s=[2000.0, 10.0, -5.0], attitude="fixed",
            quaternion=[0.9, 0.1, -0.2, 0.3], omega_body_rad_s=[1.0, 2.0, -3.0],
            angular_speed_deg_s=Distribution.from_dict({"kind": "uniform", "low": 10.0, "high": 2000.0}),
            speed_sigma_m_s=12.5, direction_cone_deg=2.0,
            scale=Distribution.from_dict({"kind": "lognormal", "median": 1.0, "sigma": 0.2}),
            config=FlightConfig(
                stops=StopConditions(speed_m_s=500.0, distance_m=150.0, ground=True, time_s=2.0),
                environment=EnvironmentConfig(atmosphere="standard", start_altitude_m=1200.0, gravity=True,
                                              wind_m_s=(3.0, -1.0, 0.5), gamma=1.39),
                integrator=IntegratorConfig(
                    method="adaptive", rtol={"position_m": 1e-9, "velocity_m_s": 1e-9, "quaternion": 1e-10,
                                             "omega_rad_s": 1e-8},
                    atol=1e-7, dt_max_s=5e-3, dt_first_s=1e-6, max_steps=1_000_000,
                    control=StepControl(safety=0.8, pi_beta=0.0, event_max_iterations=50)),
                rate_damping=True, drift_stations_m=(20.0, 40.0, 60.0), history_every=5)),
        "none_defaults": EnsembleSpec(fragment=fragment, aero=NoAero(), n=3, seed=0,
                                      config=FlightConfig(stops=StopConditions(time_s=0.01))),
        "drag_list_scale": EnsembleSpec(
            fragment=fragment, aero=ConstantDrag(0.0, 1e-3), n=7, seed=2**40, label="spin 1000 deg/s",
            angular_speed_deg_s=Distribution.from_dict({"kind": "list", "values": [0, 1000.0, 2500.5]}),
            scale=Distribution.from_dict({"kind": "loguniform", "low": 0.5, "high": 2.0}),
            config=FlightConfig(stops=StopConditions(horizontal_speed_m_s=1000.0),
                                environment=EnvironmentConfig(temperature_k=250.0, pressure_pa=9e4,
                                                              gas_constant_j_kg_k=287.0),
                                integrator=IntegratorConfig(dt_s=2e-5, max_steps=123456))),
    }
    for name, spec in specs.items():
        (HERE / f"spec_v1_{name}.json").write_text(json.dumps(spec.to_dict(), indent=1) + "\n")

    drag = {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 2.5e-4}
    bodies = {
        "sampling_options": dict(aero_model=drag, n=20, seed=7, stop={"horizontal_speed_m_s": 1000.0},
                                 sampling={"angular_speed_deg_s": {"kind": "uniform", "low": 0.0,
                                                                   "high": 2000.0}},
                                 options={"drift_stations_m": [20.0, 50.0], "history_every": 20}),
        "none_minimal": dict(aero_model={"kind": "none"}, n=3, seed=0, stop={"time_s": 0.01}),
        "everything": dict(
            aero_model={"kind": "constant_drag", "cd": 0.9, "reference_area_m2": 3e-4}, n=5, seed=42,
            label="all of it",
            stop={"speed_m_s": 600.0, "distance_m": 80.0, "ground": True, "time_s": 1.5},
            sampling={"initial": {"position_m": [0.0, 0.0, 100.0], "velocity_m_s": [2200.0, 5.0, 1.0],
                                  "quaternion": [1.0, 0.0, 0.0, 0.0], "omega_body_rad_s": [0.5, 0.0, 0.1]},
                      "attitude": "fixed", "angular_speed_deg_s": 500, "speed_sigma_m_s": 3.0,
                      "direction_cone_deg": 1.5, "scale": 1.05},
            options={"environment": {"atmosphere": "standard", "gravity": True, "start_altitude_m": 500.0},
                     "integrator": {"method": "adaptive", "rtol": 1e-8, "atol": {"position_m": 1e-6,
                                    "velocity_m_s": 1e-6, "quaternion": 1e-9, "omega_rad_s": 1e-6},
                                    "control": {"safety": 0.85}},
                     "rate_damping": False, "drift_stations_m": [10.0, 20.0], "history_every": 3}),
        "table": dict(table=True, n=12, seed=1, stop={"horizontal_speed_m_s": 1500.0},
                      options={"integrator": {"method": "adaptive", "rtol": 1e-8, "atol": 1e-8},
                               "rate_damping": False}),
    }
    out = {}
    for name, kw in bodies.items():
        kw = dict(kw)
        uses_table = kw.pop("table", False)
        spec = build_spec(science_fragment=fragment, table=table if uses_table else None, **kw)
        body = {k: v for k, v in kw.items() if k != "aero_model"}
        if "aero_model" in kw:
            body["aero"] = kw["aero_model"]
        out[name] = {"body": body, "table": uses_table, "spec": spec.to_dict()}
    (HERE / "api_v1_bodies.json").write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
