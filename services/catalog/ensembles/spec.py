"""The ensemble specification of the API: ``build_spec`` (an ensemble tree, the ``POST /ensembles``
body without the ids -> a validated ``fragmodel.ensemble.EnsembleSpec``, decoded by
``fragmodel.schema``), ``check_flight`` (the service's rules: flights that are valid numbers but
cannot give a useful answer), ``stored_tree`` (a stored spec as the v2 tree) and ``_science`` (the
``EnsembleSpec`` of a stored ensemble, with its fragment and coefficient table read back).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from sqlalchemy.orm import Session

from fragmodel import schema
from services.catalog.aero import service as aero
from services.catalog.aero.models import AeroDatabase
from services.catalog.blobs.store import BlobStore
from services.catalog.ensembles.models import Ensemble
from services.catalog.errors import Invalid
from services.catalog.fragments import service as fragments
from services.catalog.fragments.models import Fragment

if TYPE_CHECKING:  # annotations only; fragmodel.aero/ensemble load numba and scipy (~3 s at every
    # API and worker start: tests/services/test_runner_scale.py), so _science imports them itself
    from fragmodel.aero.table import CoefficientTable
    from fragmodel.ensemble.spec import EnsembleSpec
    from fragmodel.geometry import Fragment as ScienceFragment


def build_spec(*, science_fragment: ScienceFragment, table: CoefficientTable | None,
               tree: dict[str, Any]) -> EnsembleSpec:
    """A validated ``fragmodel.ensemble.EnsembleSpec`` from an ensemble tree (the body of
    ``POST /ensembles`` without ``fragment_id`` / ``aero_database_id``).

    The tree is decoded by ``fragmodel.schema`` (the one codec of the TOML ``[ensemble]``, the API
    body and the stored spec: defaults filled in, units in the names); ``table`` is the ensemble's
    coefficient table (its identity goes into ``aero``) or None for an analytic ``aero``. Raises
    :class:`~services.catalog.errors.Invalid` (HTTP 422) whose ``field`` is the path of the
    offending field in the body (``stop.speed_m_s``, ``initial.velocity_m_s[2]``).
    """
    try:
        canonical = schema.decode_ensemble(tree, where="")
        spec = schema.ensemble_spec(canonical, science_fragment, table)
    except schema.SchemaError as exc:
        raise Invalid(str(exc), field=exc.path or None) from None
    except (ValueError, TypeError) as exc:  # a rule of the science types the table does not state
        raise Invalid(str(exc), field="spec") from None
    check_flight(spec)
    return spec


def stored_tree(ensemble: Ensemble) -> dict[str, Any]:
    """The stored spec of ``ensemble`` as a v2 ensemble tree (``fragmodel.schema.upgrade``: a
    row not yet migrated still reads as v2), with ``n`` the members requested so far."""
    return {**schema.upgrade(dict(ensemble.spec)), "n": int(ensemble.n_requested)}


#: Largest fixed RK4 step accepted (s): 100 times the report's 1e-5 s. A 2.5 km/s fragment moves
#: 2.5 m in it; any larger step integrates nothing useful (every member of a dt_s = 1e9 request
#: "failed" and the ensemble still ended done).
MAX_RK4_DT_S = 1e-3
#: Largest nominal initial speed accepted (m/s): 40 times the report's 2.5 km/s. A speed of 1e300
#: m/s passed the API and failed every batch ("initial_states row 0 is not finite").
MAX_INITIAL_SPEED_M_S = 1e5
#: Largest speed_sigma_m_s as a fraction of the nominal speed. A member's speed is
#: ``speed0 + sigma * Phi^-1(u)`` with ``u`` an open uniform double, so ``|Phi^-1(u)| < 8.3``:
#: at most a ninth never draws a non-positive speed, which failed its whole batch in the worker.
MAX_SPEED_SIGMA_FRACTION = 1.0 / 9.0


def check_flight(spec: EnsembleSpec) -> None:
    """Refuse flights that are valid numbers but cannot give a useful answer (Invalid, naming the
    field): an initial speed above :data:`MAX_INITIAL_SPEED_M_S` or a speed spread that draws
    non-positive speeds (both failed every batch in the worker), rate damping with a table that
    has no rate derivatives (the same), a stop speed at or above the
    initial speed (every member stops at distance 0), an RK4 step above :data:`MAX_RK4_DT_S` or
    longer than the stop time."""
    stops = spec.config.stops
    assert stops is not None, "FlightConfig refuses a configuration without stops"
    v0 = np.asarray(spec.velocity_m_s, dtype=float)
    speed0 = math.hypot(*(float(x) for x in v0))  # no overflow to inf at 1e300
    if not speed0 <= MAX_INITIAL_SPEED_M_S:
        raise Invalid(
            f"initial.velocity_m_s has a speed of {speed0:g} m/s; at most {MAX_INITIAL_SPEED_M_S:g} m/s",
            field="initial.velocity_m_s",
        )
    sigma = float(spec.speed_sigma_m_s)
    if sigma > MAX_SPEED_SIGMA_FRACTION * speed0:
        raise Invalid(
            f"speed_sigma_m_s={sigma:g} m/s is above a ninth of the nominal speed "
            f"{speed0:g} m/s (at most {MAX_SPEED_SIGMA_FRACTION * speed0:g} m/s): members would draw "
            "non-positive initial speeds",
            field="speed_sigma_m_s",
        )
    if stops.speed_m_s is not None and stops.speed_m_s >= speed0:
        raise Invalid(
            f"stop.speed_m_s={stops.speed_m_s:g} m/s is not below the initial speed {speed0:g} m/s "
            "(initial.velocity_m_s): every member would stop at once",
            field="stop.speed_m_s",
        )
    if stops.horizontal_speed_m_s is not None and stops.horizontal_speed_m_s >= v0[0]:
        raise Invalid(
            f"stop.horizontal_speed_m_s={stops.horizontal_speed_m_s:g} m/s is not below the initial "
            f"horizontal (x) speed {v0[0]:g} m/s (initial.velocity_m_s): every member would "
            "stop at once",
            field="stop.horizontal_speed_m_s",
        )
    if spec.config.rate_damping and getattr(spec.aero, "damping", "none needed") is None:
        raise Invalid(
            "aero.rate_damping is true but the coefficient table (aero_database_id) has no rate "
            "(damping) derivatives: set rate_damping false, or use a table built with them (every "
            "batch failed in the worker)",
            field="aero.rate_damping",
        )
    integ = spec.config.integrator
    if integ.method == "rk4":
        if integ.dt_s > MAX_RK4_DT_S:
            raise Invalid(
                f"integrator.dt_s={integ.dt_s:g} s is above the largest accepted RK4 step "
                f"{MAX_RK4_DT_S:g} s (the report uses 1e-5 s)",
                field="integrator.dt_s",
            )
        if stops.time_s is not None and integ.dt_s > stops.time_s:
            raise Invalid(
                f"integrator.dt_s={integ.dt_s:g} s is longer than the whole flight "
                f"(stop.time_s={stops.time_s:g} s)",
                field="integrator.dt_s",
            )


def _science(
    *, session: Session, blobs: BlobStore, ensemble: Ensemble, n: int | None = None, mesh: bool = True
) -> EnsembleSpec:
    """The ``EnsembleSpec`` of a stored ensemble. ``mesh=False`` builds the fragment from its
    stored mass properties (the same floats the mesh gave) without reading and re-validating the
    mesh: what a batch needs to fly (re-validating cost ~0.3 s a job on the example fragment)."""

    from fragmodel.aero import table_for_fragment
    from fragmodel.ensemble.spec import EnsembleSpec

    fragment = session.get_one(Fragment, ensemble.fragment_id)
    science = fragments.science_fragment(fragment=fragment, blobs=blobs, mesh=mesh)
    table = None
    if ensemble.aero_database_id is not None:
        table = aero.load_table(blobs=blobs, row=session.get_one(AeroDatabase, ensemble.aero_database_id))
        # moments about this fragment's centre of mass, as `fragmodel fly` flies a table (a no-op
        # for computed tables and for imports stored since issue 9, which are moved at import)
        table = table_for_fragment(table, science, warn=False)
    d = dict(ensemble.spec)
    d["n"] = int(n or ensemble.n_requested)
    return EnsembleSpec.from_dict(d, science, table)
