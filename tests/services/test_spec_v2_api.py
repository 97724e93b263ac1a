"""POST /ensembles takes the v2 ensemble tree (fragmodel.schema): field-path errors, the v1 body
translated (same ensemble, ``Deprecation: true``), the stored spec is the canonical tree and the
OpenAPI document describes every field of the tree with its unit, default and range."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from tests.services.meshes import box_stl

DRAG = {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 2.5e-4}


@pytest.fixture(scope="module")
def fragment(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("v2-box.stl", box_stl((0.02, 0.012, 0.01)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "v2-box", "tags": "spec-v2"},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


def _v2(fragment, **over):
    body = {
        "fragment_id": fragment["id"],
        "aero": DRAG,
        "n": 4,
        "seed": 3,
        "stop": {"horizontal_speed_m_s": 2000.0},
        "angular_speed_deg_s": {"kind": "uniform", "low": 0.0, "high": 1000.0},
        "initial": {"velocity_m_s": [2400.0, 0.0, 10.0], "angular_velocity_body_rad_s": [0.0, 0.0, 1.0]},
        "integrator": {"dt_s": 2e-5},
        "output": {"drift_stations_m": [5.0, 10.0], "history_every": 0},
    }
    body.update(over)
    return body


def _v1(fragment):
    """The same request as :func:`_v2` in the deprecated v1 shape."""
    return {
        "fragment_id": fragment["id"],
        "aero": DRAG,
        "n": 4,
        "seed": 3,
        "stop": {"horizontal_speed_m_s": 2000.0},
        "sampling": {
            "angular_speed_deg_s": {"kind": "uniform", "low": 0.0, "high": 1000.0},
            "initial": {"velocity_m_s": [2400.0, 0.0, 10.0], "omega_body_rad_s": [0.0, 0.0, 1.0]},
        },
        "options": {"integrator": {"dt_s": 2e-5}, "drift_stations_m": [5.0, 10.0], "history_every": 0},
    }


def _count(settings):
    from services.catalog.db import session_scope
    from services.catalog.ensembles.models import Ensemble

    with session_scope(settings.database_url_value) as s:
        return s.scalar(select(func.count()).select_from(Ensemble))


def test_v1_and_v2_bodies_are_the_same_ensemble(client, fragment, settings):
    r2 = client.post("/ensembles", json=_v2(fragment))
    assert r2.status_code in (200, 202), r2.text
    assert "deprecation" not in r2.headers
    e = r2.json()
    spec = e["spec"]
    assert spec["version"] == 2 and "config" not in spec and "sampling" not in spec
    assert spec["initial"]["angular_velocity_body_rad_s"] == [0.0, 0.0, 1.0]
    assert spec["integrator"]["dt_s"] == 2e-5 and spec["integrator"]["method"] == "rk4", "defaults filled in"
    assert spec["output"] == {"drift_stations_m": [5.0, 10.0], "history_every": 0}
    assert spec["aero"] == {**DRAG, "rate_damping": False}
    n = _count(settings)
    r1 = client.post("/ensembles", json=_v1(fragment))
    assert r1.status_code == 200, r1.text
    assert r1.json()["id"] == e["id"] and r1.json()["input_hash"] == e["input_hash"]
    assert r1.headers.get("deprecation") == "true", r1.headers
    # defaults spelled out are the same request too
    spelled = _v2(fragment, attitude="uniform", speed_sigma_m_s=0.0, label="ensemble",
                  environment={"atmosphere": "constant", "temperature_k": 298.0})
    r3 = client.post("/ensembles", json=spelled)
    assert r3.status_code == 200 and r3.json()["id"] == e["id"], r3.text
    assert _count(settings) == n, "no new row"


def test_input_hash_is_the_canonical_tree_hash(client, fragment):
    from services.catalog.hashing import ensemble_input_hash

    e = client.post("/ensembles", json=_v2(fragment)).json()
    spec = {**e["spec"], "n": 4}
    expect = ensemble_input_hash(fragment_hash=fragment["input_hash"], aero_hash=None, tree=spec)
    assert e["input_hash"] == expect


@pytest.mark.parametrize(
    "over, path, needle",
    [
        ({"stop": {"speed_ms": 100.0}}, "stop.speed_ms", "did you mean 'speed_m_s'"),
        ({"integrator": {"dt": 1e-5}}, "integrator.dt", "did you mean 'dt_s'"),
        ({"sed": 4}, "sed", "did you mean 'seed'"),
        ({"stop": {"speed_m_s": True}}, "stop.speed_m_s", ""),
        ({"stop": {"ground": 1}}, "stop.ground", ""),
        ({"output": {"history_every": True}}, "output.history_every", ""),
        ({"direction_cone_deg": 120.0}, "direction_cone_deg", "90"),
        ({"integrator": {"dt_s": -1e-5}}, "integrator.dt_s", ""),
        ({"initial": {"velocity_m_s": [1.0, 2.0]}}, "initial.velocity_m_s", "3"),
        ({"output": {"drift_stations_m": [10.0, 5.0]}}, "output.drift_stations_m", "increasing"),
        ({"stop": {}}, "stop", "stop condition"),
        ({"scale": {"kind": "banana"}}, "scale", "kind"),
    ],
)
def test_bad_trees_are_422_naming_the_field_path(client, fragment, over, path, needle):
    r = client.post("/ensembles", json=_v2(fragment, **over))
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    named = [err.get("field") or ""] + [".".join(d["loc"][1:]) for d in err.get("details") or []]
    assert path in err["message"] or any(path in x for x in named), err
    assert needle.lower() in err["message"].lower(), err


def test_missing_stop_is_422_naming_stop(client, fragment):
    body = _v2(fragment)
    del body["stop"]
    r = client.post("/ensembles", json=body)
    assert r.status_code == 422, r.text
    assert "stop" in r.json()["error"]["message"], r.json()


def test_service_rules_name_the_v2_paths(client, fragment):
    r = client.post("/ensembles", json=_v2(fragment, stop={"speed_m_s": 3000.0}))
    assert r.status_code == 422 and r.json()["error"]["field"] == "stop.speed_m_s", r.text
    assert "initial.velocity_m_s" in r.json()["error"]["message"]
    r = client.post("/ensembles", json=_v2(fragment, integrator={"dt_s": 0.5}))
    assert r.status_code == 422 and r.json()["error"]["field"] == "integrator.dt_s", r.text


def test_v1_body_errors_still_name_the_field(client, fragment):
    body = _v1(fragment)
    body["sampling"]["initial"]["speed"] = 3
    r = client.post("/ensembles", json=body)
    assert r.status_code == 422, r.text
    assert "speed" in r.json()["error"]["message"], r.json()


def test_table_and_analytic_aero_exclusive(client, fragment):
    r = client.post("/ensembles", json=_v2(fragment, aero_database_id=999999))
    assert r.status_code == 422 and "not both" in r.json()["error"]["message"], r.text
    body = _v2(fragment)
    del body["aero"]
    r = client.post("/ensembles", json=body)
    assert r.status_code == 422 and "aero_database_id" in r.json()["error"]["message"], r.text


def test_openapi_documents_the_tree_with_units_defaults_and_ranges(anon):
    doc = anon.get("/openapi.json").json()
    schemas = doc["components"]["schemas"]
    create = schemas["EnsembleCreate"]
    props = create["properties"]
    for name in ("fragment_id", "aero_database_id", "n", "seed", "label", "attitude", "angular_speed_deg_s",
                 "speed_sigma_m_s", "direction_cone_deg", "scale", "initial", "stop", "environment",
                 "integrator", "output", "aero"):
        assert name in props, (name, sorted(props))
    for v1 in ("sampling", "options"):
        assert v1 not in props

    def resolve(s):
        while "$ref" in s or ("allOf" in s and len(s["allOf"]) == 1):
            s = s["allOf"][0] if "allOf" in s else s
            if "$ref" in s:
                s = schemas[s["$ref"].rsplit("/", 1)[-1]]
        if "anyOf" in s:
            refs = [x for x in s["anyOf"] if "$ref" in x]
            if refs:
                return resolve(refs[0])
        return s

    stop = resolve(props["stop"])
    assert set(stop["properties"]) == {"horizontal_speed_m_s", "speed_m_s", "distance_m", "ground", "time_s"}
    assert "m/s" in stop["properties"]["speed_m_s"].get("description", ""), stop["properties"]["speed_m_s"]
    integ = resolve(props["integrator"])
    dt = integ["properties"]["dt_s"]
    assert dt.get("default") == 1e-5 and dt.get("exclusiveMinimum") == 0, dt
    assert "s" in dt.get("description", ""), dt
    cone = props["direction_cone_deg"]
    assert cone.get("maximum") == 90 and cone.get("default") == 0.0, cone
    assert "deg" in cone.get("description", ""), cone
    initial = resolve(props["initial"])
    assert "angular_velocity_body_rad_s" in initial["properties"]
    assert "omega_body_rad_s" not in initial["properties"]
    assert initial["properties"]["velocity_m_s"].get("default") == [2500.0, 0.0, 0.0]


def test_a_v1_body_is_logged_once_per_process(client, fragment, caplog, monkeypatch):
    from services.api.ensembles import routes

    monkeypatch.setattr(routes, "_v1_logged", False)
    with caplog.at_level("WARNING", logger="fragcat.api"):
        for _ in range(2):
            r = client.post("/ensembles", json=_v1(fragment))
            assert r.status_code in (200, 202) and r.headers.get("deprecation") == "true", r.text
    said = [rec for rec in caplog.records if "v1 body" in rec.getMessage()]
    assert len(said) == 1, [rec.getMessage() for rec in caplog.records]
