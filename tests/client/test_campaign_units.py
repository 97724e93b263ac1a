"""The campaign's inputs and writers without a server (issue 25): one materials table, unit slips
refused row by row with an explicit override, the bundled examples flying inside their tables,
the scenario key, CSV cells safe from formula injection, names safe as file names and on a
terminal."""

from __future__ import annotations

import csv
import json
import math
import shutil
import tomllib

import pytest

from fragmodel.geometry import plausibility
from services.api import batch, query
from services.catalog.scenarios import describe, scenario_key
from tests.client.embedded import REPO

EXAMPLES = REPO / "examples" / "manifest"
TEMPLATE = """
[aero]
method = "newtonian"
mach = [2.0, 8.0]
step_deg = 45.0

[initial]
velocity_m_s = [2500.0, 0.0, 0.0]

[stop]
horizontal_speed_m_s = 1500.0
time_s = 1.0

[ensemble]
n = 4
seed = 1
"""


def _manifest(path, rows, fields):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    return path


def test_one_materials_table_steel_7800():
    """item 7: batch's MATERIALS is the library's table (steel 7800, the report's), not its own
    copy (7850 before)."""
    assert batch.MATERIALS is plausibility.MATERIALS
    assert batch.MATERIALS["steel"] == 7800.0
    template = batch.parse_template(tomllib.loads(TEMPLATE))
    rows, problems = batch.read_manifest(EXAMPLES / "manifest.csv", template)
    assert not problems and {r.density_kg_m3 for r in rows} == {7800.0}, problems


def test_unit_slips_are_refused_with_row_and_column_and_the_override_passes(tmp_path):
    """item 1: a density in g/cm^3, a density that is not its material's, a mm mesh declared in m
    and a mass in g are each a problem on their row and column, before anything is sent; the
    ``allow_implausible`` column (per row) or the flag (every row) lets them through, marked."""
    shutil.copy(EXAMPLES / "meshes" / "rod-15mm.stl", tmp_path / "rod.stl")
    fields = ["name", "mesh", "length_unit", "material", "density_kg_m3", "mass_kg", "inertia_kg_m2",
              "allow_implausible"]
    rows = [
        {"name": "ok", "mesh": "rod.stl", "length_unit": "mm", "material": "steel"},  # line 2
        {"name": "gcc", "mesh": "rod.stl", "length_unit": "mm", "density_kg_m3": "7.8"},  # 3
        {"name": "alu", "mesh": "rod.stl", "length_unit": "mm", "material": "aluminium",
         "density_kg_m3": "7800"},  # 4
        {"name": "metres", "mesh": "rod.stl", "length_unit": "m", "material": "steel"},  # 5
        {"name": "grams", "mass_kg": "4500", "inertia_kg_m2": "2e-6 3e-6 4e-6", "density_kg_m3": "7800"},  # 6
        {"name": "allowed", "mesh": "rod.stl", "length_unit": "m", "material": "steel",
         "allow_implausible": "true"},  # 7
        {"name": "flag", "mesh": "rod.stl", "length_unit": "mm", "material": "steel",
         "allow_implausible": "perhaps"},  # 8
    ]
    manifest = _manifest(tmp_path / "m.csv", rows, fields)
    constant = batch.parse_template(
        {**tomllib.loads(TEMPLATE), "aero": {"method": "constant", "cd": 1.2, "reference_area_m2": 1e-4}}
    )
    good, problems = batch.read_manifest(manifest, constant)
    where = {(p.row, p.column): p.reason for p in problems}
    assert set(where) == {(3, "density_kg_m3"), (4, "density_kg_m3"), (5, "length_unit"), (6, "mass_kg"),
                          (8, "allow_implausible")}, where
    assert "g/cm^3" in where[(3, "density_kg_m3")] and "aluminium" in where[(4, "density_kg_m3")]
    assert "look like mm" in where[(5, "length_unit")], where[(5, "length_unit")]
    assert "allow_implausible" in where[(5, "length_unit")]
    assert [(r.name, r.allow_implausible) for r in good] == [("ok", False), ("allowed", True)]

    every, problems = batch.read_manifest(manifest, constant, allow_implausible=True)
    assert [(p.row, p.column) for p in problems] == [(8, "allow_implausible")]
    assert all(r.allow_implausible for r in every) and len(every) == 6


def test_the_override_is_sent_to_the_api(tmp_path):
    """item 1: a row allowed to be implausible is posted with ``allow_implausible`` (the multipart
    field for a mesh, the JSON key for mass properties); other rows do not send it."""
    import httpx

    from services.client import CatalogueClient

    sent = []

    def handler(request: httpx.Request) -> httpx.Response:
        sent.append(request)
        return httpx.Response(418, json={"error": {"code": "teapot", "message": "recorded"}})

    shutil.copy(EXAMPLES / "meshes" / "rod-15mm.stl", tmp_path / "rod.stl")
    row = batch.Row(line=2, name="r", mesh_path=tmp_path / "rod.stl", length_unit="m", density_kg_m3=7800.0,
                    allow_implausible=True)
    eye = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    props = {"mass_kg": 5e3, "inertia_kg_m2": eye, "characteristic_length_m": None}
    mass = batch.Row(line=3, name="m", mass=props, allow_implausible=True)
    plain = batch.Row(line=4, name="p", mass=props)
    mock = httpx.MockTransport(handler)
    with CatalogueClient("http://cat.invalid", None, progress=False, retries=0, transport=mock) as client:
        for r in (row, mass, plain):
            with pytest.raises(Exception, match="recorded"):
                batch._fragment(client, r)
    upload, by_mass, without = sent
    assert upload.method == "POST" and b'name="allow_implausible"\r\n\r\ntrue' in upload.read()
    assert b'name="length_unit"\r\n\r\nm' in upload.content
    assert json.loads(by_mass.content)["allow_implausible"] is True
    assert "allow_implausible" not in json.loads(without.content)


def _flight_machs(template: batch.Template, row: batch.Row):
    out = []
    for e in template.ensembles:
        m0, m_stop, _ = batch.flight_mach_range(batch._override(e, row))
        out.append((m0, m_stop))
    return out


@pytest.mark.parametrize("which", ["example", "default"])
def test_the_bundled_campaigns_fly_inside_their_tables(which):
    """item 2: the example campaign (examples/manifest) and the built-in template flew from Mach 7.2
    with a Mach 3-5 table (every member mach_clamped); every row's launch and stop Mach are now
    inside the table, and nothing is flagged before flight."""
    template = batch.load_template(EXAMPLES / "study.toml" if which == "example" else None)
    rows, problems = batch.read_manifest(EXAMPLES / "manifest.csv", template)
    assert not problems and len(rows) == 12
    lo, hi = min(template.table["mach"]), max(template.table["mach"])
    for row in rows:
        for m0, m_stop in _flight_machs(template, row):
            assert lo <= m_stop <= m0 <= hi, (row.name, m0, m_stop, lo, hi)
    assert batch.flight_mach_warnings(template, rows) == []
    # a launch Mach of 7.2 (2.5 km/s, 298 K) is what the rows fly: the check is not vacuous
    (m0, _), *_ = _flight_machs(template, rows[0])
    assert math.isclose(m0, 2500.0 / math.sqrt(1.4 * 287.097 * 298.0), rel_tol=1e-9) and m0 > 7.0
    narrow = batch.parse_template({**tomllib.loads(batch.DEFAULT_TEMPLATE), "aero": {
        "method": "newtonian", "mach": [3.0, 5.0], "step_deg": 10.0}})
    flagged = batch.flight_mach_warnings(narrow, rows)
    assert {w["name"] for w in flagged} == {r.name for r in rows}
    assert all(w["kind"] == "flight_outside_table_mach" and "[3, 5]" in w["message"] for w in flagged)
    assert {w["name"] for w in flagged if "from Mach 7.22" in w["message"]} == {
        r.name for r in rows if r.speed_m_s is None}


def test_scenario_key_is_stable_and_splits_on_physics_only():
    """item 3: the key ignores the sample and the numerics (n, seed, label, output, integrator,
    the table's identity) and changes with the launch speed, a stop, gravity or the atmosphere."""
    template = batch.load_template(EXAMPLES / "study.toml")
    tree = dict(template.ensembles[0], aero={"kind": "table", "rate_damping": False})
    key = scenario_key(tree)
    assert key.startswith("sc-") and len(key) == 15 and key == scenario_key(dict(tree))
    same = {**tree, "n": 999, "seed": 5, "label": "x", "output": {"drift_stations_m": [1.0]},
            "integrator": {**tree["integrator"], "rtol": 1e-9},
            "aero": {"kind": "table", "rate_damping": False, "aero_database_id": 77}}
    assert scenario_key(same) == key
    faster = batch._override(tree, batch.Row(line=2, name="r", speed_m_s=2000.0))
    stop = batch._override(tree, batch.Row(line=2, name="r", stop={"horizontal_speed_m_s": 800.0}))
    gravity = {**tree, "environment": {**tree["environment"], "gravity": True}}
    standard = {**tree, "environment": {**tree["environment"], "atmosphere": "us1976"}}
    damped = {**tree, "aero": {"kind": "table", "rate_damping": True}}
    keys = {scenario_key(t) for t in (tree, faster, stop, gravity, standard, damped)}
    assert len(keys) == 6, keys
    d = describe(faster)
    assert d["launch_speed_m_s"] == pytest.approx(2000.0) and "2000 m/s" in d["text"]
    assert d["stop"] == "horizontal_speed_m_s=1000, time_s=2" and "no gravity" in d["environment"]


def test_csv_cells_and_terminal_text_are_safe():
    """item 10: a text starting with = + - @ (or a tab or CR) is prefixed with ' in every CSV
    writer; numbers (negative too) are untouched; control characters are escaped on a terminal."""
    for bad in ("=HYPERLINK(\"http://x\")", "+1", "-2+3", "@SUM(A1)", "\tx", "\rx"):
        assert query.csv_cell(bad) == "'" + bad
    assert query.csv_cell(-3.5) == -3.5 and query.csv_cell("steel") == "steel" and query.csv_cell(None) == ""
    rows = [{"fragment_id": 1, "name": "=cmd|' /C calc'!A0", "material": "@x", "tags": "-t", "mass_kg": -1.0}]
    text = query.to_bytes(rows, "csv").decode()
    (rec,) = list(csv.DictReader(text.splitlines()))
    assert rec["name"] == "'=cmd|' /C calc'!A0" and rec["material"] == "'@x" and rec["tags"] == "'-t"
    assert rec["mass_kg"] == "-1.0"
    assert query.terminal_safe("a\x1b[31mred\x07\r\u202e") == "a\\x1b[31mred\\x07\\r\\u202e"
    assert query.terminal_safe("plate-20 mm é") == "plate-20 mm é"


def test_names_become_safe_distinct_file_names():
    """item 10: a manifest name is never a path: no separator, no leading dot, no control
    character; two names that clean alike stay apart."""
    names = ["../../etc/passwd", "..", ".hidden", "a/b", "a_b", "x\x1b[2Jy", "C:\\win", "ok-1.5mm"]
    stems = [batch.safe_stem(n) for n in names]
    assert len(set(stems)) == len(stems)
    for s in stems:
        assert "/" not in s and "\\" not in s and not s.startswith(".")
        assert s.isprintable() and 0 < len(s) <= 120
    assert batch.safe_stem("ok-1.5mm") == "ok-1.5mm" and batch.safe_stem("a/b") != batch.safe_stem("a_b")


class _Catalogue:
    """A client whose catalogue is the given rows (``CatalogueRow`` dicts), filtered by nothing."""

    def __init__(self, rows):
        self.rows, self.filters = rows, None

    def iter_catalogue(self, **filters):
        self.filters = filters
        return iter(self.rows)


def _row(fid, spec, omega_deg_s):
    fragment = {"id": fid, "name": f"f{fid}", "mass_kg": 0.01, "tags": []}
    summary = {"final_angular_speed_deg_s": {"median": omega_deg_s, "p95": omega_deg_s * 2}}
    ensemble = {"id": fid, "spec": spec, "summary": summary, "warnings": [], "distance_p95_m": 10.0 * fid,
                "final_angular_speed_p50_rad_s": math.radians(omega_deg_s)}
    return {"fragment": fragment, "ensemble": ensemble}


def test_rankings_name_their_scenarios_and_filter_in_deg_s():
    """items 3 and 7: each ranked row carries its scenario; a ranking of two scenarios is flagged
    and can be grouped; the scenario filter goes to the server; the old rad/s filter is the deg/s
    one converted (1 rad/s = 57.3 deg/s)."""
    template = batch.load_template(EXAMPLES / "study.toml")
    fast = dict(template.ensembles[0], aero={"kind": "table"})
    slow = batch._override(fast, batch.Row(line=2, name="s", speed_m_s=1800.0))
    cat = _Catalogue([_row(1, fast, 50.0), _row(2, slow, 80.0), _row(3, fast, 40.0)])
    rows = query.query(cat, sort="-distance_p95_m")
    assert [r["fragment_id"] for r in rows] == [3, 2, 1]
    assert [r["launch_speed_m_s"] for r in rows] == pytest.approx([2500.0, 1800.0, 2500.0])
    assert rows[0]["scenario_key"] == rows[2]["scenario_key"] == scenario_key(fast) != rows[1]["scenario_key"]
    note = query.mixed_scenarios_note(rows)
    assert note and "mixes 2 scenarios" in note and scenario_key(slow) in note
    assert query.mixed_scenarios_note([rows[0], rows[2]]) is None
    assert [r["fragment_id"] for r in query.group_by_scenario(rows)] == [3, 1, 2]
    assert "MIXED SCENARIOS (2)" in query.figure_caption(rows)
    assert [r["final_angular_speed_p50_deg_s"] for r in rows] == [40.0, 80.0, 50.0]

    query.query(cat, scenario=scenario_key(fast))
    assert cat.filters == {"scenario": scenario_key(fast)}
    by_rad = query.query(cat, angular_speed_p50_min_rad_s=0.8)  # 45.8 deg/s
    by_deg = query.query(cat, angular_speed_p50_min_deg_s=math.degrees(0.8))
    assert [r["fragment_id"] for r in by_rad] == [r["fragment_id"] for r in by_deg] == [1, 2]
