"""Columnar per-member results of an ensemble, with Parquet and CSV export.

A :class:`MemberResults` holds one row per member: its index, the sampled inputs (the full
initial state, so any member can be re-flown alone), the stop reason and the results at the
stop and at the drift stations. Vector quantities are (n, 3) / (n, 4) arrays in memory and
``_x, _y, _z`` (``_w, _x, _y, _z`` for quaternions) columns in files; station quantities are
(n, k) arrays in memory and one column per station in files (``station_drift_m@20m``).

Units are in the column names (SI; angular speeds in rad/s).
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import numpy as np

__all__ = ["MemberResults", "SCALAR_COLUMNS", "VECTOR_COLUMNS", "STATION_COLUMNS", "MEMBER_COLUMNS",
           "flat_column_names"]

#: Per-member scalar columns (besides ``member_index`` and ``case``).
SCALAR_COLUMNS = (
    "scale", "initial_speed_m_s", "initial_angular_speed_rad_s", "stop_reason", "time_s",
    "distance_m", "steps", "mach_clamped_evaluations", "final_speed_m_s", "final_horizontal_speed_m_s",
    "final_angular_speed_rad_s", "final_drift_m", "tumbling",
)
#: Per-member vector columns and their widths.
VECTOR_COLUMNS = {
    "initial_position_m": 3, "initial_velocity_m_s": 3, "initial_quaternion": 4,
    "initial_omega_body_rad_s": 3, "final_position_m": 3, "final_velocity_m_s": 3,
    "final_quaternion": 4, "final_omega_body_rad_s": 3, "tumbling_alignment": 3,
}
#: Per-member, per-station columns.
STATION_COLUMNS = ("station_drift_m", "station_speed_m_s", "station_angular_speed_rad_s",
                   "station_time_s")
#: Every column of a member, in file order: THE list. :func:`fragmodel.ensemble.run.run_members`
#: fills them, the writers follow this order, and the catalogue's member export builds exactly
#: these from its stored rows (a column added here that the catalogue does not store fails there).
MEMBER_COLUMNS = ("member_index", "case", *SCALAR_COLUMNS, *VECTOR_COLUMNS, *STATION_COLUMNS)
_SUFFIX = {3: ("x", "y", "z"), 4: ("w", "x", "y", "z")}
#: Column suffixes other than the axis names.
_NAMED_SUFFIX = {"tumbling_alignment": ("max_axis", "mid_axis", "min_axis")}


def _is_file_like(target) -> bool:
    """A writable object (``write`` method) rather than a file name."""
    return hasattr(target, "write")


def _suffixes(name: str) -> tuple:
    return _NAMED_SUFFIX.get(name, _SUFFIX[VECTOR_COLUMNS[name]])


def flat_column_names(stations_m=()) -> list[str]:
    """The file column names of :data:`MEMBER_COLUMNS` for drift stations ``stations_m`` (m):
    vectors spread over ``_x, _y, _z`` (or their named suffixes), stations as ``name@20m``."""
    out = []
    for name in MEMBER_COLUMNS:
        if name in VECTOR_COLUMNS:
            out += [f"{name}_{s}" for s in _suffixes(name)]
        elif name in STATION_COLUMNS:
            out += [f"{name}@{float(x):g}m" for x in np.asarray(stations_m, dtype=float).reshape(-1)]
        else:
            out.append(name)
    return out


def csv_column_name(name: str) -> str:
    """The members CSV's name of a flat column: angular speeds and rates in deg/s
    (``final_angular_speed_rad_s`` -> ``final_angular_speed_deg_s``), everything else as is."""
    return name.replace("_rad_s", "_deg_s")


@dataclass
class MemberResults:
    """Results of a set of members, column by column.

    Attributes
    ----------
    columns : dict name -> array
        ``member_index (n,) int``, ``case (n,) str``, the :data:`SCALAR_COLUMNS` (n,), the
        :data:`VECTOR_COLUMNS` (n, w) and the :data:`STATION_COLUMNS` (n, k).
    stations_m : (k,) float, downrange drift stations, m
    histories : list of dict or None
        Per member (same order), decimated histories: ``time_s (T,)``, ``position_m (T, 3)``,
        ``velocity_m_s (T, 3)``, ``omega_body_rad_s (T, 3)`` (and ``quaternion (T, 4)``).
    """

    columns: dict
    stations_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    histories: list | None = None

    def __post_init__(self) -> None:
        self.stations_m = np.asarray(self.stations_m, dtype=float).reshape(-1)
        n = len(self.columns["member_index"])
        for name, a in self.columns.items():
            if len(a) != n:
                raise ValueError(f"column {name} has {len(a)} rows, expected {n}")
        if self.histories is not None and len(self.histories) != n:
            raise ValueError(f"histories has {len(self.histories)} entries, expected {n}")

    def __len__(self) -> int:
        return len(self.columns["member_index"])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    @property
    def member_index(self) -> np.ndarray:
        return self.columns["member_index"]

    def take(self, rows) -> MemberResults:
        """A subset of rows (index array or boolean mask)."""
        rows = np.asarray(rows)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        cols = {k: np.asarray(v)[rows] for k, v in self.columns.items()}
        hist = None if self.histories is None else [self.histories[int(i)] for i in rows]
        return MemberResults(cols, self.stations_m.copy(), hist)

    def with_case(self, case: str, analysis: str | None = None) -> MemberResults:
        """The same results with the ``case`` column (and, if given, an ``analysis`` column:
        "orientation", "spin", "size") set to one label."""
        cols = dict(self.columns)
        cols["case"] = np.array([case] * len(self), dtype=object)
        if analysis is not None:
            cols["analysis"] = np.array([analysis] * len(self), dtype=object)
        return MemberResults(cols, self.stations_m, self.histories)

    @staticmethod
    def concat(parts: list[MemberResults]) -> MemberResults:
        """Rows of several results one after the other (station lists must agree, or one of
        them is used and the station columns are padded with NaN)."""
        parts = [p for p in parts if p is not None]
        if not parts:
            raise ValueError("nothing to concatenate")
        if len(parts) == 1:
            return parts[0]
        stations = max((p.stations_m for p in parts), key=len)
        cols = {}
        for name in parts[0].columns:
            arrs = []
            for p in parts:
                a = np.asarray(p.columns[name])
                if name in STATION_COLUMNS and not np.array_equal(p.stations_m, stations):
                    pad = np.full((len(p), stations.size), np.nan)
                    for j, x in enumerate(p.stations_m):
                        hit = np.flatnonzero(np.isclose(stations, x))
                        if hit.size:
                            pad[:, hit[0]] = a[:, j]
                    a = pad
                arrs.append(a)
            cols[name] = np.concatenate(arrs, axis=0)
        hist = None
        if all(p.histories is not None for p in parts):
            hist = [h for p in parts for h in (p.histories or [])]
        return MemberResults(cols, stations, hist)

    # ------------------------------------------------------------------ export
    def flat_columns(self) -> dict:
        """Column name -> (n,) array with vectors and stations spread over named columns, in the
        order of :data:`MEMBER_COLUMNS` (then any extra columns, e.g. ``analysis``)."""
        out: dict = {}
        order = [k for k in MEMBER_COLUMNS if k in self.columns]
        order += [k for k in self.columns if k not in MEMBER_COLUMNS]
        for name in order:
            a = np.asarray(self.columns[name])
            if name in VECTOR_COLUMNS:
                for j, s in enumerate(_suffixes(name)):
                    out[f"{name}_{s}"] = a[:, j]
            elif name in STATION_COLUMNS:
                for j, x in enumerate(self.stations_m):
                    out[f"{name}@{x:g}m"] = a[:, j]
            else:
                out[name] = a
        return out

    def to_arrow(self):
        """A ``pyarrow.Table`` of :meth:`flat_columns` (metadata: the station list)."""
        import json

        import pyarrow as pa

        flat = self.flat_columns()
        arrays = {}
        for k, v in flat.items():
            if v.dtype == object:
                arrays[k] = pa.array([None if x is None else str(x) for x in v], type=pa.string())
            else:
                arrays[k] = pa.array(v)
        table = pa.table(arrays)
        meta = {b"fragmodel.stations_m": json.dumps([float(x) for x in self.stations_m]).encode()}
        return table.replace_schema_metadata(meta)

    def to_parquet(self, path) -> Path | BinaryIO:
        """Write a Parquet file (one row per member).

        ``path``: a file name (returns a :class:`~pathlib.Path`) or a binary file-like object
        with ``write``, e.g. ``io.BytesIO`` (written at its position, left open, returned).
        """
        import pyarrow.parquet as pq

        if _is_file_like(path):
            pq.write_table(self.to_arrow(), path)
            return path
        path = Path(path)
        pq.write_table(self.to_arrow(), path)
        return path

    def to_csv(self, path) -> Path | BinaryIO:
        """Write a CSV file (one row per member; floats with 17 significant digits, so the
        values read back are bit-identical; angular speeds and rates in deg/s, their columns
        named ``..._deg_s``, where the arrays and Parquet hold rad/s).

        ``path``: a file name (returns a :class:`~pathlib.Path`) or a binary file-like object
        with ``write``, e.g. ``io.BytesIO`` (UTF-8 text written at its position, left open,
        returned); the bytes are those of the file.
        """
        if _is_file_like(path):
            text = io.TextIOWrapper(path, encoding="utf-8", newline="", write_through=True)
            try:
                self._write_csv(text)
                text.flush()
            finally:
                text.detach()  # leave the caller's object open
            return path
        path = Path(path)
        with open(path, "w", newline="") as fh:
            self._write_csv(fh)
        return path

    def _write_csv(self, fh) -> None:
        import csv

        from fragmodel.textsafe import csv_cell

        # a spreadsheet's angular speeds in deg/s, as the report, the summaries, the page and the
        # catalogue's statistics.csv give them (one unit per quantity in what people read; issue
        # 25, item 7); Parquet and the API keep the library's SI rad/s, the unit in every name
        flat = {
            csv_column_name(k): (np.degrees(np.asarray(v, dtype=float)) if "_rad_s" in k else v)
            for k, v in self.flat_columns().items()
        }
        names = list(flat)
        w = csv.writer(fh)
        w.writerow(names)
        for i in range(len(self)):
            row = []
            for k in names:
                v = flat[k][i]
                if isinstance(v, float | np.floating):
                    row.append(repr(float(v)))
                else:  # a label like "=HYPERLINK(...)" must not run in a spreadsheet
                    row.append(csv_cell(str(v)) if isinstance(v, str | np.str_) else v)
            w.writerow(row)

    @classmethod
    def from_arrow(cls, table) -> MemberResults:
        """Inverse of :meth:`to_arrow` (histories are not stored in files)."""
        import json

        meta = table.schema.metadata or {}
        stations = np.array(json.loads(meta.get(b"fragmodel.stations_m", b"[]")), dtype=float)
        flat = {name: table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
        cols: dict = {}
        for name in VECTOR_COLUMNS:
            keys = [f"{name}_{s}" for s in _suffixes(name)]
            if all(k in flat for k in keys):
                cols[name] = np.stack([flat.pop(k).astype(float) for k in keys], axis=1)
        for name in STATION_COLUMNS:
            keys = [f"{name}@{x:g}m" for x in stations]
            if all(k in flat for k in keys):
                cols[name] = np.stack([flat.pop(k).astype(float) for k in keys], axis=1) if keys \
                    else np.zeros((table.num_rows, 0))
        for k, v in flat.items():
            cols[k] = v.astype(object) if v.dtype == object else v
        return cls(cols, stations, None)
