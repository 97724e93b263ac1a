"""Data in memory stays in memory: the ensemble figures, the member exports (CSV, Parquet) and the
aero database's CSV import and export, and a mesh upload make no temporary file or directory in
the service (the fragmodel writers and readers take file-like objects and bytes;
``fragmodel.geometry.load_mesh_data`` reads a mesh from memory). The blob store writes its own
files atomically (``mkstemp`` beside the target), which is not refused here."""

from __future__ import annotations

import io
import tempfile

import numpy as np
import pytest

from tests.services.conftest import wait_for


@pytest.fixture(scope="module")
def fragment(client):
    r = client.post(
        "/fragments",
        json={
            "name": "in-memory",
            "mass_kg": 0.045,
            "inertia_kg_m2": [[2e-6, 0, 0], [0, 2.5e-6, 0], [0, 0, 3e-6]],
            "center_of_mass_m": [0, 0, 0],
            "characteristic_length_m": 0.04,
        },
    )
    assert r.status_code in (200, 201), r.text
    return r.json()


@pytest.fixture(scope="module")
def ensemble(client, fragment):
    body = {
        "fragment_id": fragment["id"],
        "aero": {"kind": "constant_drag", "cd": 1.2, "reference_area_m2": 2.5e-4},
        "n": 6,
        "seed": 5,
        "stop": {"horizontal_speed_m_s": 1000.0},
        "output": {"drift_stations_m": [10.0], "history_every": 20},
    }
    r = client.post("/ensembles", json=body)
    assert r.status_code in (200, 202), r.text
    e = wait_for(client, r.json()["url"])
    assert e["status"] == "done", e
    return e


@pytest.fixture
def no_temporary_files(monkeypatch):
    """Any temporary file or directory made while the fixture is active fails the test."""
    made: list[str] = []

    def refuse(name):
        def _refused(*args, **kwargs):
            made.append(name)
            raise AssertionError(f"the service made a temporary file: tempfile.{name}")

        return _refused

    for name in ("TemporaryDirectory", "mkdtemp", "NamedTemporaryFile", "TemporaryFile"):
        monkeypatch.setattr(tempfile, name, refuse(name))
    yield made
    assert not made, made


def _table_csv() -> bytes:
    from fragmodel.aero.table import CoefficientTable, direction_grid

    a, b = direction_grid(30.0)
    rng = np.random.default_rng(3)
    coef = rng.normal(size=(1, a.size, b.size, 6))
    coef[..., 0] = np.abs(coef[..., 0]) + 0.5
    table = CoefficientTable(
        mach=[3.0],
        alpha_deg=a,
        beta_deg=b,
        coefficients=coef,
        reference_area_m2=2.5e-4,
        reference_length_m=0.03,
        moment_center_m=[0.0, 0.0, 0.0],
        method="import",
    )
    buf = io.BytesIO()
    table.to_csv(buf)
    return buf.getvalue()


@pytest.mark.parametrize("name", ["distance_histogram", "drift_boxplots", "trajectories"])
def test_figures_are_drawn_in_memory(client, ensemble, no_temporary_files, name):
    r = client.get(f"/ensembles/{ensemble['id']}/figures/{name}.png")
    assert r.status_code == 200, r.text
    assert r.content[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_member_exports_are_written_in_memory(client, ensemble, no_temporary_files, fmt):
    r = client.get(ensemble["members_url"], params={"format": fmt})
    assert r.status_code == 200, r.text
    if fmt == "csv":
        assert r.text.splitlines()[0].startswith("member_index,") and len(r.text.splitlines()) == 7
    else:
        import pyarrow.parquet as pq

        assert pq.read_table(io.BytesIO(r.content)).num_rows == 6


def test_a_table_csv_is_imported_and_exported_in_memory(client, fragment, no_temporary_files):
    data = _table_csv()
    r = client.post(
        f"/fragments/{fragment['id']}/aero-databases:import",
        files={"file": ("mine.csv", data, "text/csv")},
    )
    assert r.status_code in (200, 201), r.text
    db = r.json()
    out = client.get(db["coefficients_url"], params={"format": "csv"})
    assert out.status_code == 200, out.text
    assert out.content == data, "a table about the centre of mass comes back byte for byte"
    bad = data.replace(b"\n3.0,", b"\n3.0,x", 1)
    r = client.post(
        f"/fragments/{fragment['id']}/aero-databases:import",
        files={"file": ("bad-upload.csv", bad, "text/csv")},
    )
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["field"] == "file" and err["message"].startswith("bad-upload.csv, line "), err


def test_a_mesh_upload_is_read_in_memory_and_a_bad_one_named(client, no_temporary_files):
    from tests.services.meshes import box_stl

    r = client.post(
        "/fragments",
        files={"mesh": ("in-memory-box.stl", box_stl((0.021, 0.014, 0.009)), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "in-memory-box"},
    )
    assert r.status_code in (200, 201), r.text
    assert abs(r.json()["mass_kg"] - 7800 * 0.021 * 0.014 * 0.009) < 1e-9
    r = client.post(
        "/fragments",
        files={"mesh": ("garbage-upload.stl", b"solid x\nnot a facet\n", "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "garbage"},
    )
    assert r.status_code == 422, r.text
    err = r.json()["error"]
    assert err["field"] == "mesh" and err["message"].startswith("garbage-upload.stl: "), err
