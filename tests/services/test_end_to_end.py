"""End to end through HTTP on PostgreSQL: upload the bundled example fragment, build a coarse
coefficient table with the job runner, run a 20-member ensemble on it, read its statistics and
export the members as CSV."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pytest

from tests.services.conftest import wait_for

V0, V_STOP = 2500.0, 1000.0
RHO = 101325.0 / (287.097 * 298.0)  # the default constant atmosphere (report Table 3-1)


@pytest.mark.slow
def test_example_fragment_from_upload_to_csv_export(client):
    from fragmodel.geometry import example_fragment_path

    path = Path(example_fragment_path())
    up = client.post(
        "/fragments",
        files={"mesh": (path.name, path.read_bytes(), "model/stl")},
        data={
            "length_unit": "mm",
            "density_kg_m3": "7800",
            "name": "example",
            "tags": "e2e",
            "material": "steel",
        },
    )
    assert up.status_code in (200, 201), up.text
    frag = up.json()
    assert 0.03 < frag["mass_kg"] < 0.06, "the example fragment is ~45 g of steel"

    built = client.post(f"/fragments/{frag['id']}/aero-databases", json={"mach": [5.0], "step_deg": 30.0})
    assert built.status_code in (200, 202), built.text
    table = wait_for(client, built.json()["url"])
    assert table["status"] == "ready", table

    ens = client.post(
        "/ensembles",
        json={
            "fragment_id": frag["id"],
            "aero_database_id": table["id"],
            "n": 20,
            "seed": 2024,
            "stop": {"horizontal_speed_m_s": V_STOP},
            "angular_speed_deg_s": {"kind": "uniform", "low": 0.0, "high": 1000.0},
            "output": {"drift_stations_m": [10.0, 30.0]},
        },
    )
    assert ens.status_code in (200, 202), ens.text
    done = wait_for(client, ens.json()["url"], timeout_s=180)
    assert done["status"] == "done" and done["n_done"] == 20, done

    # every member's range lies between the 1DOF ranges of the table's extreme drag coefficients:
    # x = m / (0.5 rho C_D A_r) ln(v0 / v_stop). 5 % slack: C_D between grid nodes is interpolated
    # (can dip slightly outside the node extremes) and lift turns the velocity a little.
    k = frag["mass_kg"] / (0.5 * RHO * table["reference_area_m2"]) * np.log(V0 / V_STOP)
    d = done["summary"]["distance_m"]
    assert k / table["cd_max"] * 0.95 <= d["min"] <= d["max"] <= k / table["cd_min"] * 1.05, (d, table)
    assert done["distance_p05_m"] <= done["distance_p50_m"] <= done["distance_p95_m"]
    assert len(done["summary"]["lateral_drift"]) == 2

    export = client.get(done["members_url"], params={"format": "csv"})
    assert export.status_code == 200
    rows = list(csv.DictReader(io.StringIO(export.text)))
    assert [int(r["member_index"]) for r in rows] == list(range(20))
    dist = np.array([float(r["distance_m"]) for r in rows])
    assert np.quantile(dist, 0.5) == pytest.approx(done["distance_p50_m"], rel=1e-12)
    assert all(r["stop_reason"] for r in rows)

    cat = client.get("/catalogue/summary", params={"tag": "e2e"}).json()
    assert cat["data"][0]["ensemble"]["id"] == done["id"]

    _members_equal_a_library_refly(client, path, table, done)


def _members_equal_a_library_refly(client, path, table, done):
    """The envelope above passes a wrong reference area, swapped alpha/beta or an ignored attitude
    (35-584 m around ~107 m). So fly the same members with the library alone, from the same mesh
    file, its own build_table and a spec written here from the request (not the service's stored
    spec), and require the members the API returns bit for bit, as the study tests do for the CLI."""
    import pyarrow.parquet as papq

    from fragmodel.aero import build_table
    from fragmodel.ensemble import EnsembleSpec, MemberResults, run_members
    from fragmodel.ensemble.distributions import Distribution
    from fragmodel.flight import FlightConfig, StopConditions
    from fragmodel.geometry import Fragment

    fragment = Fragment.from_mesh_file(path, "mm", 7800.0, name="example")
    own = build_table(fragment, [5.0], 30.0)
    assert table["reference_area_m2"] == own.reference_area_m2
    assert table["reference_length_m"] == own.reference_length_m
    served = client.get(table["coefficients_url"]).json()
    np.testing.assert_allclose(np.asarray(served["coefficients"]), own.coefficients, rtol=0, atol=1e-12,
                               err_msg="the service's table (mach, alpha, beta, 6) is build_table's")
    spec = EnsembleSpec(
        fragment=fragment,
        aero=own,
        config=FlightConfig(stops=StopConditions(horizontal_speed_m_s=V_STOP), drift_stations_m=(10.0, 30.0)),
        n=20,
        seed=2024,
        angular_speed_deg_s=Distribution.from_dict({"kind": "uniform", "low": 0.0, "high": 1000.0}),
    )
    indices = [0, 7, 19]
    again = run_members(spec, indices, workers=1)
    pq = client.get(done["members_url"], params={"format": "parquet"})
    assert pq.status_code == 200, pq.text
    api = MemberResults.from_arrow(papq.read_table(io.BytesIO(pq.content)))
    rows = [int(np.flatnonzero(api["member_index"] == i)[0]) for i in indices]
    compared = []
    for k in ("initial_quaternion", "initial_omega_body_rad_s", "final_position_m", "final_velocity_m_s",
              "final_quaternion", "final_omega_body_rad_s", "time_s", "distance_m", "station_drift_m"):
        if k not in again.columns:
            continue
        assert k in api.columns, f"the API export lacks the library column {k}"
        assert np.array_equal(np.asarray(api[k])[rows], again[k], equal_nan=True), (
            f"{k}: API {np.asarray(api[k])[rows]} vs library re-fly {again[k]}")
        compared.append(k)
    assert {"final_position_m", "final_velocity_m_s", "time_s"} <= set(compared), compared
