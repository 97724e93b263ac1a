"""Make ``toml_before.json``: what the TOML section parsers and ``parse_study`` gave before the
codec (the fly sections of each example and of a few documents using every input spelling).

Run ONCE with the code before the codec (commit 77c8175):
``.venv/bin/python tests/schema/data/make_toml_before.py``; must not be re-run afterwards.
``tests/schema/test_toml_same.py`` parses the same documents with today's code and compares.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[2]
sys.path.insert(0, str(REPO))

#: extra documents (fly sections only), every alternative spelling
DOCS = {
    "spellings_a": {
        "initial": {"velocity_m_s": [2400, 1.0, -2], "position_m": [0, 0, 10], "euler_deg": [10, -5, 40],
                    "angular_velocity_body_deg_s": [100.0, 0, -50]},
        "stop": {"speed_m_s": 800, "ground": True},
        "environment": {"atmosphere": "standard", "start_altitude_m": 300, "gravity": True,
                        "wind_m_s": [1, 2, 3], "gamma": 1.3},
        "integrator": {"method": "adaptive", "rtol": {"position_m": 1e-9, "velocity_m_s": 1e-8,
                                                      "quaternion": 1e-10, "omega_rad_s": 1e-7},
                       "atol": 1e-6, "dt_max_s": 0.002, "dt_first_s": 1e-7, "max_steps": 500000},
        "output": {"drift_station_every_m": 15, "drift_station_to_m": 61, "history_every": 4},
        "aero": {"method": "none"},
    },
    "spellings_b": {
        "initial": {"velocity_m_s": [2500.0, 0.0, 0.0], "quaternion": [0.5, 0.5, -0.5, 0.5],
                    "angular_velocity_body_rad_s": [1.0, 2.0, 3.0]},
        "stop": {"distance_m": 120.0, "time_s": 0.5, "horizontal_speed_m_s": 900},
        "environment": {"temperature_k": 260.0, "pressure_pa": 80000, "gas_constant_j_kg_k": 287.0},
        "integrator": {"dt_s": 2e-5},
        "output": {"drift_stations_m": [5, 10.5, 30]},
        "aero": {"method": "table", "table": "x.npz", "rate_damping": True},
    },
    "minimal": {"initial": {"velocity_m_s": [2500.0, 0.0, 0.0]}, "stop": {"time_s": 0.1},
                "aero": {"method": "none"}},
}


# Fields added after the snapshot, with the values that mean "as before" (issue 22's scaled RK4
# step and range spheres): left out at those values, so that the snapshot still compares.
ADDED_LATER = {"IntegratorConfig": {"step": "fixed", "lengths_per_step": 4.0, "rad_per_step": 0.2},
               "FlightConfig": {"range_stations_m": ()}}


def _plain(v):
    import numpy as np

    if dataclasses.is_dataclass(v):
        later = ADDED_LATER.get(type(v).__name__, {})
        fields = {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)
                  if not (f.name in later and getattr(v, f.name) == later[f.name])}
        return {"__type__": type(v).__name__, **fields}
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple | np.ndarray):
        return [_plain(x) for x in v]
    if isinstance(v, np.floating):
        return float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def sections(doc: dict) -> dict:
    from fragmodel.flight import toml as fc

    return _plain({
        "initial": fc.parse_initial_section(doc.get("initial")),
        "stop": fc.parse_stop_section(doc.get("stop")),
        "environment": fc.parse_environment_section(doc.get("environment")),
        "integrator": fc.parse_integrator_section(doc.get("integrator")),
        "output": fc.parse_output_section(doc.get("output")),
        "rate_damping": fc.parse_aero_rate_damping(doc.get("aero")),
    })


def study(path: Path) -> dict:
    from fragmodel.ensemble.study import load_study

    cfg = load_study(path)
    base = {k: v for k, v in cfg.base.items() if k != "fragment"}
    keep = ("orientation", "tumbling", "drift_stations_m", "spin_speeds_deg_s", "spin_n", "size_lengths_m",
            "size_stop_distance_m", "size_n", "bootstrap", "history_points", "history_every",
            "trajectories_plotted", "aero_description")
    return _plain({"base": base, **{k: getattr(cfg, k) for k in keep}})


def main() -> None:
    out = {"fly": {}, "study": {}}
    for name in ("fly-example", "fly-constant", "quick-study", "report-study"):
        doc = tomllib.loads((REPO / "examples" / f"{name}.toml").read_text())
        out["fly"][name] = sections(doc)
    for name, doc in DOCS.items():
        out["fly"][name] = sections(doc)
    for name in ("quick-study", "report-study"):
        out["study"][name] = study(REPO / "examples" / f"{name}.toml")
    (HERE / "toml_before.json").write_text(json.dumps({"docs": DOCS, **out}, indent=1) + "\n")


if __name__ == "__main__":
    main()
