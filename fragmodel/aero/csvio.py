"""CSV import and export of coefficient tables (tables computed by other solvers, e.g. the
report's own CFD, are imported and used unchanged).

Format
------
Comment lines start with ``#``; those of the form ``# key = value`` carry metadata (before the
header). One header line of column names, then one row per (mach, alpha, beta)::

    # format = fragmodel coefficient table csv 1
    # reference_area_m2 = 0.0009
    # reference_length_m = 0.03
    # moment_center_m = 0 0 0
    # method = import
    # symmetry_planes = xz xy yz
    mach,alpha_deg,beta_deg,Cx,Cy,Cz,Cl,Cm,Cn

Recognised metadata keys: ``format``, ``method``, ``name``, ``symmetry_planes`` (names of the
grid-aligned mirror planes "xz", "xy", "yz" used to fill a file that covers only part of the
sphere), ``reference_area_<unit>`` with unit in m2, cm2, mm2, in2, ``reference_length_<unit>``
and ``moment_center_<unit>`` with unit in m, cm, mm, in (the point the moments are about, in the
mesh's axes; without it the mesh origin (0, 0, 0) is meant, recorded as
``flags["moment_center_defaulted"]``: flights move the moments to the centre of mass,
:func:`fragmodel.aero.moments.table_for_fragment`). Angle columns are ``alpha_deg`` /
``beta_deg`` or ``alpha_rad`` / ``beta_rad``; ``mach`` may be absent (a Mach-independent table,
then ``mach`` must be given to :func:`read_csv`). Any other key or column is refused.

Validation: every value finite and numeric, each (mach, alpha, beta) once, the nodes a complete
regular grid over the whole sphere (alpha in [-180, 180), a row at +180 must repeat -180;
beta from -90 to 90) or, with ``symmetry_planes``, a part of it whose mirror images complete
it; positive reference quantities in a known unit. A refused file raises ValueError naming the
file, the line and the column.

Both functions take a path or a file-like object (text or binary), and :func:`read_csv` also
takes the file's bytes, so a caller holding the data in memory (the catalogue's upload and
download) needs no temporary file; ``name`` then stands for the file in messages.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re

import numpy as np

from fragmodel.aero.symmetry import PLANE_NORMAL_AXIS, SymmetryReduction
from fragmodel.aero.table import COEFFICIENT_NAMES, MIN_STEP_DEG, CoefficientTable
from fragmodel.aero.tolerances import TOL

__all__ = ["write_csv", "read_csv", "CSV_FORMAT"]

CSV_FORMAT = "fragmodel coefficient table csv 1"
_LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "in": 0.0254}
_AREA_UNITS = {"m2": 1.0, "cm2": 1e-4, "mm2": 1e-6, "in2": 0.0254 ** 2}
_ANGLE_UNITS = {"deg": 1.0, "rad": 180.0 / math.pi}


def _is_binary(fh) -> bool:
    return isinstance(fh, io.RawIOBase | io.BufferedIOBase) or "b" in getattr(fh, "mode", "")


def write_csv(table: CoefficientTable, path) -> None:
    """Write ``table`` as CSV (all nodes, full precision: ``repr`` of each float).

    ``path`` is a file name or a file-like object with ``write``: text (``io.StringIO``, a file
    opened with ``newline=""``) or binary (``io.BytesIO``; UTF-8), written at its position and
    left open.
    """
    if hasattr(path, "write"):
        if _is_binary(path):
            text = io.StringIO(newline="")
            _write_csv(table, text)
            path.write(text.getvalue().encode("utf-8"))
        else:
            _write_csv(table, path)
        return
    with open(os.fspath(path), "w", newline="") as fh:
        _write_csv(table, fh)


def _write_csv(table: CoefficientTable, fh) -> None:
    fh.write(f"# format = {CSV_FORMAT}\n")
    fh.write(f"# method = {table.method}\n")
    if table.fragment.get("name"):  # one line: a newline in a name ended the header (unreadable file)
        name = " ".join(str(table.fragment["name"]).splitlines())
        fh.write(f"# name = {name}\n")
    fh.write(f"# reference_area_m2 = {table.reference_area_m2!r}\n")
    fh.write(f"# reference_length_m = {table.reference_length_m!r}\n")
    fh.write("# moment_center_m = " + " ".join(repr(float(x)) for x in table.moment_center_m) + "\n")
    fh.write("# coefficients: body axes, C_F = F/(0.5 rho U^2 A_r), C_M = M/(0.5 rho U^2 A_r L_r) about "
             "the moment centre; d = (cos a cos b, sin b, sin a cos b)\n")
    w = csv.writer(fh, lineterminator="\n")
    w.writerow(["mach", "alpha_deg", "beta_deg", *COEFFICIENT_NAMES])
    for m, mach in enumerate(table.mach):
        for i, a in enumerate(table.alpha_deg):
            for j, b in enumerate(table.beta_deg):
                w.writerow([repr(float(mach)), repr(float(a)), repr(float(b)),
                            *(repr(float(x)) for x in table.coefficients[m, i, j])])


def _num(text: str, where: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ValueError(f"{where}: {text.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{where}: value {text.strip()!r} is not finite")
    return v


def _grid_step(values: np.ndarray, what: str, source: str) -> float:
    """The most common spacing of the distinct values (so one off-grid row is named, not the grid)."""
    u = np.unique(values)
    if u.size < 2:
        raise ValueError(f"{source}: only one {what} value; the grid needs a regular spacing")
    steps, counts = np.unique(np.round(np.diff(u), 6), return_counts=True)
    return float(steps[np.argmax(counts)])


def read_csv(path, *, mach: float | None = None, reference_area_m2: float | None = None,
             reference_length_m: float | None = None, method: str | None = None,
             name: str | None = None) -> CoefficientTable:
    """Read and validate a CSV coefficient table.

    Parameters
    ----------
    path : str or path-like, the file's bytes, or a file-like object with ``read`` (text, or
        binary decoded as a file opened by name would be; read from its position, left open)
    mach : float, required when the file has no ``mach`` column
    reference_area_m2, reference_length_m : float, override (or supply) the file's values
    method : str, default the file's ``method`` or "import"
    name : str, the file's name in messages and in ``parameters["source_file"]`` when ``path``
        is bytes or a file-like object (default its ``name`` attribute, else "<csv>")
    """
    args = (mach, reference_area_m2, reference_length_m, method)
    if isinstance(path, bytes | bytearray | memoryview):
        return _read_text(io.TextIOWrapper(io.BytesIO(bytes(path)), newline=""), name or "<csv>", args)
    if hasattr(path, "read"):
        label = name or str(getattr(path, "name", "<csv>"))
        if not _is_binary(path):
            return _read_text(path, label, args)
        text = io.TextIOWrapper(path, newline="")
        try:
            return _read_text(text, label, args)
        finally:
            text.detach()  # the caller's stream stays open
    label = os.fspath(path)
    if not os.path.exists(label):
        raise FileNotFoundError(f"{label}: no such CSV file")
    if os.path.isdir(label):
        raise ValueError(f"{label}: is a directory, not a CSV file")
    with open(label, newline="") as fh:
        return _read_text(fh, label, args)


def _read_text(fh, label: str, args: tuple) -> CoefficientTable:
    try:
        return _read_csv(fh, label, *args)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{label}: not a UTF-8 text CSV file (byte {exc.start}: {exc.reason})") from None


def _read_csv(fh, path, mach, reference_area_m2, reference_length_m, method) -> CoefficientTable:
    meta: dict = {}
    planes: list[str] = []
    header = None
    rows = []
    for lineno, line in enumerate(fh, start=1):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            body = s[1:].strip()
            if "=" not in body:
                continue  # free comment
            key, _, val = (p.strip() for p in body.partition("="))
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", key):
                continue  # free comment that happens to contain '='
            where = f"{path}, line {lineno}"
            if header is not None:
                if key in ("format", "method", "name", "symmetry_planes") or key.startswith(
                        ("reference_area_", "reference_length_", "moment_center_")):
                    raise ValueError(f"{where}: metadata {key!r} after the header line; "
                                     "put '# key = value' lines before the header")
                continue  # free comment
            if key == "format":
                if val != CSV_FORMAT:
                    raise ValueError(f"{where}: unknown format {val!r} (expected {CSV_FORMAT!r})")
            elif key in ("method", "name"):
                meta[key] = val
            elif key == "symmetry_planes":
                planes = val.replace(",", " ").split()
                for p in planes:
                    if p not in PLANE_NORMAL_AXIS:
                        raise ValueError(f"{where}: unknown symmetry plane {p!r}; "
                                         f"use {sorted(PLANE_NORMAL_AXIS)}")
            elif key.startswith("reference_area_"):
                unit = key[len("reference_area_"):]
                if unit not in _AREA_UNITS:
                    raise ValueError(f"{where}: unknown area unit {unit!r} in {key!r}; use one of "
                                     f"{sorted(_AREA_UNITS)}")
                meta["reference_area_m2"] = _num(val, f"{where}, {key}") * _AREA_UNITS[unit]
            elif key.startswith("reference_length_"):
                unit = key[len("reference_length_"):]
                if unit not in _LENGTH_UNITS:
                    raise ValueError(f"{where}: unknown length unit {unit!r} in {key!r}; use one of "
                                     f"{sorted(_LENGTH_UNITS)}")
                meta["reference_length_m"] = _num(val, f"{where}, {key}") * _LENGTH_UNITS[unit]
            elif key.startswith("moment_center_"):
                unit = key[len("moment_center_"):]
                if unit not in _LENGTH_UNITS:
                    raise ValueError(f"{where}: unknown length unit {unit!r} in {key!r}; use one of "
                                     f"{sorted(_LENGTH_UNITS)}")
                parts = val.replace(",", " ").split()
                if len(parts) != 3:
                    raise ValueError(f"{where}: {key} needs 3 numbers, got {len(parts)}")
                meta["moment_center_m"] = [_num(p, f"{where}, {key}") * _LENGTH_UNITS[unit]
                                           for p in parts]
            else:
                raise ValueError(f"{where}: unknown metadata key {key!r}")
            continue
        try:
            fields = next(csv.reader([s]))
        except csv.Error as exc:
            raise ValueError(f"{path}, line {lineno}: not a CSV row: {exc}") from None
        if header is None:
            header = [f.strip() for f in fields]
            hdr_where = f"{path}, line {lineno} (header)"
            ang = {}
            for name in ("alpha", "beta"):
                found = [h for h in header if h.startswith(name + "_")]
                if len(found) != 1:
                    raise ValueError(f"{hdr_where}: needs exactly one {name}_deg or {name}_rad column, "
                                     f"got {found or 'none'}")
                unit = found[0][len(name) + 1:]
                if unit not in _ANGLE_UNITS:
                    raise ValueError(f"{hdr_where}: unknown angle unit {unit!r} in column {found[0]!r}; "
                                     f"use deg or rad")
                ang[name] = (header.index(found[0]), _ANGLE_UNITS[unit])
            known = {"mach", *COEFFICIENT_NAMES, header[ang['alpha'][0]], header[ang['beta'][0]]}
            for h in header:
                if h not in known:
                    raise ValueError(f"{hdr_where}: unknown column {h!r}; expected mach, alpha_deg, "
                                     f"beta_deg, {', '.join(COEFFICIENT_NAMES)}")
            if len(set(header)) != len(header):
                raise ValueError(f"{hdr_where}: repeated column names")
            for c in COEFFICIENT_NAMES:
                if c not in header:
                    raise ValueError(f"{hdr_where}: missing column {c!r}")
            cols = [header.index(c) for c in COEFFICIENT_NAMES]
            imach = header.index("mach") if "mach" in header else None
            continue
        if len(fields) != len(header):
            raise ValueError(f"{path}, line {lineno}: {len(fields)} fields, the header has {len(header)}")
        vals = [_num(fields[k], f"{path}, line {lineno}, column {header[k]!r}")
                for k in range(len(fields))]
        m = vals[imach] if imach is not None else None
        rows.append((lineno, m, vals[ang["alpha"][0]] * ang["alpha"][1],
                     vals[ang["beta"][0]] * ang["beta"][1], [vals[k] for k in cols]))
    if header is None:
        raise ValueError(f"{path}: no header line (mach, alpha_deg, beta_deg, Cx, ..., Cn)")
    if not rows:
        raise ValueError(f"{path}: no data rows")
    if imach is None:
        if mach is None:
            raise ValueError(f"{path}: no 'mach' column; give the table's Mach number")
        rows = [(ln, float(mach), a, b, c) for ln, _, a, b, c in rows]

    a_r = reference_area_m2 if reference_area_m2 is not None else meta.get("reference_area_m2")
    l_r = reference_length_m if reference_length_m is not None else meta.get("reference_length_m")
    if a_r is None:
        raise ValueError(f"{path}: no reference area; add '# reference_area_m2 = ...' or give it")
    if l_r is None:
        raise ValueError(f"{path}: no reference length; add '# reference_length_m = ...' or give it")
    if not (a_r > 0 and l_r > 0):
        raise ValueError(f"{path}: reference area and length must be positive, got {a_r} m^2, {l_r} m")

    machs = np.array([r[1] for r in rows])
    alphas = np.array([r[2] for r in rows])
    betas = np.array([r[3] for r in rows])
    for ln, m, _a, b, _ in rows:
        if m is None or not m > 0:  # None cannot happen here (mach column or given), for mypy
            raise ValueError(f"{path}, line {ln}, column 'mach': Mach must be positive, got {m}")
        if not -90.0 - TOL.grid_atol_deg <= b <= 90.0 + TOL.grid_atol_deg:
            raise ValueError(f"{path}, line {ln}: beta = {b} deg is outside [-90, 90]")
    raw_alphas = alphas.copy()
    alphas = (alphas + 180.0) % 360.0 - 180.0  # wrap to [-180, 180)
    alphas[np.abs(alphas - 180.0) < TOL.grid_atol_deg] = -180.0
    step_a = _grid_step(alphas, "alpha", path)
    step_b = _grid_step(betas, "beta", path)
    if abs(step_a - step_b) > TOL.grid_atol_deg:
        raise ValueError(f"{path}: alpha spacing {step_a:g} deg differs from beta spacing {step_b:g} deg; "
                         "the grid must be regular with one step")
    na_f = 360.0 / step_a
    na = int(round(na_f))
    nb = int(round(180.0 / step_b)) + 1
    if step_a < MIN_STEP_DEG - TOL.grid_atol_deg:
        raise ValueError(f"{path}: angle spacing {step_a:g} deg is finer than the finest supported grid "
                         f"spacing {MIN_STEP_DEG} deg")
    if abs(na_f - na) > 1e-6 * na or na % 4 or abs((nb - 1) * step_b - 180.0) > TOL.grid_atol_deg:
        raise ValueError(f"{path}: angle spacing {step_a:g} deg does not divide 90 deg")
    ia = (alphas + 180.0) / step_a
    ib = (betas + 90.0) / step_b
    for k, (ln, *_rest) in enumerate(rows):
        if abs(ia[k] - round(ia[k])) * step_a > TOL.grid_atol_deg:
            raise ValueError(f"{path}, line {ln}: alpha = {rows[k][2]} deg is not on the {step_a:g} deg grid")
        if abs(ib[k] - round(ib[k])) * step_b > TOL.grid_atol_deg:
            raise ValueError(f"{path}, line {ln}: beta = {rows[k][3]} deg is not on the {step_b:g} deg grid")
    ia = np.rint(ia).astype(int) % na
    ib = np.rint(ib).astype(int)
    mach_values = np.unique(machs)
    im = np.searchsorted(mach_values, machs)

    red = SymmetryReduction(na, nb, planes)
    coef = np.full((mach_values.size, na, nb, 6), np.nan)
    seen: dict = {}
    for k, (ln, _m, _a, _b, coeffs) in enumerate(rows):
        key = (im[k], ia[k], ib[k])
        if key in seen:
            prev_ln, prev_c, prev_a = seen[key]
            seam_twin = abs(abs(prev_a - raw_alphas[k]) - 360.0) < TOL.grid_atol_deg
            same = np.allclose(prev_c, coeffs, rtol=TOL.seam_duplicate_rtol, atol=1e-300)
            if seam_twin and not same:
                raise ValueError(f"{path}, line {ln}: alpha_deg={raw_alphas[k]:g} is the same direction as "
                                 f"line {prev_ln} but its coefficients differ")
            if not seam_twin:
                raise ValueError(f"{path}, line {ln}: duplicate row for mach={machs[k]:g}, "
                                 f"alpha_deg={alphas[k]:g}, beta_deg={betas[k]:g} (first at line {prev_ln})")
            continue
        seen[key] = (ln, coeffs, raw_alphas[k])
        coef[key] = coeffs
    # pole rows: one direction; any given alpha stands for all
    for m in range(mach_values.size):
        for j in (0, nb - 1):
            given = ~np.isnan(coef[m, :, j, 0])
            if given.any() and not given.all():
                coef[m, :, j] = coef[m, np.argmax(given), j]
    # fill by symmetry: every node from a given node of its orbit
    full = np.empty_like(coef)
    for m in range(mach_values.size):
        for i in range(na):
            for j in range(nb):
                if not np.isnan(coef[m, i, j, 0]):
                    full[m, i, j] = coef[m, i, j]
                    continue
                v = _from_orbit(coef[m], red, i, j, na, nb)
                if v is None:
                    raise ValueError(f"{path}: missing row for mach={mach_values[m]:g}, "
                                     f"alpha_deg={-180.0 + i * step_a:g}, beta_deg={-90.0 + j * step_b:g}"
                                     + (f" (not covered by symmetry planes {planes})" if planes else ""))
                full[m, i, j] = v
    return CoefficientTable(
        mach=mach_values, alpha_deg=-180.0 + step_a * np.arange(na), beta_deg=-90.0 + step_b * np.arange(nb),
        coefficients=full, reference_area_m2=float(a_r), reference_length_m=float(l_r),
        moment_center_m=np.array(meta.get("moment_center_m", [0.0, 0.0, 0.0])),
        method=method or meta.get("method", "import"),
        parameters={"source_file": os.path.basename(path), "symmetry_planes": planes},
        fragment={"name": meta["name"]} if "name" in meta else {},
        flags={"imported_from_csv": True, "symmetry_planes": planes,
               **({} if "moment_center_m" in meta else {"moment_center_defaulted": True})})


def _from_orbit(coef, red: SymmetryReduction, i: int, j: int, na: int, nb: int):
    """Value at node (i, j) from any given node of its mirror orbit, transformed; or None."""
    half = na // 2
    for g, s in enumerate(red.matrices):
        ii, jj = i, j
        flips = np.diag(s) < 0
        if flips[1]:
            jj = nb - 1 - jj
        if flips[2]:
            ii = (na - ii) % na
        if flips[0]:
            ii = (half - ii) % na
        v = coef[ii, jj]
        if not np.isnan(v[0]):
            det = red.dets[g]
            return np.concatenate([s @ v[:3], det * (s @ v[3:])])
    return None
