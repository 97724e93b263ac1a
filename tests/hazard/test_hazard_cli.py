"""`fragmodel hazard`: its help names the sections, units and files; a bad file exits 2 with one
line on stderr; a tiny isotropic study (vacuum, no gravity, 200 members) runs end to end."""

from __future__ import annotations

import json

import pytest

from fragmodel.cli import main
from fragmodel.hazard.cli import _short

TINY = """\
[source]
kind = "isotropic"
n_fragments = 10000
mass_kg = 0.010
speed_m_s = 1000.0

[aero]
kind = "none"

[flight]
gravity = false
ground = false
step = "fixed"
dt_s = 1e-3

[ensemble]
n = 400
seed = 1

[grid]
r_max_m = 1000.0
growth = 0.2
sectors = 4

[output]
bootstrap = 20
"""


def _error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one line on stderr, got {err!r}"
    return lines[0]


def test_help_explains_sections_units_and_files(capsys):
    with pytest.raises(SystemExit) as info:
        main(["hazard", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    for text in ("[source]", "[[shapes]]", "[aero]", "[flight]", "[ensemble]", "[grid]", "[criteria]",
                 "[output]", "m/s", "kg/m^3", "(J)", "m^-2", "deg", "hazard.json", "hazard.nc",
                 "members.parquet", "crossings.parquet", "report.html", "--json", "--workers", "--n N",
                 "--seed S", "--no-progress"):
        assert text in out, text


def test_bad_file_exits_2_with_one_line_naming_the_key(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(TINY.replace("n = 400", "n = 0"))
    assert main(["hazard", str(p), "--out", str(tmp_path / "out")]) == 2
    line = _error_line(capsys)
    assert line == f"fragmodel hazard: error: {p}: ensemble.n: must be at least 1, got 0"
    assert not (tmp_path / "out").exists()
    p.write_text(TINY.replace("[grid]", "[grid]\nsector = 3"))
    assert main(["hazard", str(p), "--out", str(tmp_path / "out")]) == 2
    assert "grid.sector: unknown key; did you mean 'sectors'?" in _error_line(capsys)


@pytest.mark.parametrize("args, fragment", [
    (["missing.toml"], "no such hazard study file"),
    (["{tiny}", "--n", "0"], "--n must be a positive integer"),
    (["{tiny}", "--seed", "-1"], "--seed must be a non-negative integer"),
    (["{tiny}", "--workers", "0"], "--workers must be a positive integer"),
    (["{tiny}", "--out", "{file}"], "exists and is not a directory"),
])
def test_refusals_exit_2(tmp_path, capsys, args, fragment):
    tiny = tmp_path / "tiny.toml"
    tiny.write_text(TINY)
    f = tmp_path / "a-file"
    f.write_text("x")
    argv = ["hazard"] + [a.format(tiny=tiny, file=f) for a in args]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert fragment in _error_line(capsys)


def test_a_tiny_isotropic_study_end_to_end(tmp_path, capsys):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "out"
    assert main(["hazard", str(cfg), "--out", str(out), "--json", "--no-progress", "--n", "200",
                 "--seed", "5", "--workers", "1"]) == 0
    captured = capsys.readouterr()
    printed = json.loads(captured.out)
    assert printed == json.loads((out / "hazard.json").read_text())
    assert printed["n_members"] == 200 and printed["seed"] == 5
    assert printed["config"]["ensemble"] == {"n": 200, "seed": 5}
    for name in ("hazard.json", "hazard.nc", "members.parquet", "crossings.parquet", "report.html",
                 "fig_hazard_map.png"):
        assert (out / name).exists(), name
    # straight lines in vacuum: HFD = sqrt(N0 x 55.742 m^2 / (4 pi)) = 210.6 m, within the noise of 200
    hfd = printed["hfd_m"]["value"]
    assert hfd is not None and 120 < hfd < 320, f"HFD {hfd} m, expected about 210.6 m"
    text = _short(printed, str(out))
    assert text.splitlines()[1].startswith("HFD (hazardous fragment distance): ")
    assert "TP-12 closed form: " in text and "policy (DoD / 14 CFR 420 default): " in text
    assert f"files in {out}/" in text
