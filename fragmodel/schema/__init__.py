"""One description of a flight configuration and of an ensemble: the ensemble tree, version 2.

The same tree is a study file's ``[ensemble]`` table (with the fly format's top-level sections),
the JSON body of ``POST /ensembles`` and the stored ``spec`` of an ensemble; the input hash is
taken of its :func:`canonical_json`. Names carry their units::

    {"version": 2, "n": 100, "seed": 0, "label": "ensemble",
     "attitude": "uniform" | "fixed", "angular_speed_deg_s": null | number | {"kind": ...},
     "speed_sigma_m_s": 0.0, "direction_cone_deg": 0.0, "scale": 1.0 | {"kind": ...},
     "initial": {position_m, velocity_m_s, quaternion, angular_velocity_body_rad_s},
     "stop": {horizontal_speed_m_s, speed_m_s, distance_m, ground, time_s},
     "environment": {atmosphere, temperature_k, pressure_pa, gas_constant_j_kg_k, gamma,
                     start_altitude_m, gravity, wind_m_s},
     "integrator": {method, dt_s, rtol, atol, dt_max_s, dt_first_s, max_steps, control: {...}},
     "output": {drift_stations_m, history_every},
     "aero": {"kind": "table" | "constant_drag" | "none", ..., "rate_damping": false}}

* :mod:`fragmodel.schema.fields`: the declarative field table (:data:`ENSEMBLE_FIELDS`,
  :data:`SECTIONS`, :data:`AERO_KINDS`, :data:`DISTRIBUTION_KINDS`, :data:`RULES`);
* :func:`decode_ensemble`, :func:`decode_flight`: input -> canonical tree, or a
  :class:`SchemaError` with ``.path`` and a did-you-mean for unknown keys;
* :func:`upgrade`: a version-1 stored spec or API body -> version 2;
* :func:`ensemble_spec`, :func:`ensemble_tree`, :func:`flight_config`, :func:`flight_tree`:
  trees <-> the science objects.
"""

from fragmodel.schema.codec import (
    MISSING,
    SCHEMA_VERSION,
    boolean,
    canonical_json,
    check_keys,
    decode_aero,
    decode_distribution,
    decode_ensemble,
    decode_flight,
    decode_section,
    decode_value,
    integer,
    is_number,
    number,
    numbers,
)
from fragmodel.schema.errors import SchemaError, did_you_mean, toml_location
from fragmodel.schema.fields import (
    AERO_KINDS,
    DISTRIBUTION_KINDS,
    ENSEMBLE_FIELDS,
    FLIGHT_SECTIONS,
    INPUT_SPELLINGS,
    REQUIRED,
    RULES,
    SECTION_NAMES,
    SECTIONS,
    TOLERANCE_GROUPS,
    Field,
    Rule,
    Section,
)
from fragmodel.schema.objects import (
    aero_model,
    aero_tree,
    ensemble_spec,
    ensemble_tree,
    environment_config,
    flight_config,
    flight_tree,
    initial_state,
    integrator_config,
    stop_conditions,
)
from fragmodel.schema.upgrade import is_v1, upgrade

__all__ = [
    "SCHEMA_VERSION",
    "SchemaError",
    "MISSING",
    "REQUIRED",
    "Field",
    "Section",
    "Rule",
    "ENSEMBLE_FIELDS",
    "SECTIONS",
    "SECTION_NAMES",
    "FLIGHT_SECTIONS",
    "AERO_KINDS",
    "DISTRIBUTION_KINDS",
    "TOLERANCE_GROUPS",
    "INPUT_SPELLINGS",
    "RULES",
    "decode_ensemble",
    "decode_flight",
    "decode_section",
    "decode_aero",
    "decode_distribution",
    "decode_value",
    "upgrade",
    "is_v1",
    "canonical_json",
    "ensemble_spec",
    "ensemble_tree",
    "flight_config",
    "flight_tree",
    "aero_tree",
    "aero_model",
    "stop_conditions",
    "environment_config",
    "integrator_config",
    "initial_state",
    "check_keys",
    "number",
    "integer",
    "boolean",
    "numbers",
    "is_number",
    "did_you_mean",
    "toml_location",
]
