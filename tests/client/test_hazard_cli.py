"""``fragcat hazard submit | status | extend | fetch`` and the Python client's hazard methods
against the embedded server (``fragcat serve``, SQLite, a local process pool): the files fetched
are the files ``fragmodel hazard`` writes for the same TOML, with the same hazard.json."""

from __future__ import annotations

import json

import pytest

from tests.client.test_batch import _fragcat
from tests.hazard.helpers import comparable, library_json

#: the isotropic validation source: straight lines in vacuum, exact answer, seconds to fly
TOML = """\
[source]
kind = "isotropic"
n_fragments = 5000.0
mass_kg = 0.01
speed_m_s = 1000.0

[aero]
kind = "none"

[flight]
gravity = false
ground = false
step = "fixed"
dt_s = 2e-3

[ensemble]
n = 300
seed = 4

[grid]
r_min_m = 20.0
r_max_m = 400.0
sectors = 4

[output]
bootstrap = 20
"""


def test_submit_wait_fetch_gives_the_files_of_fragmodel_hazard(embedded, tmp_path):
    import tomllib

    cfg = tmp_path / "iso.toml"
    cfg.write_text(TOML)
    args = ["--api", embedded.url, "--key", embedded.key]
    r = _fragcat(["hazard", "submit", str(cfg), *args, "--wait", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    study = json.loads(r.stdout)
    assert study["status"] == "done" and study["n_done"] == 300, study
    again = _fragcat(["hazard", "submit", str(cfg), *args, "--json"], tmp_path)
    assert json.loads(again.stdout)["id"] == study["id"], "the same file is the same study"
    status = _fragcat(["hazard", "status", str(study["id"]), *args], tmp_path)
    assert status.returncode == 0 and "HFD (hazardous fragment distance) of 300 members" in status.stdout
    out = tmp_path / "fetched"
    f = _fragcat(["hazard", "fetch", str(study["id"]), "--out", str(out), *args, "--json"], tmp_path)
    assert f.returncode == 0, f.stderr
    local = tmp_path / "local"
    expect = library_json(tomllib.loads(TOML), local)
    got = json.loads((out / "hazard.json").read_text())
    assert comparable(got) == comparable(expect)
    assert set(got["outputs"].values()) <= {p.name for p in out.iterdir()}
    assert {"hazard.json", "hazard.nc", "members.parquet", "crossings.parquet", "report.html"} <= {
        p.name for p in out.iterdir()
    }
    assert (out / "members.parquet").stat().st_size > 0


def test_client_creates_waits_and_reads_the_map(embedded, tmp_path):
    import tomllib

    pytest.importorskip("xarray")
    from services.client import CatalogueClient
    from services.client.errors import ApiError

    tree = tomllib.loads(TOML)
    with CatalogueClient(embedded.url, embedded.key, progress=False) as cat:
        study = cat.wait_hazard_study(cat.create_hazard_study(tree, n=200, seed=8), timeout_s=240)
        summary = cat.hazard_summary(study.id)
        ds = cat.hazard_map(study.id)
        # the isotropic source's exact in-flight density N0 / (4 pi R^2), within the Poisson
        # scatter of 200 members over 4 sectors (a cell holds ~10-50 members: 40 % at 2 sigma)
        import numpy as np

        r = ds["range_m"].values
        q = ds["inflight_density_m2"].values.mean(axis=1)
        exact = 5000.0 / (4 * np.pi * r**2)
        assert np.all(np.abs(q / exact - 1) < 0.4), q / exact
        assert ds["inflight_density_m2"].attrs["units"]
        assert summary["n_members"] == 200 and summary["seed"] == 8
        with pytest.raises(ApiError) as bad:
            cat.create_hazard_study({**tree, "source": {**tree["source"], "speed_m_s": -1.0}})
        assert bad.value.status == 422 and "source.speed_m_s" in bad.value.message
        bigger = cat.wait_hazard_study(cat.extend_hazard_study(study.id, 200), timeout_s=240)
        assert bigger.summary_n == 400 and cat.hazard_summary(study.id)["n_members"] == 400


def test_a_mesh_shape_in_the_toml_is_uploaded_as_a_catalogue_fragment(embedded, tmp_path):
    import shutil

    from fragmodel.geometry import example_fragment_path
    from fragmodel.geometry.fragment import EXAMPLE_FRAGMENT_LENGTH_UNIT
    from services.client import CatalogueClient

    shutil.copy(example_fragment_path(), tmp_path / "chunk.stl")
    toml = TOML.replace("[aero]", f'[[shapes]]\nkind = "mesh"\nmesh = "chunk.stl"\n'
                        f'length_unit = "{EXAMPLE_FRAGMENT_LENGTH_UNIT}"\n\n[aero]')
    (tmp_path / "mesh.toml").write_text(toml)
    with CatalogueClient(embedded.url, embedded.key, progress=False) as cat:
        study = cat.wait_hazard_study(cat.create_hazard_study(tmp_path / "mesh.toml", n=50), timeout_s=240)
        shape = study.spec["shapes"][0]
        assert shape["kind"] == "catalogue" and shape["name"] == "chunk"
        frag = cat.get_fragment(shape["fragment_id"])
        assert frag.name == "chunk" and study.shapes[0]["mass_kg"] == pytest.approx(frag.mass_kg, rel=1e-12)
        assert cat.hazard_summary(study.id)["members_by_shape"] == {"chunk": 50}


def test_status_lines_escape_control_characters(capsys):
    """Issue 25, item 10: a study's error and warnings carry the user's shape names; an ANSI escape
    in one must not reach the terminal raw."""
    from types import SimpleNamespace

    from services.api.hazard_cli import _report

    class Summary:
        def hazard_summary(self, study_id):
            return {"hfd_m": {"value": 12.0}, "warnings": ["shape '\x1b[2Jevil' flew outside its table"]}

    study = SimpleNamespace(id=7, status="failed", n_done=3, n_requested=5, summary_n=3,
                            error="shape 'x\x1b[31m' \r failed")
    assert _report(Summary(), study, SimpleNamespace(json=False)) == 1
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\r" not in out
    assert "\\x1b[31m" in out and "\\x1b[2Jevil" in out
