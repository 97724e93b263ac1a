"""Issue 9 item 7: an imported table's moments are moved to the centre of mass on every path.

``fragmodel fly`` moved a CSV table's moments from its ``moment_center_m`` to the fragment's
centre of mass, but ``POST .../aero-databases:import`` stored the table as it was and ensembles
flew it as if its moments were about the centre of mass. The same CSV (moment centre off the
centre of mass, given or defaulted to the mesh origin) must now fly the same trajectory through
``fragmodel fly`` and through the API.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tests.services.conftest import wait_for

REPO = Path(__file__).resolve().parents[2]
SHIFT_M = (0.004, -0.003, 0.002)  # the mesh's centre of mass, away from its origin
Q0 = [0.9, 0.1, -0.3, 0.2]
W0 = [40.0, -25.0, 15.0]  # rad/s, body axes
STOP_S = 0.01


def _mesh_bytes() -> bytes:
    box = trimesh.creation.box(extents=(0.02, 0.012, 0.008))
    box.apply_translation(SHIFT_M)
    return box.export(file_type="stl")


def _table_csv(moment_center: str | None) -> str:
    """A two-Mach table with drag, lift and a moment field strong enough that a 5 mm moment arm
    changes the attitude history; ``moment_center`` the '# moment_center_m' value or None (no line)."""
    from fragmodel.aero import CoefficientTable, direction_grid

    a, b = direction_grid(15.0)
    probe = CoefficientTable(
        mach=[5.0, 8.0],
        alpha_deg=a,
        beta_deg=b,
        coefficients=np.zeros((2, a.size, b.size, 6)),
        reference_area_m2=2.4e-4,
        reference_length_m=0.02,
    )
    d = probe.directions()
    force = -1.1 * d + 0.4 * np.cross(d, [0.0, 0.0, 1.0])
    moment = 0.02 * np.cross([1.0, 0.0, 0.0], d)
    coef = np.concatenate([force, moment], axis=-1)
    lines = []
    if moment_center is not None:
        lines.append(f"# moment_center_m = {moment_center}")
    lines += [
        "# reference_area_m2 = 0.00024",
        "# reference_length_m = 0.02",
        "mach,alpha_deg,beta_deg,Cx,Cy,Cz,Cl,Cm,Cn",
    ]
    for m, mach in enumerate((5.0, 8.0)):
        scale = 1.0 if m == 0 else 0.9
        for i, al in enumerate(a):
            for j, be in enumerate(b):
                lines.append(",".join(repr(float(v)) for v in (mach, al, be, *(scale * coef[i, j]))))
    return "\n".join(lines) + "\n"


def _fly_cli(tmp: Path, csv_text: str) -> tuple[dict, str]:
    (tmp / "box.stl").write_bytes(_mesh_bytes())
    (tmp / "table.csv").write_text(csv_text)
    (tmp / "fly.toml").write_text(
        f"""
[fragment]
mesh = "box.stl"
length_unit = "m"
density_kg_m3 = 7800.0
[aero]
method = "table"
table = "table.csv"
[initial]
velocity_m_s = [2500.0, 0.0, 0.0]
quaternion = {Q0}
angular_velocity_body_rad_s = {W0}
[stop]
time_s = {STOP_S}
[integrator]
method = "rk4"
dt_s = 1e-5
"""
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    p = subprocess.run(
        [sys.executable, "-m", "fragmodel.cli", "fly", str(tmp / "fly.toml"), "--json"],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=tmp,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout), p.stderr


@pytest.fixture(scope="module")
def fragment(client):
    r = client.post(
        "/fragments",
        files={"mesh": ("shifted-box.stl", _mesh_bytes(), "model/stl")},
        data={"length_unit": "m", "density_kg_m3": "7800", "name": "shifted-box"},
    )
    assert r.status_code in (200, 201), r.text
    f = r.json()
    assert np.allclose(f["center_of_mass_m"], SHIFT_M, atol=1e-12), "the centre of mass is off the origin"
    return f


def _fly_api(client, fragment, csv_text: str) -> tuple[dict, dict]:
    r = client.post(
        f"/fragments/{fragment['id']}/aero-databases:import",
        files={"file": ("table.csv", csv_text.encode(), "text/csv")},
    )
    assert r.status_code in (200, 201), r.text
    table = r.json()
    body = {
        "fragment_id": fragment["id"],
        "aero_database_id": table["id"],
        "n": 1,
        "seed": 0,
        "stop": {"time_s": STOP_S},
        "sampling": {
            "attitude": "fixed",
            "initial": {"velocity_m_s": [2500.0, 0.0, 0.0], "quaternion": Q0, "omega_body_rad_s": W0},
        },
        "options": {"integrator": {"method": "rk4", "dt_s": 1e-5}},
    }
    r = client.post("/ensembles", json=body)
    assert r.status_code in (200, 202), r.text
    e = wait_for(client, r.json()["url"])
    assert e["status"] == "done", e
    return client.get(e["members_url"]).json()["data"][0], table


def _final(member: dict) -> dict:
    return {
        "position_m": [member["final_x_m"], member["final_y_m"], member["final_z_m"]],
        "velocity_m_s": member["final_state"]["velocity_m_s"],
        "quaternion": member["final_state"]["quaternion"],
        "angular_velocity_body_rad_s": member["final_state"]["omega_body_rad_s"],
    }


def _assert_same(cli: dict, api: dict) -> None:
    for key in ("position_m", "velocity_m_s", "quaternion", "angular_velocity_body_rad_s"):
        np.testing.assert_allclose(
            api[key],
            cli[key],
            rtol=1e-9,
            atol=1e-12,
            err_msg=f"{key}: the same table, fragment and initial state through `fragmodel fly` and the "
            "API (same RK4 kernel and step; 1e-9 allows for a different order of floating-point sums)",
        )


@pytest.mark.parametrize(
    "center", ["0 0 0", "0.01 0.004 -0.006", None], ids=["origin", "elsewhere", "no-line"]
)
def test_same_csv_same_trajectory_through_fly_and_the_api(client, fragment, tmp_path, center):
    csv_text = _table_csv(center)
    cli, stderr = _fly_cli(tmp_path, csv_text)
    member, table = _fly_api(client, fragment, csv_text)
    api = _final(member)
    _assert_same(cli, api)
    coeff = client.get(table["coefficients_url"]).json()
    assert np.allclose(coeff["moment_center_m"], fragment["center_of_mass_m"], atol=1e-15), coeff[
        "moment_center_m"
    ]
    kinds = {w["kind"] for w in table["warnings"]}
    if center is None:
        assert "moment_center_assumed" in kinds, table["warnings"]
        assert "MomentCenterWarning" in stderr and "mesh origin" in stderr, stderr[-2000:]
    else:
        assert "moment_center_assumed" not in kinds
        assert "MomentCenterWarning" not in stderr


def test_the_moment_arm_matters_here(client, fragment, tmp_path):
    """Sensitivity: flown as if its moments were about the centre of mass, the origin-centred file
    ends more than 1e-3 away in quaternion: the comparison above could fail."""
    com = " ".join(repr(float(x)) for x in fragment["center_of_mass_m"])
    as_if_cm, _ = _fly_cli(tmp_path, _table_csv(com))
    tmp2 = tmp_path / "origin"
    tmp2.mkdir()
    at_origin, _ = _fly_cli(tmp2, _table_csv("0 0 0"))
    diff = np.abs(np.subtract(as_if_cm["quaternion"], at_origin["quaternion"])).max()
    assert diff > 1e-3, diff


def test_an_ensemble_stored_before_the_fix_is_not_reused(client, fragment):
    """An ensemble flown before this fix used the file's moments unmoved; the same request now is
    another computation, so its input hash must differ from the one the old code gave it (or a
    resubmission would hand back the old, wrong trajectories)."""
    from services.catalog.hashing import input_hash

    csv_text = _table_csv("0 0 0")
    r = client.post(
        f"/fragments/{fragment['id']}/aero-databases:import",
        files={"file": ("table.csv", csv_text.encode(), "text/csv")},
    )
    table = r.json()
    body = {
        "fragment_id": fragment["id"],
        "aero_database_id": table["id"],
        "n": 1,
        "seed": 5,
        "stop": {"time_s": 0.001},
    }
    e = client.post("/ensembles", json=body).json()
    spec = {k: v for k, v in e["spec"].items()}
    old = input_hash(
        "ensemble", {"fragment": fragment["input_hash"], "aero": table["input_hash"], "spec": spec}
    )
    assert e["input_hash"] != old
    e_mass = client.post(
        "/ensembles", json={**body, "aero_database_id": None, "aero": {"kind": "none"}}
    ).json()
    no_table = input_hash(
        "ensemble", {"fragment": fragment["input_hash"], "aero": None, "spec": e_mass["spec"]}
    )
    assert e_mass["input_hash"] == no_table, "ensembles without a moved table keep their hashes"
