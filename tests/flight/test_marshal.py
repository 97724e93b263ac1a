"""Kernel inputs (fragmodel.flight.marshal): the named groups the kernels unpack, built in one place,
and the public names of fragmodel.flight / fragmodel.aero kept through the split of flight/api.py."""

from __future__ import annotations

import numpy as np
import pytest

import fragmodel.aero
import fragmodel.flight
from fragmodel.aero.analytic import ConstantDrag, LinearCoefficients, NoAero
from fragmodel.flight import kernels as K
from fragmodel.flight import marshal
from fragmodel.flight.body import Body
from fragmodel.flight.config import EnvironmentConfig, FlightConfig, IntegratorConfig, StopConditions

from .conftest import linear_field, table_5_1_inertia, table_from_field

BODY = Body(0.045, table_5_1_inertia())
CFG = FlightConfig(
    stops=StopConditions(horizontal_speed_m_s=1000.0, ground=True), drift_stations_m=(5.0, 9.0),
    environment=EnvironmentConfig(start_altitude_m=120.0, gravity=True, wind_m_s=(1.0, -2.0, 3.0)),
    integrator=IntegratorConfig(dt_s=2e-5, max_steps=1234), history_every=7)


def test_fragmodel_flight_keeps_every_public_name_of_before_the_split():
    before = ["Body", "ConstantDrag", "NoAero", "LinearCoefficients", "EnvironmentConfig", "IntegratorConfig",
              "StepControl", "StopConditions", "FlightConfig", "FlightResult", "BatchResult", "InitialState",
              "fly", "fly_batch", "STATE_SIZE", "STOP_REASONS", "STATE_GROUPS", "HISTORY_COLUMNS"]
    assert sorted(fragmodel.flight.__all__) == sorted(before)
    for name in before:
        assert getattr(fragmodel.flight, name) is not None, name
    for name in ("ConstantDrag", "LinearCoefficients", "NoAero"):
        assert getattr(fragmodel.aero, name) is getattr(fragmodel.flight, name), name
        assert name in fragmodel.aero.__all__


def test_prepare_scales_members_and_names_every_group():
    s = np.array([0.5, 1.0, 2.0])
    field = linear_field()
    inputs = marshal.prepare(BODY, field, CFG, 3, s)
    m = inputs.members
    np.testing.assert_array_equal(m.mass, BODY.mass_kg * s ** 3)
    np.testing.assert_array_equal(m.inertia, BODY.inertia_kg_m2[None] * (s ** 5)[:, None, None])
    np.testing.assert_allclose(np.einsum("nij,njk->nik", m.inertia, m.inv_inertia),
                               np.broadcast_to(np.eye(3), (3, 3, 3)), atol=1e-12)
    np.testing.assert_array_equal(m.area, field.reference_area_m2 * s ** 2)
    np.testing.assert_array_equal(m.length, field.reference_length_m * s)
    env = inputs.environment.env
    assert env[K.ENV_START_ALT] == 120.0 and env[K.ENV_GRAVITY] == 1.0
    np.testing.assert_array_equal(env[K.ENV_WX:K.ENV_WZ + 1], [1.0, -2.0, 3.0])
    it = inputs.integration
    assert it.integ[K.INT_DT] == 2e-5 and it.integ[K.INT_METHOD] == K.METHOD_RK4 and it.hist_every == 7
    assert it.stops[K.STOPV_HSPEED] == 1000.0 and it.stops[K.STOPV_GROUND] == 1.0
    assert np.isnan(it.stops[K.STOPV_SPEED]) and it.stops[K.STOPV_MAX_STEPS] == 1234.0
    np.testing.assert_array_equal(it.stations, [5.0, 9.0])
    a = inputs.aero
    assert a.kind == K.AERO_LINEAR and not a.use_damping
    np.testing.assert_array_equal(a.coef[0, 0, :, :3], field.force_matrix)
    np.testing.assert_array_equal(a.coef[0, 0, :, 3:], field.moment_matrix)
    part = marshal.member_slice(m, 1, 3)
    assert isinstance(part, K.Members) and part.mass.shape == (2,)
    np.testing.assert_array_equal(part.inertia, m.inertia[1:3])


@pytest.mark.parametrize("model,kind,area,length", [
    (NoAero(), K.AERO_NONE, 1.0, 1.0),
    (None, K.AERO_NONE, 1.0, 1.0),
    (ConstantDrag(0.9, 2e-4), K.AERO_CONSTANT, 2e-4, 1.0),
    (LinearCoefficients(-np.eye(3), np.zeros((3, 3)), 3e-4, 0.05), K.AERO_LINEAR, 3e-4, 0.05),
])
def test_aero_arrays_of_the_analytic_models(model, kind, area, length):
    got = marshal.aero_arrays(model, rate_damping=False)
    assert got.aero.kind == kind and got.reference_area_m2 == area and got.reference_length_m == length
    assert got.aero.cd == (0.9 if kind == K.AERO_CONSTANT else 0.0)


def test_aero_arrays_of_a_table_with_and_without_rate_derivatives():
    table = table_from_field(linear_field(), step_deg=30.0)
    plain = marshal.aero_arrays(table, rate_damping=False)
    assert plain.aero.kind == K.AERO_TABLE and plain.aero.coef.shape[-1] == 6
    np.testing.assert_array_equal(plain.aero.coef, table.coefficients)
    assert plain.reference_area_m2 == table.reference_area_m2
    with pytest.raises(ValueError, match="no damping derivatives"):
        marshal.aero_arrays(table, rate_damping=True)
    with pytest.raises(ValueError, match="LinearCoefficients has none"):
        marshal.aero_arrays(linear_field(), rate_damping=True)
    with pytest.raises(ValueError, match="unknown aerodynamic model dict"):
        marshal.aero_arrays({"cd": 1.0}, rate_damping=False)


def test_prepare_refuses_bad_bodies_configs_and_scales():
    with pytest.raises(ValueError, match="body must be a fragmodel.flight.Body"):
        marshal.prepare("body", NoAero(), CFG, 1, None)
    with pytest.raises(ValueError, match="config must be a FlightConfig"):
        marshal.prepare(BODY, NoAero(), {"stops": {}}, 1, None)
    with pytest.raises(ValueError, match=r"scale must have shape \(n,\) = \(2,\)"):
        marshal.prepare(BODY, NoAero(), CFG, 2, [1.0])
    with pytest.raises(ValueError, match=r"scale\[1\] must be a positive"):
        marshal.prepare(BODY, NoAero(), CFG, 2, [1.0, -1.0])
