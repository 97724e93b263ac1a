"""CSV import/export: exact round trip, refusal of bad files (with the row named), symmetry filling."""

import numpy as np
import pytest
import trimesh

from fragmodel.aero.build import build_table
from fragmodel.aero.csvio import read_csv
from fragmodel.aero.table import CoefficientTable, direction_grid


def table(step=30.0, machs=(2.0, 3.0)):
    rng = np.random.default_rng(5)
    a, b = direction_grid(step)
    return CoefficientTable(mach=list(machs), alpha_deg=a, beta_deg=b,
                            coefficients=rng.normal(size=(len(machs), a.size, b.size, 6)),
                            reference_area_m2=2.5e-4, reference_length_m=0.03,
                            moment_center_m=[0.001, 0.002, 0.0],
                            method="newtonian", fragment={"name": "frag"})


def test_csv_round_trip_exact(tmp_path):
    t = table()
    p = tmp_path / "t.csv"
    t.to_csv(p)
    u = CoefficientTable.from_csv(p)
    assert np.array_equal(u.coefficients, t.coefficients)
    assert np.array_equal(u.mach, t.mach) and np.array_equal(u.alpha_deg, t.alpha_deg)
    assert (u.reference_area_m2, u.reference_length_m) == (t.reference_area_m2, t.reference_length_m)
    assert np.array_equal(u.moment_center_m, t.moment_center_m)
    assert u.method == "newtonian" and u.fragment == {"name": "frag"}


@pytest.mark.parametrize("name", ["line one\nline two", "cr\r\nlf", "=cmd|' /C calc'!A0"])
def test_a_name_with_newlines_still_exports_a_readable_table(tmp_path, name):
    """Issue 25, item 10: a newline in the fragment's name broke the header line, and the export
    no longer imported. The name is written on one line; the table reads back exactly."""
    t = table()
    t.fragment["name"] = name
    p = tmp_path / "t.csv"
    t.to_csv(p)
    u = CoefficientTable.from_csv(p)
    assert np.array_equal(u.coefficients, t.coefficients)
    assert u.fragment["name"] == " ".join(name.splitlines())


def lines_of(tmp_path, t=None):
    t = t or table(machs=(3.0,))
    p = tmp_path / "good.csv"
    t.to_csv(p)
    return p.read_text().splitlines()


def header_index(lines):
    return next(i for i, s in enumerate(lines) if s.startswith("mach,"))


def write(tmp_path, lines, name="bad.csv"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


def test_refuses_nan_naming_line_and_column(tmp_path):
    lines = lines_of(tmp_path)
    h = header_index(lines)
    parts = lines[h + 5].split(",")
    parts[4] = "nan"
    lines[h + 5] = ",".join(parts)
    with pytest.raises(ValueError, match=rf"line {h + 6}, column 'Cy': value 'nan' is not finite"):
        read_csv(write(tmp_path, lines))


def test_refuses_non_numeric(tmp_path):
    lines = lines_of(tmp_path)
    h = header_index(lines)
    parts = lines[h + 3].split(",")
    parts[1] = "ten"
    lines[h + 3] = ",".join(parts)
    with pytest.raises(ValueError, match=rf"line {h + 4}, column 'alpha_deg': 'ten' is not a number"):
        read_csv(write(tmp_path, lines))


def test_refuses_missing_row_naming_the_grid_point(tmp_path):
    lines = lines_of(tmp_path)
    h = header_index(lines)
    gone = lines.pop(h + 1 + 7 * 2 + 3)  # alpha index 2, beta index 3 of the 30-degree grid
    m, a, b = (float(x) for x in gone.split(",")[:3])
    with pytest.raises(ValueError, match=rf"missing row for mach=3, alpha_deg={a:g}, beta_deg={b:g}"):
        read_csv(write(tmp_path, lines))


def test_refuses_duplicate_row(tmp_path):
    lines = lines_of(tmp_path)
    h = header_index(lines)
    lines.append(lines[h + 10])
    with pytest.raises(ValueError, match=rf"line {len(lines)}: duplicate row .*first at line {h + 11}"):
        read_csv(write(tmp_path, lines))


def test_accepts_seam_twin_but_refuses_a_different_one(tmp_path):
    lines = lines_of(tmp_path)
    h = header_index(lines)
    row = lines[h + 2].split(",")  # alpha = -180
    assert float(row[1]) == -180.0
    row[1] = "180.0"
    read_csv(write(tmp_path, lines + [",".join(row)]))
    row[4] = "12.5"
    with pytest.raises(ValueError, match="same direction as line"):
        read_csv(write(tmp_path, lines + [",".join(row)]))


def test_refuses_unknown_units_and_bad_headers(tmp_path):
    lines = lines_of(tmp_path)
    h = header_index(lines)
    bad = [s.replace("reference_length_m", "reference_length_furlong") for s in lines]
    with pytest.raises(ValueError, match="unknown length unit 'furlong'"):
        read_csv(write(tmp_path, bad))
    bad = lines.copy()
    bad[h] = bad[h].replace("alpha_deg", "alpha_grad")
    with pytest.raises(ValueError, match=rf"line {h + 1} \(header\): unknown angle unit 'grad'"):
        read_csv(write(tmp_path, bad))
    bad = lines.copy()
    bad[h] = bad[h].replace("Cm", "Cq")
    with pytest.raises(ValueError, match="unknown column 'Cq'"):
        read_csv(write(tmp_path, bad))
    bad = [s for s in lines if not s.startswith("# reference_area")]
    with pytest.raises(ValueError, match="no reference area"):
        read_csv(write(tmp_path, bad))
    read_csv(write(tmp_path, bad), reference_area_m2=1e-4)  # supplied by the caller instead
    bad = [s.replace("# method", "# methdo") for s in lines]
    with pytest.raises(ValueError, match="unknown metadata key 'methdo'"):
        read_csv(write(tmp_path, bad))
    bad = lines.copy()
    bad[h + 4] = bad[h + 4] + ",1.0"
    with pytest.raises(ValueError, match=rf"line {h + 5}: 10 fields, the header has 9"):
        read_csv(write(tmp_path, bad))
    bad = lines.copy()
    parts = bad[h + 4].split(",")
    parts[2] = "7.5"
    bad[h + 4] = ",".join(parts)
    with pytest.raises(ValueError, match=rf"line {h + 5}: beta = 7.5 deg is not on the 30 deg grid"):
        read_csv(write(tmp_path, bad))


def test_units_are_converted(tmp_path):
    lines = lines_of(tmp_path)
    lines = [s.replace("# reference_area_m2 = 0.00025", "# reference_area_cm2 = 2.5")
             .replace("# reference_length_m = 0.03", "# reference_length_mm = 30") for s in lines]
    t = read_csv(write(tmp_path, lines))
    assert t.reference_area_m2 == pytest.approx(2.5e-4) and t.reference_length_m == pytest.approx(0.03)


def test_eighth_sphere_with_symmetry_planes_fills_the_whole_table(tmp_path):
    """The report's cube data covers alpha, beta in [0, 90]; with the three coordinate planes
    declared, import fills the sphere and equals a full computation."""
    cube = trimesh.creation.box((0.03, 0.03, 0.03))
    full = build_table(cube, 3.0, 11.25, symmetry="none")
    p = tmp_path / "full.csv"
    full.to_csv(p)
    lines = p.read_text().splitlines()
    h = header_index(lines)
    keep = [s for s in lines[h + 1:]
            if 0 <= float(s.split(",")[1]) <= 90 and 0 <= float(s.split(",")[2]) <= 90]
    assert len(keep) == 9 * 9
    part = lines[:h] + ["# symmetry_planes = xz xy yz", lines[h]] + keep
    t = read_csv(write(tmp_path, part))
    np.testing.assert_allclose(t.coefficients, full.coefficients, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="not covered by symmetry planes"):
        read_csv(write(tmp_path, lines[:h] + ["# symmetry_planes = xz", lines[h]] + keep))


def test_refuses_binary_file_and_directory_naming_them(tmp_path):
    p = tmp_path / "binary.csv"
    p.write_bytes(b"\xff\xfe\x00\x01 not text")
    with pytest.raises(ValueError, match=r"binary.csv: not a UTF-8 text CSV file"):
        read_csv(p)
    with pytest.raises(ValueError, match="is a directory"):
        read_csv(tmp_path)


def test_refuses_a_grid_finer_than_supported_before_allocating_it(tmp_path):
    """Four rows 1e-5 degrees apart would otherwise make a 3.6e7 x 1.8e7 grid (petabytes)."""
    lines = ["# reference_area_m2 = 1", "# reference_length_m = 1", "# symmetry_planes = xz",
             "mach,alpha_deg,beta_deg,Cx,Cy,Cz,Cl,Cm,Cn"]
    for a, b in ((0, 0), (1e-5, 0), (0, 1e-5), (0, 90)):
        lines.append(f"3,{a},{b},1,2,3,4,5,6")
    with pytest.raises(ValueError, match=r"tiny.csv: angle spacing 1e-05 deg is finer than .* 0.25 deg"):
        read_csv(write(tmp_path, lines, "tiny.csv"))


def test_refuses_metadata_after_the_header_instead_of_ignoring_it(tmp_path):
    """A '# symmetry_planes = ...' below the header used to be skipped as a free comment."""
    lines = lines_of(tmp_path)
    lines.append("# symmetry_planes = xz")
    with pytest.raises(ValueError, match=rf"line {len(lines)}: metadata 'symmetry_planes' after the header"):
        read_csv(write(tmp_path, lines))
    lines[-1] = "# note = free comments with '=' are still fine"
    read_csv(write(tmp_path, lines))
