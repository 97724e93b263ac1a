"""The ensemble specification of the API: ``build_spec`` (the API's pieces -> a validated
``fragmodel.ensemble.EnsembleSpec``), ``check_flight`` (flights that are valid numbers but cannot
give a useful answer) and ``_science`` (the ``EnsembleSpec`` of a stored ensemble, with its
fragment and coefficient table read back from the catalogue).
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
from sqlalchemy.orm import Session

from services.catalog.aero import service as aero
from services.catalog.aero.models import AeroDatabase
from services.catalog.blobs.store import BlobStore
from services.catalog.ensembles.models import Ensemble
from services.catalog.errors import Invalid
from services.catalog.fragments import service as fragments
from services.catalog.fragments.models import Fragment

#: Keys accepted in the API's ``options`` (FlightConfig), ``sampling`` and ``sampling.initial``.
OPTION_KEYS = ("environment", "integrator", "rate_damping", "drift_stations_m", "history_every")
SAMPLING_KEYS = (
    "initial",
    "attitude",
    "angular_speed_deg_s",
    "speed_sigma_m_s",
    "direction_cone_deg",
    "scale",
)
INITIAL_KEYS = ("position_m", "velocity_m_s", "quaternion", "omega_body_rad_s")


def _check_keys(d, allowed: tuple, where: str) -> None:
    if not isinstance(d, dict):
        raise ValueError(f"{where} must be an object")
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise ValueError(f"unknown {where} key(s) {unknown}; allowed: {', '.join(allowed)}")


def _deep_merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def build_spec(
    *,
    science_fragment,
    table,
    n: int,
    seed: int,
    stop: dict,
    options: dict | None = None,
    sampling: dict | None = None,
    aero_model: dict | None = None,
    label: str = "ensemble",
):
    """A validated ``fragmodel.ensemble.EnsembleSpec`` from the API's pieces.

    ``stop`` are the StopConditions fields, ``options`` the rest of the FlightConfig (environment,
    integrator, rate_damping, drift_stations_m, history_every) merged over the defaults,
    ``sampling`` the initial-condition distributions (initial, attitude, angular_speed_deg_s,
    speed_sigma_m_s, direction_cone_deg, scale) merged over the spec's defaults, ``aero_model``
    an analytic model dict when there is no table. A ValueError names what is wrong.
    """
    from fragmodel.ensemble.spec import EnsembleSpec
    from fragmodel.flight.api import ConstantDrag, FlightConfig, NoAero, StopConditions

    if not isinstance(stop, dict):
        raise ValueError("stop must be an object of stop conditions")
    _check_keys(options or {}, OPTION_KEYS, "options")
    _check_keys(sampling or {}, SAMPLING_KEYS, "sampling")
    if isinstance((sampling or {}).get("initial"), dict):
        _check_keys(sampling["initial"], INITIAL_KEYS, "sampling.initial")
    _check_keys(stop, tuple(f.name for f in dataclasses.fields(StopConditions)), "stop")
    for key, value in stop.items():  # strict: "10" or true is not a speed
        if key == "ground":
            ok = isinstance(value, bool)
        else:
            ok = value is None or (isinstance(value, int | float) and not isinstance(value, bool))
        if not ok:
            want = "true or false" if key == "ground" else "a number (or null)"
            raise Invalid(f"stop.{key} must be {want}, got {value!r}", field=f"stop.{key}")
    try:
        stops = StopConditions(**stop)
    except TypeError as exc:
        raise ValueError(f"stop: {exc}") from None
    if table is None:
        am = aero_model or {"kind": "none"}
        aero_obj = (
            ConstantDrag(am.get("cd"), am.get("reference_area_m2"))
            if am.get("kind") == "constant_drag"
            else NoAero()
        )
    else:
        aero_obj = table
    default = EnsembleSpec(
        fragment=science_fragment, aero=aero_obj, config=FlightConfig(stops=stops), n=n, seed=seed
    ).to_dict()
    d = _deep_merge(default, sampling or {})
    d["config"] = _deep_merge(default["config"], options or {})
    d["config"]["stops"] = {**default["config"]["stops"], **stop}
    if table is None and aero_model is not None:
        d["aero"] = aero_model
    d.update({"n": n, "seed": seed, "label": label})
    spec = EnsembleSpec.from_dict(d, science_fragment, table)
    check_flight(spec)
    return spec


#: Largest fixed RK4 step accepted (s): 100 times the report's 1e-5 s. A 2.5 km/s fragment moves
#: 2.5 m in it; any larger step integrates nothing useful (every member of a dt_s = 1e9 request
#: "failed" and the ensemble still ended done).
MAX_RK4_DT_S = 1e-3


def check_flight(spec) -> None:
    """Refuse flights that are valid numbers but cannot give a useful answer (Invalid, naming the
    field): a stop speed at or above the initial speed (every member stops at distance 0), an RK4
    step above :data:`MAX_RK4_DT_S` or longer than the stop time."""
    stops = spec.config.stops
    v0 = np.asarray(spec.velocity_m_s, dtype=float)
    speed0 = float(np.linalg.norm(v0))
    if stops.speed_m_s is not None and stops.speed_m_s >= speed0:
        raise Invalid(
            f"stop.speed_m_s={stops.speed_m_s:g} m/s is not below the initial speed {speed0:g} m/s "
            "(sampling.initial.velocity_m_s): every member would stop at once",
            field="stop.speed_m_s",
        )
    if stops.horizontal_speed_m_s is not None and stops.horizontal_speed_m_s >= v0[0]:
        raise Invalid(
            f"stop.horizontal_speed_m_s={stops.horizontal_speed_m_s:g} m/s is not below the initial "
            f"horizontal (x) speed {v0[0]:g} m/s (sampling.initial.velocity_m_s): every member would "
            "stop at once",
            field="stop.horizontal_speed_m_s",
        )
    integ = spec.config.integrator
    if integ.method == "rk4":
        if integ.dt_s > MAX_RK4_DT_S:
            raise Invalid(
                f"options.integrator.dt_s={integ.dt_s:g} s is above the largest accepted RK4 step "
                f"{MAX_RK4_DT_S:g} s (the report uses 1e-5 s)",
                field="options.integrator.dt_s",
            )
        if stops.time_s is not None and integ.dt_s > stops.time_s:
            raise Invalid(
                f"options.integrator.dt_s={integ.dt_s:g} s is longer than the whole flight "
                f"(stop.time_s={stops.time_s:g} s)",
                field="options.integrator.dt_s",
            )


def _science(
    *, session: Session, blobs: BlobStore, ensemble: Ensemble, n: int | None = None, mesh: bool = True
):
    """The ``EnsembleSpec`` of a stored ensemble. ``mesh=False`` builds the fragment from its
    stored mass properties (the same floats the mesh gave) without reading and re-validating the
    mesh: what a batch needs to fly (re-validating cost ~0.3 s a job on the example fragment)."""
    from fragmodel.aero import table_for_fragment
    from fragmodel.ensemble.spec import EnsembleSpec

    fragment = session.get(Fragment, ensemble.fragment_id)
    science = fragments.science_fragment(fragment=fragment, blobs=blobs, mesh=mesh)
    table = None
    if ensemble.aero_database_id is not None:
        table = aero.load_table(blobs=blobs, row=session.get(AeroDatabase, ensemble.aero_database_id))
        # moments about this fragment's centre of mass, as `fragmodel fly` flies a table (a no-op
        # for computed tables and for imports stored since issue 9, which are moved at import)
        table = table_for_fragment(table, science, warn=False)
    d = dict(ensemble.spec)
    d["n"] = int(n or ensemble.n_requested)
    return EnsembleSpec.from_dict(d, science, table)
