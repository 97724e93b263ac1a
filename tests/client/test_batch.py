"""``fragcat submit | status | fetch | query`` against a real embedded server: the whole manifest
is validated first and every bad row reported (exit 2, nothing sent); an interrupted submission
(killed twice, at different stages) resumes and creates nothing twice; status, fetch and query
give the results."""

from __future__ import annotations

import csv
import json
import shutil
import signal
import subprocess
import time

import pytest

from services.api import batch
from services.client import CatalogueClient
from tests.client.embedded import FRAGCAT, REPO, env

MESHES = REPO / "examples" / "manifest" / "meshes"
TEMPLATE = """
[aero]
method = "newtonian"
mach = [3.0]
step_deg = 45.0

[initial]
velocity_m_s = [2500.0, 0.0, 0.0]

[stop]
horizontal_speed_m_s = 1500.0
time_s = 1.0

[ensemble]
n = 4
seed = 2

[analyses]
orientation = true
drift_stations_m = [5.0, 10.0]

[output]
history_every = 40
"""


@pytest.fixture
def server(embedded):
    return embedded  # the shared embedded server of tests/client/conftest.py


def _manifest(dirpath, rows: list[dict], fields=None) -> str:
    fields = fields or [
        "name",
        "mesh",
        "length_unit",
        "material",
        "density_kg_m3",
        "tags",
        "n",
        "speed_m_s",
        "stop",
    ]
    path = dirpath / "manifest.csv"
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return str(path)


def _fragcat(args, cwd, timeout=300):
    return subprocess.run(FRAGCAT + args, cwd=cwd, env=env(), capture_output=True, text=True, timeout=timeout)


def _count(server):
    with CatalogueClient(server.url, server.key, progress=False) as cat:
        frags = list(cat.iter_fragments())
        tables = sum(cat.list_aero_databases(f.id).count for f in frags)
        return len(frags), tables, cat.list_ensembles().count


def test_every_bad_row_is_reported_and_nothing_is_sent(server, tmp_path):
    import trimesh

    before = _count(server)

    (tmp_path / "m").mkdir()
    shutil.copy(MESHES / "rod-15mm.stl", tmp_path / "m" / "good.stl")
    (tmp_path / "m" / "garbage.stl").write_bytes(b"solid nonsense\nthis is not an STL file\n")
    box = trimesh.creation.box((10.0, 8.0, 6.0))
    open_box = trimesh.Trimesh(box.vertices, box.faces[:-2], process=False)  # two faces missing: not closed
    open_box.export(tmp_path / "m" / "open.stl")
    rows = [
        {"name": "good", "mesh": "m/good.stl", "length_unit": "mm", "density_kg_m3": "7777"},  # line 2
        {"name": "missing", "mesh": "m/nope.stl", "length_unit": "mm", "material": "steel"},  # 3
        {"name": "unit", "mesh": "m/good.stl", "length_unit": "furlong", "density_kg_m3": "7850"},  # 4
        {"name": "garbage", "mesh": "m/garbage.stl", "length_unit": "mm", "density_kg_m3": "7850"},  # 5
        {"name": "open", "mesh": "m/open.stl", "length_unit": "mm", "density_kg_m3": "7850"},  # 6
        {"name": "density", "mesh": "m/good.stl", "length_unit": "mm", "density_kg_m3": "-3"},  # 7
        {"name": "unobtainium", "mesh": "m/good.stl", "length_unit": "mm", "material": "unobtainium"},  # 8
        {"name": "good", "mesh": "m/good.stl", "length_unit": "cm", "material": "steel"},  # 9 duplicate
        {"name": "n", "mesh": "m/good.stl", "length_unit": "mm", "material": "steel", "n": "many"},  # 10
        {
            "name": "stop",
            "mesh": "m/good.stl",
            "length_unit": "in",
            "material": "steel",
            "stop": "range=3",
        },  # 11
    ]
    manifest = _manifest(tmp_path, rows)
    (tmp_path / "study.toml").write_text(TEMPLATE)
    r = _fragcat(
        ["submit", manifest, "--api", server.url, "--key", server.key, "--template", "study.toml"], tmp_path
    )
    assert r.returncode == 2, r.stdout + r.stderr
    problems = [line for line in r.stderr.splitlines() if line.startswith(manifest)]
    where = {tuple(p[len(manifest) + 1 :].split(": ", 2)[:2]) for p in problems}
    assert where == {
        ("3", "mesh"),
        ("4", "length_unit"),
        ("5", "mesh"),
        ("6", "mesh"),
        ("7", "density_kg_m3"),
        ("8", "density_kg_m3"),
        ("9", "name"),
        ("10", "n"),
        ("11", "stop"),
    }, r.stderr
    text = r.stderr
    assert "no such file" in text and "furlong" in text and "duplicate of row 2" in text, text
    assert "unobtainium" in text and "nothing submitted" in text, text
    assert _count(server) == before, "validation failed: nothing may reach the server"

    # a mass-properties row cannot get a Newtonian table: named, not sent
    mass_rows = [{"name": "by-mass", "mass_kg": "0.02", "inertia_kg_m2": "2e-6 3e-6 4e-6"}]
    (tmp_path / "mass").mkdir()
    bad_mass = _manifest(tmp_path / "mass", mass_rows, ["name", "mass_kg", "inertia_kg_m2"])
    template = batch.parse_template(__import__("tomllib").loads(TEMPLATE))
    good, probs = batch.read_manifest(bad_mass, template)
    assert not good and [(p.row, p.column) for p in probs] == [(2, "mesh")] and "no shape" in probs[0].reason

    # --skip-bad-rows submits the good row only
    r = _fragcat(
        [
            "submit",
            manifest,
            "--api",
            server.url,
            "--key",
            server.key,
            "--template",
            "study.toml",
            "--skip-bad-rows",
            "--json",
        ],
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert list(report["rows"]) == ["good"] and len(report["problems"]) == 9
    after = _count(server)
    assert tuple(a - b for a, b in zip(after, before, strict=True)) == (1, 1, 1), (before, after)


def _run_until(args, cwd, marker: str, timeout_s=120) -> str:
    """Start ``fragcat`` and SIGKILL it as soon as ``marker`` appears on its stderr."""
    proc = subprocess.Popen(
        FRAGCAT + args, cwd=cwd, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    seen = []
    t0 = time.monotonic()
    try:
        for line in proc.stderr:
            seen.append(line)
            if marker in line:
                proc.send_signal(signal.SIGKILL)
                break
            assert time.monotonic() - t0 < timeout_s, "".join(seen)
        else:
            raise AssertionError(f"{marker!r} never appeared (exit {proc.wait()}):\n{''.join(seen)}")
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL, "".join(seen)
    return "".join(seen)


def test_interrupted_submission_resumes_without_duplicates(server, tmp_path):
    before = _count(server)
    names = ["chunky-20mm", "plate-20mm", "rod-30mm"]
    (tmp_path / "meshes").mkdir()
    for n in names:
        shutil.copy(MESHES / f"{n}.stl", tmp_path / "meshes")
    rows = [
        {"name": n, "mesh": f"meshes/{n}.stl", "length_unit": "mm", "material": "steel", "tags": "resume"}
        for n in names
    ]
    rows[1]["n"] = "6"
    manifest = _manifest(tmp_path, rows)
    (tmp_path / "study.toml").write_text(TEMPLATE)
    args = ["submit", manifest, "--api", server.url, "--key", server.key, "--template", "study.toml"]
    log = _run_until(args, tmp_path, "fragments: 2/3")  # killed while uploading
    assert "validate" in log
    mid = _count(server)
    assert mid[0] - before[0] in (2, 3) and mid[2] == before[2], (before, mid)  # the 3rd may be in flight
    _run_until(args, tmp_path, "ensembles: 2/3")  # killed again, half the ensembles submitted
    r = _fragcat(args + ["--wait"], tmp_path)
    assert r.returncode == 0, r.stderr
    after = _count(server)
    assert (after[0] - before[0], after[1] - before[1], after[2] - before[2]) == (3, 3, 3), (before, after)

    r = _fragcat(["status", manifest, "--api", server.url, "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    status = json.loads(r.stdout)
    assert [s["name"] for s in status] == names and {s["status"] for s in status} == {"done"}
    assert [s["n_done"] for s in status] == [4, 6, 4] and {s["table_status"] for s in status} == {"ready"}

    out = tmp_path / "results"
    r = _fragcat(["fetch", manifest, "--api", server.url, "--out", str(out), "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    with open(out / "statistics.csv") as fh:
        stats = list(csv.DictReader(fh))
    assert [s["name"] for s in stats] == names and all(float(s["distance_p50_m"]) > 0 for s in stats)
    for n in names:
        assert (out / "members" / f"{n}.parquet").stat().st_size > 0
        figs = sorted(p.name for p in (out / "figures" / n).glob("*.png"))
        assert figs == sorted(f"{f}.png" for f in batch.FIGURES), (n, figs)
    cat_figs = sorted(p.name for p in (out / "figures" / "catalogue").glob("*.png"))
    assert cat_figs == sorted(f"{f}.png" for f in __import__("services.api.query").api.query.FIGURES), (
        cat_figs
    )

    # the catalogue query over the same fragments: filtered by tag, sorted, exported
    r = _fragcat(
        ["query", "--api", server.url, "--tag", "resume", "--sort=-distance_p50_m", "--format", "json"],
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout)
    assert sorted(x["name"] for x in rows) == sorted(names)
    p50 = [x["distance_p50_m"] for x in rows]
    assert p50 == sorted(p50, reverse=True)
    r = _fragcat(
        [
            "query",
            "--api",
            server.url,
            "--tag",
            "resume",
            "--format",
            "parquet",
            "--out",
            str(tmp_path / "q.parquet"),
        ],
        tmp_path,
    )
    assert r.returncode == 0, r.stderr
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "q.parquet")
    assert table.num_rows == 3 and "drift_p95_m" in table.schema.names


def test_bad_key_or_unreachable_server_is_one_line(server, tmp_path):
    shutil.copy(MESHES / "rod-15mm.stl", tmp_path / "r.stl")
    manifest = _manifest(
        tmp_path, [{"name": "r", "mesh": "r.stl", "length_unit": "mm", "density_kg_m3": "7001"}]
    )
    (tmp_path / "study.toml").write_text(TEMPLATE)
    before = _count(server)
    r = _fragcat(
        ["submit", manifest, "--api", server.url, "--key", "fc_wrong", "--template", "study.toml"], tmp_path
    )
    assert r.returncode == 2 and "401 unauthorized" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert _count(server) == before
    dead = "http://127.0.0.1:9"
    r = _fragcat(["query", "--api", dead], tmp_path)
    assert r.returncode == 2 and "cannot reach the catalogue" in r.stderr and "Traceback" not in r.stderr, (
        r.stderr
    )


def test_manifest_overrides_are_tree_paths_checked_by_the_codec():
    """The per-row columns override fields of the template's ensemble tree (``n`` -> ``n``,
    ``speed_m_s`` -> ``initial.velocity_m_s``, ``stop`` -> ``stop.*``); a value the codec refuses is
    a problem naming the file, the row and the manifest column, before anything is sent."""
    template = batch.parse_template(__import__("tomllib").loads(TEMPLATE))
    assert all("sampling" not in e and "options" not in e for e in template.ensembles)
    row = batch.Row(line=7, name="r", n=4, speed_m_s=2000.0, stop={"time_s": 1.5})
    table_id = None if template.table is None else 9
    (body,) = batch.ensemble_bodies(template, row, fragment_id=3, table_id=table_id)
    assert body["n"] == 4 and body["stop"]["time_s"] == 1.5
    v = body["initial"]["velocity_m_s"]
    assert abs(sum(x * x for x in v) ** 0.5 - 2000.0) < 1e-9
    assert batch.check_overrides(template, row, "m.csv") == []
    bad = batch.Row(line=7, name="r", stop={"time_s": -1.0, "ground": True})
    (p,) = batch.check_overrides(template, bad, "m.csv")
    assert (p.file, p.row, p.column) == ("m.csv", 7, "stop") and "stop.time_s" in p.reason, p
    assert batch.column_of("initial.velocity_m_s[0]") == "speed_m_s" and batch.column_of("n") == "n"
