"""CSV tables in memory: ``write_csv`` / ``read_csv`` take file-like objects (text or binary) and
bytes as well as paths, with the same bytes and the same table as the file path, so a caller
holding the data (the catalogue's upload and download) needs no temporary file."""

import io

import numpy as np
import pytest

from fragmodel.aero.csvio import read_csv, write_csv
from fragmodel.aero.table import CoefficientTable, direction_grid


def table(step=30.0, machs=(2.0, 3.0)):
    rng = np.random.default_rng(7)
    a, b = direction_grid(step)
    return CoefficientTable(mach=list(machs), alpha_deg=a, beta_deg=b,
                            coefficients=rng.normal(size=(len(machs), a.size, b.size, 6)),
                            reference_area_m2=2.5e-4, reference_length_m=0.03,
                            moment_center_m=[0.001, 0.002, 0.0],
                            method="newtonian", fragment={"name": "frag-ü"})


def same(u: CoefficientTable, t: CoefficientTable) -> None:
    assert np.array_equal(u.coefficients, t.coefficients)
    assert np.array_equal(u.mach, t.mach) and np.array_equal(u.alpha_deg, t.alpha_deg)
    assert np.array_equal(u.beta_deg, t.beta_deg)
    assert (u.reference_area_m2, u.reference_length_m) == (t.reference_area_m2, t.reference_length_m)
    assert np.array_equal(u.moment_center_m, t.moment_center_m)


def test_the_file_like_writers_give_the_bytes_of_the_file(tmp_path):
    t = table()
    p = tmp_path / "t.csv"
    write_csv(t, p)
    on_disk = p.read_bytes()
    binary = io.BytesIO(b"keep:")
    binary.seek(0, io.SEEK_END)
    write_csv(t, binary)
    assert not binary.closed, "the caller's stream stays open"
    assert binary.getvalue() == b"keep:" + on_disk, "written at the stream's position, UTF-8"
    text = io.StringIO(newline="")
    t.to_csv(text)
    assert text.getvalue().encode("utf-8") == on_disk


def test_the_readers_give_the_table_of_the_file(tmp_path):
    t = table()
    p = tmp_path / "t.csv"
    t.to_csv(p)
    data = p.read_bytes()
    from_path = read_csv(p)
    same(from_path, t)
    for source in (data, bytearray(data), memoryview(data), io.BytesIO(data),
                   io.StringIO(data.decode("utf-8"), newline="")):
        u = read_csv(source, name="upload/t.csv")
        same(u, from_path)
        assert u.parameters == from_path.parameters, type(source)
        assert u.parameters["source_file"] == "t.csv"
    stream = io.BytesIO(data)
    CoefficientTable.from_csv(stream, name="t.csv")
    assert not stream.closed, "the caller's stream stays open"
    assert read_csv(data).parameters["source_file"] == "<csv>"


def test_errors_in_memory_name_the_given_name_like_the_path(tmp_path):
    t = table(machs=(3.0,))
    buf = io.StringIO(newline="")
    t.to_csv(buf)
    lines = buf.getvalue().splitlines()
    lines[-1] = lines[-1].replace(lines[-1].split(",")[4], "nope", 1)
    bad = ("\n".join(lines) + "\n").encode("utf-8")
    p = tmp_path / "bad.csv"
    p.write_bytes(bad)
    with pytest.raises(ValueError) as on_disk:
        read_csv(p)
    with pytest.raises(ValueError) as in_memory:
        read_csv(bad, name="bad.csv")
    assert str(in_memory.value) == str(on_disk.value).replace(str(p), "bad.csv")
    assert f"bad.csv, line {len(lines)}" in str(in_memory.value)
    with pytest.raises(ValueError, match=r"^upload\.csv: not a UTF-8 text CSV file"):
        read_csv(b"\xff\xfe" + bad, name="upload.csv")
