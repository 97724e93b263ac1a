"""A client generated from the running server's /openapi.json with openapi-python-client must
build, install into a fresh virtual environment and run a workflow: create a fragment (mesh
upload), a coefficient table and an ensemble, wait, read members and a figure (PNG bytes).

The generated code is used exactly as generated: nothing in it is patched. (openapi-python-client
0.29 could not generate an operation with two request content types, its bug #1451; the document
gives each operation one: ``upload_fragment`` is the multipart mesh upload, ``create_fragment`` the
JSON mass properties.)

openapi-python-client 0.29 handles only JSON, text and ``application/octet-stream`` bodies, so the
generator is told (its documented ``content_type_overrides`` setting) to read ``image/png`` and
Parquet as bytes; the document itself declares them as binary strings. Takes ~30 s (most of it
pip installing httpx and attrs into the new environment, from the wheel cache when warm).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap

import httpx
import pytest

from tests.client.embedded import REPO
from tests.conftest import on_ci

GENERATOR_CONFIG = """\
content_type_overrides:
  image/png: application/octet-stream
  application/vnd.apache.parquet: application/octet-stream
  application/x-netcdf: application/octet-stream
"""

IMPORT_ALL = """
import importlib, pkgutil
import fragment_trajectory_catalogue_client as pkg
names = [m.name for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")]
for name in names:
    importlib.import_module(name)
print(len(names))
"""

WORKFLOW = textwrap.dedent(
    """
    import json, sys, time
    from fragment_trajectory_catalogue_client import AuthenticatedClient, Client
    from fragment_trajectory_catalogue_client.api.aero_databases import (
        create_aero_database, get_aero_database)
    from fragment_trajectory_catalogue_client.api.ensembles import (
        create_ensemble, get_ensemble, get_figure, list_members)
    from fragment_trajectory_catalogue_client.api.fragments import (
        create_fragment, delete_fragment, get_fragment, upload_fragment)
    from fragment_trajectory_catalogue_client.models import (
        AeroDatabaseCreate, CreateFragmentBody, EnsembleCreate, ErrorBody, UploadFragmentBody,
        UploadFragmentBodyLengthUnit)
    from fragment_trajectory_catalogue_client.types import File

    base, key, mesh = sys.argv[1:4]
    out = {}
    anon = Client(base_url=base)
    denied = upload_fragment.sync_detailed(client=anon, body=UploadFragmentBody(
        mesh=File(payload=open(mesh, "rb"), file_name="f.stl"),
        length_unit=UploadFragmentBodyLengthUnit.MM, density_kg_m3=7850.0))
    out["anonymous_status"] = denied.status_code.value
    out["anonymous_error"] = denied.parsed.error.code if isinstance(denied.parsed, ErrorBody) else None

    c = AuthenticatedClient(base_url=base, token=key, prefix="", auth_header_name="X-API-Key", timeout=60)
    # a unit slip (the mm mesh sent as metres) is refused with the field named; the override passes
    slip = upload_fragment.sync_detailed(client=c, body=UploadFragmentBody(
        mesh=File(payload=open(mesh, "rb"), file_name="rod-15mm.stl"),
        length_unit=UploadFragmentBodyLengthUnit.M, density_kg_m3=7850.0))
    out["slip"] = [slip.status_code.value, slip.parsed.error.field]
    huge = upload_fragment.sync(client=c, body=UploadFragmentBody(
        mesh=File(payload=open(mesh, "rb"), file_name="rod-15mm.stl"),
        length_unit=UploadFragmentBodyLengthUnit.M, density_kg_m3=7850.0, allow_implausible=True))
    out["huge_kg"] = huge.mass_kg
    out["huge_deleted"] = delete_fragment.sync_detailed(huge.id, client=c).status_code.value

    r = upload_fragment.sync_detailed(client=c, body=UploadFragmentBody(
        mesh=File(payload=open(mesh, "rb"), file_name="rod-15mm.stl"),
        length_unit=UploadFragmentBodyLengthUnit.MM, density_kg_m3=7850.0, name="generated",
        material="steel", tags="generated,rod"))
    out["fragment_status"] = r.status_code.value
    frag = r.parsed
    out["mass_kg"] = frag.mass_kg
    out["fragment_name"] = get_fragment.sync(frag.id, client=c).name
    out["fragment_tags"] = list(frag.tags)

    by_mass = create_fragment.sync_detailed(client=c, body=CreateFragmentBody.from_dict({
        "name": "generated-by-mass", "mass_kg": 0.02, "characteristic_length_m": 0.03,
        "inertia_kg_m2": [[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]]}))
    out["by_mass"] = [by_mass.status_code.value, by_mass.parsed.source]

    table = create_aero_database.sync(frag.id, client=c, body=AeroDatabaseCreate.from_dict(
        {"mach": [3.0], "step_deg": 30.0}))
    t0 = time.monotonic()
    while table.status not in ("ready", "failed") and time.monotonic() - t0 < 120:
        time.sleep(0.3)
        table = get_aero_database.sync(frag.id, table.id, client=c)
    out["table_status"] = table.status

    body = EnsembleCreate.from_dict({
        "fragment_id": frag.id, "aero_database_id": table.id, "n": 6, "seed": 2,
        "stop": {"horizontal_speed_m_s": 1500.0}, "output": {"drift_stations_m": [5.0]},
        "integrator": {"method": "rk4", "dt_s": 1e-5}})
    # the tree's sections are generated classes with typed attributes, not free-form dicts
    out["tree_types"] = [type(body.stop).__name__, type(body.output).__name__, type(body.integrator).__name__]
    out["stop_speed"] = body.stop.horizontal_speed_m_s
    out["stations"] = list(body.output.drift_stations_m)
    out["method"] = str(getattr(body.integrator.method, "value", body.integrator.method))
    ens = create_ensemble.sync(client=c, body=body)
    t0 = time.monotonic()
    while ens.status not in ("done", "failed") and time.monotonic() - t0 < 120:
        time.sleep(0.3)
        ens = get_ensemble.sync(ens.id, client=c)
    out["ensemble_status"], out["n_done"] = ens.status, ens.n_done
    members = list_members.sync(ens.id, client=c, limit=50)
    out["members"] = [m.member_index for m in members.data]
    out["distance_m"] = [m.distance_m for m in members.data]
    png = get_figure.sync(ens.id, "distance_histogram", client=c)
    data = png.payload.read()
    out["png_signature"] = data[:8].hex()
    out["png_bytes"] = len(data)
    missing = get_figure.sync_detailed(ens.id, "no_such_figure", client=c)
    out["missing_figure"] = [missing.status_code.value, missing.parsed.error.code]

    # a hazard study (issue 24): the isotropic validation source, typed sections, read back
    from fragment_trajectory_catalogue_client.api.hazard import (
        create_hazard_study, get_hazard_map, get_hazard_study, get_hazard_summary)
    from fragment_trajectory_catalogue_client.models import HazardStudyCreate
    hz = HazardStudyCreate.from_dict({
        "source": {"kind": "isotropic", "n_fragments": 5000.0, "mass_kg": 0.01, "speed_m_s": 1000.0},
        "aero": {"kind": "none"},
        "flight": {"gravity": False, "ground": False, "step": "fixed", "dt_s": 2e-3},
        "ensemble": {"n": 400, "seed": 3}, "grid": {"r_min_m": 20.0, "r_max_m": 400.0, "sectors": 4},
        "output": {"bootstrap": 20}})
    out["hazard_types"] = [type(hz.source).__name__, type(hz.grid).__name__]
    study = create_hazard_study.sync(client=c, body=hz)
    t0 = time.monotonic()
    while study.status not in ("done", "failed") and time.monotonic() - t0 < 180:
        time.sleep(0.5)
        study = get_hazard_study.sync(study.id, client=c)
    out["hazard_status"], out["hazard_n_done"] = study.status, study.n_done
    summary = get_hazard_summary.sync(study.id, client=c)
    out["hazard_hfd_m"] = summary.hfd_m.to_dict()["value"]
    out["hazard_n_fragments"] = summary.source.to_dict()["n_fragments"]
    nc = get_hazard_map.sync(study.id, client=c)
    out["hazard_nc_signature"] = nc.payload.read()[:8].hex()
    print(json.dumps(out))
    """
)


@pytest.fixture
def server(embedded):
    return embedded  # the shared embedded server of tests/client/conftest.py


def test_generated_client_builds_installs_and_works(server, tmp_path):
    generator = shutil.which("openapi-python-client", path=str(REPO / ".venv" / "bin")) or shutil.which(
        "openapi-python-client"
    )
    if generator is None:
        msg = "openapi-python-client is not installed (pip install -e '.[dev]')"
        if on_ci():
            pytest.fail("CI=true: " + msg)
        pytest.skip(msg)
    spec = tmp_path / "openapi.json"
    spec.write_text(httpx.get(server.url + "/openapi.json").text)
    (tmp_path / "config.yaml").write_text(GENERATOR_CONFIG)
    gen = subprocess.run(
        [
            generator,
            "generate",
            "--path",
            str(spec),
            "--output-path",
            str(tmp_path / "gen"),
            "--meta",
            "setup",
            "--config",
            str(tmp_path / "config.yaml"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert gen.returncode == 0, gen.stdout + gen.stderr
    assert "Warning" not in gen.stdout, f"the generator dropped parts of the API:\n{gen.stdout}"
    # used exactly as generated: every generated module must at least import (a name used without
    # its import, as generator bug #1451 emitted for an operation with two body content types,
    # fails here with the module named, before the workflow)
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    pip = subprocess.run(
        [
            str(venv / "bin" / "pip"),
            "install",
            "--quiet",
            "--disable-pip-version-check",
            str(tmp_path / "gen"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert pip.returncode == 0, f"the generated client does not install:\n{pip.stdout}\n{pip.stderr}"
    imported = subprocess.run(
        [str(venv / "bin" / "python"), "-c", IMPORT_ALL], capture_output=True, text=True, timeout=120
    )
    assert imported.returncode == 0, f"a generated module does not import as generated:\n{imported.stderr}"
    assert int(imported.stdout.split()[-1]) > 30, imported.stdout
    mesh = REPO / "examples" / "manifest" / "meshes" / "rod-15mm.stl"
    run = subprocess.run(
        [str(venv / "bin" / "python"), "-c", WORKFLOW, server.url, server.key, str(mesh)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    out = json.loads(run.stdout.strip().splitlines()[-1])
    assert out["anonymous_status"] == 401 and out["anonymous_error"] == "unauthorized", out
    assert out["slip"] == [422, "length_unit"] and out["huge_deleted"] == 204, out
    assert out["huge_kg"] > 1e3 * out["mass_kg"], out  # what was asked: coordinates read as metres
    assert out["fragment_status"] == 201 and out["fragment_name"] == "generated", out
    assert out["fragment_tags"] == ["generated", "rod"], out
    assert out["by_mass"] == [201, "mass_properties"], out
    assert out["table_status"] == "ready" and out["ensemble_status"] == "done" and out["n_done"] == 6, out
    assert out["members"] == list(range(6)) and all(d > 0 for d in out["distance_m"]), out
    assert out["stop_speed"] == 1500.0 and out["stations"] == [5.0] and out["method"] == "rk4", out
    assert not any(t.endswith("AdditionalProperties") or t == "dict" for t in out["tree_types"]), out
    assert out["png_signature"] == "89504e470d0a1a0a" and out["png_bytes"] > 5000, out
    assert out["missing_figure"] == [404, "not_found"], out
    assert out["hazard_types"] == ["HazardSource", "HazardGrid"], out
    assert out["hazard_status"] == "done" and out["hazard_n_done"] == 400, out
    # the isotropic source's exact distance: sqrt(N0 / (4 pi q)), q = 1 / 55.742 m^2 -> 149 m;
    # within the grid's 10 % ring width
    assert out["hazard_n_fragments"] == 5000.0, out
    assert abs(out["hazard_hfd_m"] / (5000.0 * 55.742 / (4 * 3.141592653589793)) ** 0.5 - 1) < 0.1, out
    assert out["hazard_nc_signature"] == "894844460d0a1a0a", out  # HDF5 (netCDF-4)
