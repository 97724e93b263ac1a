"""Issue 9 items 8 and 10: careless input is refused naming the field, and the small API faults
(extend without Location, Swagger UI from a CDN, a repeat submission re-validating the mesh)."""

from __future__ import annotations

import re

import pytest

from tests.services.conftest import wait_for
from tests.services.meshes import box_stl

DRAG = {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 2.5e-4}


@pytest.fixture(scope="module")
def fragment(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("inputs-box.stl", box_stl((0.017, 0.011, 0.007)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "inputs-box"},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


def _body(fragment, **over):
    body = {"fragment_id": fragment["id"], "aero": DRAG, "n": 3, "seed": 11, "stop": {"time_s": 0.0005}}
    body.update(over)
    return body


def _refused(client, body, field: str, needle: str = "") -> dict:
    r = client.post("/ensembles", json=body)
    assert r.status_code == 422, (body, r.status_code, r.text)
    err = r.json()["error"]
    fields = [err.get("field")] + [".".join(d["loc"][1:]) for d in err.get("details") or []]
    assert any(f and f.startswith(field) for f in fields), (field, err)
    assert needle in err["message"], (needle, err)
    return err


@pytest.mark.parametrize("n", [True, "10", 2.0])
def test_n_must_be_a_json_integer(client, fragment, n):
    """``"n": true`` ran one member and ``"n": "10"`` ten: both are refused (and 2.0: the codec's
    n and seed take only integers)."""
    _refused(client, _body(fragment, n=n), "n", f"got {n!r}")


@pytest.mark.parametrize("key,value", [("seed", "1"), ("fragment_id", True)])
def test_other_integers_are_strict_too(client, fragment, key, value):
    _refused(client, _body(fragment, **{key: value}), key)


@pytest.mark.parametrize(
    "stop,field",
    [
        ({"speed_m_s": 2500.0}, "stop.speed_m_s"),
        ({"speed_m_s": 3000.0}, "stop.speed_m_s"),
        ({"horizontal_speed_m_s": 2600.0}, "stop.horizontal_speed_m_s"),
        ({"time_s": "0.1"}, "stop.time_s"),
        ({"distance_m": True}, "stop.distance_m"),
    ],
)
def test_a_stop_every_member_meets_at_once_is_refused(client, fragment, stop, field):
    """A stop speed at or above the initial speed (2500 m/s) made every distance 0."""
    _refused(client, _body(fragment, stop=stop), field)


@pytest.mark.parametrize(
    "integrator,needle",
    [({"dt_s": 1e9}, "largest accepted RK4 step"), ({"dt_s": 1e-3}, "longer than the whole flight")],
)
def test_rk4_step_is_bounded_against_the_flight(client, fragment, integrator, needle):
    """``integrator.dt_s: 1e9`` was accepted and every member failed."""
    _refused(client, _body(fragment, integrator=integrator), "integrator.dt_s", needle)


def test_a_table_and_an_analytic_model_together_are_refused(client, fragment):
    _refused(client, _body(fragment, aero_database_id=1), "aero", "not both")


def test_constant_drag_without_its_coefficient_names_the_field(client, fragment):
    """It answered "float() argument must be a string or a real number, not 'NoneType'"."""
    err = _refused(client, _body(fragment, aero={"kind": "constant_drag", "reference_area_m2": 1e-4}), "aero")
    assert "aero.cd" in err["message"] and "missing" in err["message"], err
    assert "NoneType" not in err["message"]
    _refused(client, _body(fragment, aero={"kind": "magic"}), "aero")


def test_extend_answers_202_with_location(client, fragment):
    r = client.post("/ensembles", json=_body(fragment, n=2, seed=12))
    assert r.status_code in (200, 202), r.text
    e = wait_for(client, r.json()["url"])
    r = client.post(f"/ensembles/{e['id']}/extend", json={"additional": 1})
    assert r.status_code == 202, r.text
    assert r.headers.get("location") == f"/ensembles/{e['id']}", dict(r.headers)
    assert client.post(f"/ensembles/{e['id']}/extend", json={"additional": "1"}).status_code == 422


def test_swagger_ui_is_served_locally(anon):
    """/docs loaded its script and stylesheet from a public CDN (blank offline)."""
    page = anon.get("/docs")
    assert page.status_code == 200 and "swagger-ui" in page.text
    assert "http://" not in page.text and "https://" not in page.text, "no external URL on the page"
    assert not re.search(r"""(src|href)=["']//""", page.text), "no protocol-relative URL either"
    assets = re.findall(r"""(?:src|href)=["']([^"']+)["']""", page.text)
    assert any(a.endswith(".js") for a in assets) and any(a.endswith(".css") for a in assets), assets
    for a in assets:
        r = anon.get(a)
        assert r.status_code == 200 and len(r.content) > 100, (a, r.status_code)
    js = next(a for a in assets if a.endswith("swagger-ui-bundle.js"))
    assert "SwaggerUIBundle" in anon.get(js).text
    assert anon.get("/redoc").status_code == 404, "ReDoc exists only on a CDN: off"
    assert anon.get("/openapi.json").json()["openapi"].startswith("3."), "what the page renders"


def test_a_repeat_submission_does_not_revalidate_the_mesh(client, fragment, monkeypatch):
    """A duplicate POST /ensembles of a mesh fragment re-read and re-validated the stored mesh
    (~0.14 s) before finding the existing row; the input hash needs only the mass properties."""
    from services.catalog.fragments import service as fragments

    body = _body(fragment, n=2, seed=13)
    first = client.post("/ensembles", json=body)
    assert first.status_code in (200, 202), first.text
    calls = []
    real = fragments.load_mesh_bytes

    def counting(*a, **kw):
        calls.append(a[1] if len(a) > 1 else kw.get("filename"))
        return real(*a, **kw)

    monkeypatch.setattr(fragments, "load_mesh_bytes", counting)
    again = client.post("/ensembles", json=body)
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"], again.text
    assert calls == [], f"the repeat read the stored mesh {len(calls)} time(s)"
