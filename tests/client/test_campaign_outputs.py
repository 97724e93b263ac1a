"""A campaign against a real catalogue (the embedded server on SQLite and the app on PostgreSQL,
tests/client/conftest.py), through the ``fragcat`` command (issue 25):

* item 2: flights outside the table's Mach range are said by ``submit``, ``status`` and ``fetch``
  (human and ``--json``), counted in ``statistics.csv`` and captioned under the cross-fragment
  figures;
* item 4: ``drift.csv`` gives every station's mean, median, p95 and max drift with the members that
  reached it;
* item 7: angular speeds in deg/s in ``statistics.csv`` and the query export;
* item 3: the scenario beside every ranked number, a ranking of mixed scenarios flagged, and
  ``--scenario KEY`` (the API's ``scenario``) ranking like with like;
* item 10: a hostile manifest name (formula, ``../``, an ANSI escape) writes nothing outside
  ``--out``, reaches no CSV as a formula and no terminal raw.
"""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import uuid

from services.api import batch
from services.client import CatalogueClient
from tests.client.embedded import FRAGCAT, REPO, env

MESHES = REPO / "examples" / "manifest" / "meshes"
#: a table at Mach 3 and 4, flights from 2.5 km/s (Mach 7.2 at 298 K): every member is clamped
TEMPLATE = """
[aero]
method = "newtonian"
mach = [3.0, 4.0]
step_deg = 45.0

[initial]
velocity_m_s = [2500.0, 0.0, 0.0]

[stop]
horizontal_speed_m_s = 1500.0
time_s = 1.0

[ensemble]
n = 4
seed = 3

[analyses]
orientation = true
drift_stations_m = [5.0, 10.0]

[output]
history_every = 40
"""
EVIL = "=HYPERLINK(1)/../../../outside\x1b[31mred"


def _fragcat(args, cwd, timeout=600):
    import subprocess

    return subprocess.run(FRAGCAT + args, cwd=cwd, env=env(), capture_output=True, text=True, timeout=timeout)


def _files(root):
    return {p for p in root.rglob("*") if p.is_file()}


def test_warnings_scenarios_drift_and_names_reach_every_output(catalogue, tmp_path):
    tag = "cw" + uuid.uuid4().hex[:8]
    density = f"{7800 + (uuid.uuid4().int % 90):.0f}"  # a fragment of its own (not deduplicated)
    (tmp_path / "meshes").mkdir()
    for n in ("rod-15mm", "chunky-20mm", "plate-15mm"):
        shutil.copy(MESHES / f"{n}.stl", tmp_path / "meshes")
    rows = [
        {"name": "rod", "mesh": "meshes/rod-15mm.stl", "speed_m_s": ""},
        {"name": EVIL, "mesh": "meshes/chunky-20mm.stl", "speed_m_s": ""},
        {"name": "slow", "mesh": "meshes/plate-15mm.stl", "speed_m_s": "2000"},  # another scenario
    ]
    manifest = tmp_path / "campaign" / "manifest.csv"
    manifest.parent.mkdir()
    with open(manifest, "w", newline="", encoding="utf-8") as fh:
        fields = ["name", "mesh", "length_unit", "density_kg_m3", "tags", "speed_m_s"]
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            common = {"length_unit": "mm", "density_kg_m3": density, "tags": tag}
            w.writerow({**r, "mesh": "../" + r["mesh"], **common})
    (tmp_path / "study.toml").write_text(TEMPLATE)
    api = ["--api", catalogue.url, "--key", catalogue.key]
    names = [r["name"] for r in rows]

    r = _fragcat(["submit", str(manifest), *api, "--template", "study.toml", "--wait", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    kinds = {(w["name"], w["kind"]) for w in report["warnings"]}
    for n in names:  # said before the flight, and counted after it
        assert (n, "flight_outside_table_mach") in kinds and (n, "mach_clamped") in kinds, kinds
    assert "\x1b" not in r.stderr, r.stderr

    r = _fragcat(["submit", str(manifest), *api, "--template", "study.toml"], tmp_path)  # idempotent, human
    assert r.returncode == 0, r.stderr
    clamped = [line for line in r.stderr.splitlines() if "mach_clamped" in line]
    assert len(clamped) == 3 and "\x1b" not in r.stderr and "\\x1b[31mred" in r.stderr, r.stderr

    r = _fragcat(["status", str(manifest), *api, "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    status = json.loads(r.stdout)
    assert [s["name"] for s in status] == names and {s["status"] for s in status} == {"done"}
    for s in status:
        assert "mach_clamped" in s["warning_kinds"], s
        (w,) = [w for w in s["warnings"] if w["kind"] == "mach_clamped"]
        assert w["count"] == s["n_done"] == 4 and "Mach range" in w["message"]
    r = _fragcat(["status", str(manifest), *api], tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("mach_clamped") >= 6 and "Mach range" in r.stdout, r.stdout  # column + message
    assert "\x1b" not in r.stdout and "\\x1b[31mred" in r.stdout, r.stdout

    out = tmp_path / "out"
    before = _files(tmp_path)
    r = _fragcat(["fetch", str(manifest), *api, "--out", str(out), "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    fetched = json.loads(r.stdout)
    assert {w["name"] for w in fetched["warnings"] if w["kind"] == "mach_clamped"} == set(names)
    assert fetched["mixed_scenarios"] and len(fetched["scenarios"]) == 2, fetched
    new = _files(tmp_path) - before
    assert new and all(p.resolve().is_relative_to(out.resolve()) for p in new), sorted(map(str, new))
    assert not list(tmp_path.rglob("*outside*")) or all(
        p.resolve().is_relative_to(out.resolve()) for p in tmp_path.rglob("*outside*")
    )
    assert (out / "members" / f"{batch.safe_stem(EVIL)}.parquet").is_file()

    with open(out / "statistics.csv", encoding="utf-8") as fh:
        stats = list(csv.DictReader(fh))
    assert [s["name"] for s in stats] == ["rod", "'" + EVIL, "slow"]  # a formula is not a formula
    with CatalogueClient(catalogue.url, catalogue.key, progress=False) as cat:
        ens = {s["name"]: cat.get_ensemble(int(s["ensemble_id"])) for s in stats}
    for s in stats:
        assert int(s["members_outside_mach_range"]) == int(s["n_done"]) == 4, s
        assert int(s["mach_clamped_evaluations"]) > 0 and int(s["warnings"]) >= 1
        assert "mach_clamped" in s["warning_kinds"].split(";") and "Mach range" in s["warning_messages"]
        e = ens[s["name"]]
        deg_s = math.degrees(e.final_angular_speed_p50_rad_s)
        assert math.isclose(float(s["final_angular_speed_p50_deg_s"]), deg_s, rel_tol=1e-9), s
        assert not any(c.endswith("_rad_s") for c in s), "one unit per quantity: deg/s"
        assert int(s["drift_n_reached"]) > 0 and s["scenario_key"].startswith("sc-")
    assert {s["launch_speed_m_s"] for s in stats} == {"2500.0", "2000.0"}
    assert stats[0]["scenario_key"] == stats[1]["scenario_key"] != stats[2]["scenario_key"]
    assert stats[0]["stop_condition"] == "horizontal_speed_m_s=1500, time_s=1"
    assert stats[0]["environment"].startswith("constant atmosphere 298 K")

    with open(out / "drift.csv", encoding="utf-8") as fh:
        drift = list(csv.DictReader(fh))
    assert [(d["name"], float(d["station_m"])) for d in drift] == [
        (n, x) for n in ["rod", "'" + EVIL, "slow"] for x in (5.0, 10.0)
    ]
    for d in drift:
        e = ens[d["name"]]
        (st,) = [x for x in e.summary["lateral_drift"] if x["x_m"] == float(d["station_m"])]
        assert int(d["n_reached"]) == st["n_reached"] and int(d["n_members"]) == 4
        if st["n_reached"]:
            for k in ("mean", "median", "p95", "max"):
                assert math.isclose(float(d[f"drift_{k}_m"]), st["drift_m"][k], rel_tol=1e-12), (k, d)
            assert float(d["drift_median_m"]) <= float(d["drift_max_m"])

    captions = (out / "figures" / "catalogue" / "captions.txt").read_text()
    assert "warning mach_clamped: 3 of 3 fragment(s), 12 member(s)" in captions, captions
    assert "MIXED SCENARIOS (2)" in captions, captions
    from PIL import Image

    png = Image.open(out / "figures" / "catalogue" / "distance_vs_length.png")
    assert "mach_clamped" in png.info.get("Description", ""), png.info

    r = _fragcat(["fetch", str(manifest), *api, "--out", str(out)], tmp_path)  # human
    assert r.returncode == 0, r.stderr
    assert sum("mach_clamped" in line for line in r.stderr.splitlines()) == 3, r.stderr
    assert "mixes 2 scenarios" in r.stderr and "\x1b" not in r.stderr, r.stderr

    # the ranking: the scenario beside every number, mixed scenarios flagged, --scenario like with like
    r = _fragcat(["query", *api, "--tag", tag, "--sort=-distance_p95_m"], tmp_path)
    assert r.returncode == 0, r.stderr
    ranked = list(csv.DictReader(io.StringIO(r.stdout)))
    assert len(ranked) == 3 and all(x["scenario_key"] and x["scenario"] for x in ranked)
    assert {x["name"] for x in ranked} == {"rod", "slow", "'" + EVIL}
    assert "mixes 2 scenarios" in r.stderr and "mach_clamped: 3" in r.stderr, r.stderr
    assert all(int(x["members_outside_mach_range"]) == 4 for x in ranked)
    key = stats[0]["scenario_key"]
    r = _fragcat(["query", *api, "--tag", tag, "--scenario", key, "--format", "json"], tmp_path)
    assert r.returncode == 0, r.stderr
    same = json.loads(r.stdout)
    assert sorted(x["name"] for x in same) == sorted(["rod", EVIL])
    assert {x["scenario_key"] for x in same} == {key}
    assert "mixes" not in r.stderr, r.stderr
    with CatalogueClient(catalogue.url, catalogue.key, progress=False) as cat:
        assert cat.catalogue(tag=tag, scenario=key).count == 2
        assert cat.catalogue(tag=tag, scenario=stats[2]["scenario_key"]).count == 1
        assert cat.catalogue(tag=tag, scenario="sc-000000000000").count == 0
