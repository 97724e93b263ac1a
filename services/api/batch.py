"""Batch submission of a campaign: ``fragcat submit | status | fetch MANIFEST.csv --api URL``.

A **manifest** is a CSV file with one row per fragment (header names, any order)::

    name,mesh,length_unit,density_kg_m3,material,tags,n,speed_m_s,stop
    chunky-20mm,meshes/chunky-20mm.stl,mm,,steel,chunky;demo,,,
    plate-30mm,meshes/plate-30mm.stl,mm,7800,,plate,50,2000,horizontal_speed_m_s=800

* ``name`` (required, unique in the manifest): the fragment's name, and the row's key;
* ``mesh``: STL/OBJ/PLY path relative to the manifest's directory, with ``length_unit``
  (m, cm, mm or in), **or** mass properties: ``mass_kg`` and ``inertia_kg_m2`` (9 numbers, row
  by row, or 3 for a diagonal tensor, about the centre of mass, separated by spaces or ``;``),
  optional ``characteristic_length_m``;
* ``density_kg_m3``, or ``material`` with a known density (:data:`MATERIALS`); a mesh needs one;
* ``tags``: separated by ``;`` or spaces; ``notes``: free text;
* per-row overrides: ``n`` (members), ``speed_m_s`` (initial speed; the template's direction),
  ``stop`` (``key=value`` pairs separated by ``;``, keys of the ``[stop]`` section).

The **study template** (``--template STUDY.toml``) has the sections of ``fragmodel study``
(``[aero]``, ``[initial]``, ``[stop]``, ``[environment]``, ``[integrator]``, ``[ensemble]``,
``[analyses]``, ``[output]``) without ``[fragment]`` (the manifest gives the fragments); it is
parsed by :func:`fragmodel.ensemble.study.parse_study` itself, so a bad template fails with that
parser's message. ``[aero] method = "newtonian"`` requests a coefficient table per fragment
(``mach``, ``step_deg``, ``symmetry``, ``options``); ``"constant"`` (``cd``,
``reference_area_m2``) or ``"none"`` use an analytic model and no table. Ensembles: the
orientation ensemble (``[ensemble]``: n, seed, attitude, angular_speed_deg_s, ...), and one more
per ``[analyses.spin] speeds_deg_s`` entry (a fixed initial angular speed, label ``spin-<v>``).
``[analyses.size]`` is not run per fragment: the catalogue's real sizes replace it
(``fragcat query --figures``). Without a template, :data:`DEFAULT_TEMPLATE` is used.

Submission is **idempotent**: every POST is one the server deduplicates by input hash (the same
mesh, unit and density is the same fragment; the same table or ensemble request returns the
existing one), so running ``submit`` again after an interruption resumes and creates nothing
twice. The ids found are written to ``MANIFEST.csv.fragcat.json`` beside the manifest, which
``status`` and ``fetch`` read.

The whole manifest is validated before anything is sent (missing or unreadable file, a refused
mesh, a bad unit, density, number, override or duplicate name), and every bad row is reported
at once (``file:row: column: reason``), exit status 2, unless ``--skip-bad-rows`` submits the
good ones. Progress per stage: tqdm bars on a terminal, plain log lines otherwise.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

#: Densities of the ``material`` column, kg/m^3 (room temperature handbook values).
MATERIALS = {
    "steel": 7850.0,
    "mild_steel": 7850.0,
    "stainless_steel": 8000.0,
    "iron": 7870.0,
    "aluminium": 2700.0,
    "aluminum": 2700.0,
    "copper": 8960.0,
    "brass": 8500.0,
    "titanium": 4510.0,
    "tungsten": 19300.0,
    "lead": 11340.0,
}
LENGTH_UNITS = ("m", "cm", "mm", "in")
COLUMNS = (
    "name",
    "mesh",
    "length_unit",
    "density_kg_m3",
    "material",
    "tags",
    "notes",
    "mass_kg",
    "inertia_kg_m2",
    "characteristic_length_m",
    "n",
    "speed_m_s",
    "stop",
)
STOP_KEYS = ("horizontal_speed_m_s", "speed_m_s", "distance_m", "ground", "time_s")
#: The template used without ``--template``: a coarse Newtonian table at Mach 3 and 5 and 50
#: members flown until the horizontal speed falls to 1 km/s, drift stations every 10 m.
DEFAULT_TEMPLATE = """
[aero]
method = "newtonian"
mach = [3.0, 5.0]
step_deg = 10.0

[initial]
velocity_m_s = [2500.0, 0.0, 0.0]

[stop]
horizontal_speed_m_s = 1000.0
time_s = 2.0

[ensemble]
n = 50
seed = 1
attitude = "uniform"

[analyses]
orientation = true
drift_stations_m = [10.0, 20.0, 30.0]

[output]
history_every = 20
"""
FIGURES = (
    "distance_histogram",
    "angular_speed_histogram",
    "drift_boxplots",
    "trajectories",
    "velocity_distance",
)


class ManifestError(ValueError):
    """The manifest (or template) has bad rows; ``problems`` lists every one."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = problems
        super().__init__(f"{len(problems)} problem(s) in the manifest:\n" + "\n".join(map(str, problems)))


@dataclass(frozen=True)
class Problem:
    file: str
    row: int  # line number in the file (the header is line 1); 0 for the file or template itself
    column: str
    reason: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.row}" if self.row else self.file
        return f"{where}: {self.column}: {self.reason}"


@dataclass
class Row:
    """One valid manifest row, ready to submit."""

    line: int
    name: str
    mesh_path: Path | None = None
    length_unit: str | None = None
    density_kg_m3: float | None = None
    material: str | None = None
    tags: list[str] = field(default_factory=list)
    notes: str | None = None
    mass: dict | None = None  # FragmentCreate fields when given by mass properties
    n: int | None = None
    speed_m_s: float | None = None
    stop: dict = field(default_factory=dict)


@dataclass
class Template:
    """What a study template asks for, in the API's terms."""

    source: str
    table: dict | None  # the aero-databases POST body (without the fragment), or None
    aero: dict | None  # the analytic model of POST /ensembles when there is no table
    ensembles: list[dict]  # POST /ensembles trees (fragmodel.schema v2) without the ids and aero
    table_rate_damping: bool = False  # fly the table with its rate derivatives (aero.rate_damping)


# ------------------------------------------------------------------------------ template


def load_template(path: str | Path | None) -> Template:
    """Parse a study template (``fragmodel study`` sections, no ``[fragment]``)."""
    if path is None:
        source, doc = "<default template>", tomllib.loads(DEFAULT_TEMPLATE)
    else:
        p = Path(path)
        source = str(p)
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such study template")
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"{p}: not valid TOML: {exc}") from None
    return parse_template(doc, source)


def parse_template(doc: dict, source: str = "<template>") -> Template:
    from fragmodel.ensemble.spec import EnsembleSpec
    from fragmodel.ensemble.study import parse_study
    from fragmodel.flight import FlightConfig, NoAero

    if "fragment" in doc:
        raise ValueError(
            f"{source}: [fragment]: not allowed in a template (the manifest gives the fragments)"
        )
    section = doc.get("aero")
    aero: dict = section if isinstance(section, dict) else {}
    method = aero.get("method")
    if method == "table":
        raise ValueError(
            f'{source}: [aero] method = "table": one table file cannot serve every fragment; '
            "use newtonian, constant or none"
        )
    # parse with the study parser itself, on the bundled example fragment standing in
    cfg = parse_study({**doc, "fragment": {"example": True}}, source, Path(source).parent)
    base = cfg.base
    flight = FlightConfig(
        stops=base["stops"],
        environment=base["environment"],
        integrator=base["integrator"],
        rate_damping=base["rate_damping"],
        drift_stations_m=tuple(cfg.drift_stations_m),
        history_every=int(cfg.history_every),
    )
    kw = {k: v for k, v in base.items() if k not in ("stops", "environment", "integrator", "rate_damping")}
    # the v2 ensemble tree of the template (fragmodel.schema; upgrade passes a v2 tree through)
    from fragmodel import schema

    tree = schema.upgrade(EnsembleSpec(aero=NoAero(), config=flight, **kw).to_dict())
    rate_damping = bool(tree["aero"].get("rate_damping", False))
    tree = {k: v for k, v in tree.items() if k not in ("version", "aero", "n", "seed", "label")}
    table = analytic = None
    if method == "newtonian":
        table = {
            k: aero[k]
            for k in (
                "method",
                "mach",
                "step_deg",
                "symmetry",
                "options",
                "reference_area_m2",
                "reference_length_m",
            )
            if k in aero
        }
        table["mach"] = [aero["mach"]] if isinstance(aero["mach"], int | float) else list(aero["mach"])
    elif method == "constant":
        analytic = {
            "kind": "constant_drag",
            "cd": float(aero["cd"]),
            "reference_area_m2": float(aero["reference_area_m2"]),
        }
    else:
        analytic = {"kind": "none"}
    if rate_damping:  # the table's (or the model's) rate derivatives: aero.rate_damping
        if analytic is not None:
            analytic["rate_damping"] = True
    ensembles = [{"label": "orientation", "n": int(base["n"]), "seed": int(base["seed"]), **tree}]
    for v in cfg.spin_speeds_deg_s or []:
        ensembles.append(
            {
                **tree,
                "label": f"spin-{v:g}",
                "n": int(cfg.spin_n or base["n"]),
                "seed": int(base["seed"]),
                "angular_speed_deg_s": float(v),
            }
        )
    return Template(source=source, table=table, aero=analytic, ensembles=ensembles,
                    table_rate_damping=rate_damping and table is not None)


# ------------------------------------------------------------------------------ manifest


def _float(text: str, column: str, problems: list, where, positive: bool = True) -> float | None:
    try:
        v = float(text)
    except ValueError:
        problems.append(where(column, f"not a number: {text!r}"))
        return None
    if not math.isfinite(v) or (positive and v <= 0):
        problems.append(where(column, f"must be a finite positive number, got {text!r}"))
        return None
    return v


def _numbers(text: str) -> list[str]:
    return [t for t in text.replace(";", " ").replace(",", " ").split() if t]


def read_manifest(
    path: str | Path, template: Template, *, check_meshes: bool = True
) -> tuple[list[Row], list[Problem]]:
    """Validate every row; returns ``(good rows, problems)`` (nothing is sent)."""
    from fragmodel.geometry import MeshError, load_mesh

    path = Path(path)
    fname = str(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such manifest")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a text (UTF-8) CSV file") from None
    reader = csv.DictReader(text.splitlines())
    header = [h.strip() for h in (reader.fieldnames or [])]
    problems: list[Problem] = []
    if not header:
        return [], [Problem(fname, 0, "header", "empty manifest (no header line)")]
    unknown = [h for h in header if h and h not in COLUMNS]
    if unknown:
        problems.append(
            Problem(fname, 1, ",".join(unknown), f"unknown column(s); allowed: {', '.join(COLUMNS)}")
        )
    if "name" not in header:
        problems.append(Problem(fname, 1, "name", "missing column (every row needs a unique name)"))
        return [], problems
    rows: list[Row] = []
    seen: dict[str, int] = {}
    for raw in reader:
        line = reader.line_num
        vals = {(key or "").strip(): (v or "").strip() for key, v in raw.items() if key is not None}
        if not any(vals.values()):
            continue
        bad_before = len(problems)

        def where(column, reason, _line=line):
            return Problem(fname, _line, column, reason)

        name = vals.get("name", "")
        if not name:
            problems.append(where("name", "empty (every row needs a unique name)"))
        elif len(name) > 200:
            problems.append(where("name", "longer than 200 characters"))
        elif name in seen:
            problems.append(where("name", f"duplicate of row {seen[name]}"))
        else:
            seen[name] = line
        row = Row(line=line, name=name)
        row.tags = _numbers(vals.get("tags", ""))  # same separators as numbers: ';', ',' or spaces
        for t in row.tags:
            if len(t) > 64 or not all(c.isalnum() or c in "_.:+-" for c in t):
                problems.append(where("tags", f"tag {t!r}: use 1-64 letters, digits or _ . : + -"))
        row.notes = vals.get("notes") or None
        material = vals.get("material") or None
        row.material = material
        if vals.get("density_kg_m3"):
            row.density_kg_m3 = _float(vals["density_kg_m3"], "density_kg_m3", problems, where)
        elif material:
            row.density_kg_m3 = MATERIALS.get(material.lower().replace(" ", "_"))
        mesh = vals.get("mesh", "")
        if mesh:
            if vals.get("mass_kg") or vals.get("inertia_kg_m2"):
                problems.append(where("mass_kg", "give a mesh or mass properties, not both"))
            unit = vals.get("length_unit", "")
            if unit not in LENGTH_UNITS:
                problems.append(
                    where(
                        "length_unit", f"must be one of {', '.join(LENGTH_UNITS)} with a mesh, got {unit!r}"
                    )
                )
            row.length_unit = unit
            if row.density_kg_m3 is None and not vals.get("density_kg_m3"):
                problems.append(
                    where(
                        "density_kg_m3",
                        "missing: give density_kg_m3, or a material of "
                        f"{', '.join(sorted(MATERIALS))}" + (f" (not {material!r})" if material else ""),
                    )
                )
            p = Path(mesh)
            p = p if p.is_absolute() else path.parent / p
            row.mesh_path = p
            if not p.is_file():
                problems.append(where("mesh", f"no such file: {p}"))
            elif check_meshes and unit in LENGTH_UNITS:
                try:
                    load_mesh(p, unit)
                except MeshError as exc:
                    problems.append(where("mesh", str(exc)))
        elif vals.get("mass_kg") or vals.get("inertia_kg_m2"):
            mass = _float(vals.get("mass_kg", "") or "nan", "mass_kg", problems, where)
            nums = _numbers(vals.get("inertia_kg_m2", ""))
            inertia = None
            try:
                xs = [float(x) for x in nums]
                if len(xs) == 3:
                    inertia = [[xs[0], 0.0, 0.0], [0.0, xs[1], 0.0], [0.0, 0.0, xs[2]]]
                elif len(xs) == 9:
                    inertia = [xs[0:3], xs[3:6], xs[6:9]]
                else:
                    problems.append(
                        where("inertia_kg_m2", f"needs 9 numbers (or 3 for a diagonal), got {len(xs)}")
                    )
            except ValueError:
                problems.append(where("inertia_kg_m2", f"not numbers: {vals.get('inertia_kg_m2')!r}"))
            if inertia is not None:
                from fragmodel.geometry.mass import check_inertia_tensor

                try:
                    check_inertia_tensor(inertia)
                except ValueError as exc:
                    problems.append(where("inertia_kg_m2", str(exc)))
            length = None
            if vals.get("characteristic_length_m"):
                length = _float(vals["characteristic_length_m"], "characteristic_length_m", problems, where)
            if template.table is not None:
                problems.append(
                    where(
                        "mesh",
                        "a fragment given by mass properties has no shape for a "
                        f"{template.table['method']} table; give a mesh or use a template with "
                        '[aero] method = "constant"',
                    )
                )
            row.mass = {"mass_kg": mass, "inertia_kg_m2": inertia, "characteristic_length_m": length}
        else:
            problems.append(where("mesh", "give a mesh file (with length_unit) or mass_kg and inertia_kg_m2"))
        if vals.get("n"):
            try:
                row.n = int(vals["n"])
                if row.n <= 0:
                    raise ValueError
            except ValueError:
                problems.append(where("n", f"must be a positive integer, got {vals['n']!r}"))
        if vals.get("speed_m_s"):
            row.speed_m_s = _float(vals["speed_m_s"], "speed_m_s", problems, where)
        if vals.get("stop"):
            for part in (p.strip() for p in vals["stop"].split(";")):
                if not part:
                    continue
                key, eq, value = part.partition("=")
                key = key.strip()
                if not eq or key not in STOP_KEYS:
                    problems.append(
                        where("stop", f"{part!r}: use key=value with a key of {', '.join(STOP_KEYS)}")
                    )
                    continue
                if key == "ground":
                    row.stop[key] = value.strip().lower() in ("1", "true", "yes")
                else:
                    v = _float(value.strip(), "stop", problems, where)
                    if v is not None:
                        row.stop[key] = v
        if len(problems) == bad_before:
            problems.extend(check_overrides(template, row, fname))
        if len(problems) == bad_before:
            rows.append(row)
    if not rows and not problems:
        problems.append(Problem(fname, 0, "rows", "the manifest has a header but no rows"))
    return rows, problems


# ------------------------------------------------------------------------------ state


def state_path(manifest: str | Path) -> Path:
    m = Path(manifest)
    return m.with_name(m.name + ".fragcat.json")


def load_state(manifest) -> dict:
    p = state_path(manifest)
    if not p.is_file():
        return {"rows": {}}
    return json.loads(p.read_text())


def save_state(manifest, state: dict) -> None:
    p = state_path(manifest)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(state, indent=1, sort_keys=True))
    os.replace(tmp, p)  # atomic: an interrupted write leaves the previous state


# ------------------------------------------------------------------------------ progress


class Stage:
    """Progress of one stage: a tqdm bar on a terminal, plain log lines otherwise."""

    def __init__(
        self, name: str, total: int, *, tty: bool | None = None, stream=None, unit: str = "row"
    ) -> None:
        self.name, self.total, self.done = name, total, 0
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty() if tty is None else tty
        self._bar = None
        self._last_logged = -1.0
        if self.tty:
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=name, unit=unit, file=self.stream, leave=True)
        else:
            self.log(f"{name}: {total} to do")

    def log(self, msg: str) -> None:
        print(f"fragcat: {msg}", file=self.stream, flush=True)

    def update(self, n: int = 1, note: str = "") -> None:
        self.set(self.done + n, note)

    def set(self, done: int, note: str = "") -> None:
        self.done = done
        if self._bar is not None:
            self._bar.n = done
            if note:
                self._bar.set_postfix_str(note[:40])
            self._bar.refresh()
            return
        step = max(1, self.total // 20)
        now = time.monotonic()
        if done == self.total or done % step == 0 or now - self._last_logged > 10:
            self._last_logged = now
            self.log(f"{self.name}: {done}/{self.total}" + (f" ({note})" if note else ""))

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


# ------------------------------------------------------------------------------ submit


def _fragment(client, row: Row):
    if row.mesh_path is not None:
        return client.create_fragment_from_mesh(
            row.mesh_path,
            length_unit=row.length_unit,
            density_kg_m3=row.density_kg_m3,
            name=row.name,
            material=row.material,
            tags=row.tags,
            notes=row.notes,
        )
    mass = row.mass
    if mass is None:  # validate() gives every row a mesh or its mass properties
        raise ValueError(f"manifest row {row.line} ({row.name}): neither a mesh nor mass properties")
    return client.create_fragment(
        name=row.name,
        mass_kg=mass["mass_kg"],
        inertia_kg_m2=mass["inertia_kg_m2"],
        characteristic_length_m=mass["characteristic_length_m"],
        density_kg_m3=row.density_kg_m3,
        material=row.material,
        tags=row.tags,
        notes=row.notes,
    )


#: Manifest columns that override a field of the template's ensemble tree: column -> tree path
#: (``speed_m_s`` scales ``initial.velocity_m_s`` to that speed, keeping the template's direction).
OVERRIDE_COLUMNS = {"n": "n", "speed_m_s": "initial.velocity_m_s", "stop": "stop"}


def _override(tree: dict, row: Row) -> dict:
    out = json.loads(json.dumps(tree))  # a deep copy of plain JSON
    if row.n is not None:
        out["n"] = row.n
    if row.speed_m_s is not None:
        v = out.setdefault("initial", {}).get("velocity_m_s") or [2500.0, 0.0, 0.0]
        norm = math.sqrt(sum(x * x for x in v)) or 1.0
        out["initial"]["velocity_m_s"] = [row.speed_m_s * x / norm for x in v]
    if row.stop:
        out["stop"] = {**out.get("stop", {}), **row.stop}
    return out


def column_of(path: str) -> str:
    """The manifest column behind a tree path (``stop.speed_m_s`` -> ``stop``), or the path."""
    for column, prefix in OVERRIDE_COLUMNS.items():
        if path == prefix or path.startswith(prefix + ".") or path.startswith(prefix + "["):
            return column
    return path or "row"


def check_overrides(template: Template, row: Row, fname: str) -> list[Problem]:
    """The row's overrides put into each of the template's trees and decoded by the codec: a
    refused value is a problem naming the file, the row and the manifest column."""
    from fragmodel import schema

    problems = []
    for e in template.ensembles:
        tree = _override(e, row)
        tree["aero"] = {"kind": "table"} if template.table is not None else dict(template.aero or {})
        try:
            schema.decode_ensemble(tree, where=fname)
        except schema.SchemaError as exc:
            p = Problem(fname, row.line, column_of(exc.path), f"{exc.path}: {exc.problem}")
            if p not in problems:
                problems.append(p)
    return problems


def ensemble_bodies(template: Template, row: Row, fragment_id: int, table_id: int | None) -> list[dict]:
    """The POST /ensembles bodies of one row (the template's trees with the row's overrides)."""
    out = []
    for e in template.ensembles:
        body = {"fragment_id": fragment_id, **_override(e, row)}
        if table_id is not None:
            body["aero_database_id"] = table_id
            if template.table_rate_damping:
                body["aero"] = {"kind": "table", "rate_damping": True}
        else:
            body["aero"] = template.aero
        out.append(body)
    return out


def submit(
    client,
    manifest: str | Path,
    template: Template,
    *,
    skip_bad_rows: bool = False,
    wait: bool = False,
    tty: bool | None = None,
    stream=None,
    timeout_s: float = 3600.0,
) -> dict:
    """Validate, then submit every row; returns the report (``rows``, ``problems``, ``failed``).

    Raises :class:`ManifestError` when rows are bad and ``skip_bad_rows`` is false (nothing sent).
    """
    from services.client.errors import ApiError, AuthError

    stream = stream or sys.stderr
    check = Stage("validate", 1, tty=tty, stream=stream)
    rows, problems = read_manifest(manifest, template)
    check.set(1, f"{len(rows)} good, {len(problems)} problem(s)")
    check.close()
    if problems and not skip_bad_rows:
        raise ManifestError(problems)
    for p in problems:
        print(f"fragcat: skipped: {p}", file=stream)
    state = load_state(manifest)
    state["api"] = client.base_url
    state["template"] = template.source
    state["rows"] = {k: v for k, v in state.get("rows", {}).items() if k in {r.name for r in rows}}
    failed: dict[str, str] = {}

    def record(name, **kw):
        state["rows"].setdefault(name, {}).update(kw)
        save_state(manifest, state)

    frags = {}
    stage = Stage("fragments", len(rows), tty=tty, stream=stream)
    for row in rows:
        try:
            f = _fragment(client, row)
        except AuthError:
            raise  # a bad key fails every row alike: stop at the first
        except ApiError as exc:  # the server refused what validation let through (e.g. a limit)
            failed[row.name] = f"fragment: {exc.message}"
        else:
            frags[row.name] = f
            record(row.name, line=row.line, fragment_id=f.id, fragment_hash=f.input_hash)
        stage.update(1, row.name)
    stage.close()

    tables = {}
    if template.table is not None:
        stage = Stage("tables", len(frags), tty=tty, stream=stream)
        for row in rows:
            if row.name not in frags:
                continue
            try:
                t = client.create_aero_database(frags[row.name].id, **template.table)
            except AuthError:
                raise  # a bad key fails every row alike: stop at the first
            except ApiError as exc:
                failed[row.name] = f"table: {exc.message}"
            else:
                tables[row.name] = t
                record(row.name, aero_database_id=t.id)
            stage.update(1, row.name)
        stage.close()
        stage = Stage("tables ready", len(tables), tty=tty, stream=stream)
        pending = dict(tables)
        t0 = time.monotonic()
        while pending:
            for name, t in list(pending.items()):
                now = client.get_aero_database(t.fragment_id, t.id)
                if now.status in ("ready", "failed"):
                    del pending[name]
                    if now.status == "failed":
                        failed[name] = f"table {t.id} failed: {now.error}"
                        del tables[name]
                    stage.update(1, f"{name} {now.status}")
            if pending:
                if time.monotonic() - t0 > timeout_s:
                    for name in pending:
                        failed[name] = f"table not ready after {timeout_s:g} s"
                        del tables[name]
                    break
                time.sleep(0.5)
        stage.close()

    ensembles: dict[str, dict[str, int]] = {}
    todo = [r for r in rows if r.name in frags and (template.table is None or r.name in tables)]
    stage = Stage("ensembles", len(todo) * len(template.ensembles), tty=tty, stream=stream)
    for row in todo:
        table_id = tables[row.name].id if row.name in tables else None
        for body in ensemble_bodies(template, row, frags[row.name].id, table_id):
            try:
                e = client.create_ensemble(body)
            except AuthError:
                raise  # a bad key fails every row alike: stop at the first
            except ApiError as exc:
                failed[row.name] = f"ensemble {body['label']}: {exc.message}"
            else:
                ensembles.setdefault(row.name, {})[body["label"]] = e.id
                record(row.name, ensembles=ensembles[row.name])
            stage.update(1, f"{row.name} {body['label']}")
    stage.close()

    if wait:
        wait_ensembles(client, state, tty=tty, stream=stream, timeout_s=timeout_s, failed=failed)
    for name, why in failed.items():
        record(name, error=why)
    return {
        "manifest": str(manifest),
        "state": str(state_path(manifest)),
        "rows": state["rows"],
        "problems": [str(p) for p in problems],
        "failed": failed,
    }


def wait_ensembles(client, state: dict, *, tty=None, stream=None, timeout_s=3600.0, failed=None) -> None:
    """Wait until every ensemble of the state is done or failed (one bar of members)."""
    ids = [
        (name, label, eid)
        for name, r in state["rows"].items()
        for label, eid in (r.get("ensembles") or {}).items()
    ]
    states = {eid: client.get_ensemble(eid) for _, _, eid in ids}
    total = sum(e.n_requested for e in states.values())
    stage = Stage("members", total, tty=tty, stream=stream, unit="member")
    t0 = time.monotonic()
    while True:
        states = {eid: client.get_ensemble(eid) for _, _, eid in ids}
        stage.set(sum(e.n_done for e in states.values()))
        if all(e.status in ("done", "failed") for e in states.values()):
            break
        if time.monotonic() - t0 > timeout_s:
            stage.log(f"members: still running after {timeout_s:g} s")
            break
        time.sleep(0.5)
    stage.close()
    for name, label, eid in ids:
        if states[eid].status == "failed" and failed is not None:
            failed[name] = f"ensemble {label} ({eid}) failed: {states[eid].error}"


# ------------------------------------------------------------------------------ status and fetch


def _need_state(manifest) -> dict:
    state = load_state(manifest)
    if not state.get("rows"):
        raise FileNotFoundError(
            f"{state_path(manifest)}: no submission recorded; run `fragcat submit {manifest}` first"
        )
    return state


def status(client, manifest) -> list[dict]:
    """One line per (row, ensemble): fragment, table and ensemble status and progress."""
    state = _need_state(manifest)
    out = []
    for name, r in sorted(state["rows"].items(), key=lambda kv: kv[1].get("line", 0)):
        item = {
            "name": name,
            "fragment_id": r.get("fragment_id"),
            "aero_database_id": r.get("aero_database_id"),
            "table_status": None,
            "ensemble": None,
            "ensemble_id": None,
            "status": None,
            "n_done": None,
            "n_requested": None,
            "distance_p50_m": None,
            "error": r.get("error"),
        }
        if r.get("aero_database_id") is not None:
            t = client.get_aero_database(r["fragment_id"], r["aero_database_id"])
            item["table_status"] = t.status
            item["table_progress"] = t.progress
        ens = r.get("ensembles") or {}
        if not ens:
            out.append(item)
        for label, eid in ens.items():
            e = client.get_ensemble(eid)
            out.append(
                {
                    **item,
                    "ensemble": label,
                    "ensemble_id": eid,
                    "status": e.status,
                    "n_done": e.n_done,
                    "n_requested": e.n_requested,
                    "distance_p50_m": e.distance_p50_m,
                    "error": e.error or item["error"],
                }
            )
    return out


STAT_COLUMNS = (
    "name",
    "ensemble",
    "fragment_id",
    "ensemble_id",
    "status",
    "n_done",
    "mass_kg",
    "characteristic_length_m",
    "distance_p05_m",
    "distance_p50_m",
    "distance_p95_m",
    "distance_max_m",
    "final_speed_p50_m_s",
    "final_angular_speed_p50_rad_s",
    "final_angular_speed_p95_rad_s",
    "tumbling_fraction_max_axis",
    "tumbling_fraction_min_axis",
    "drift_station_m",
    "drift_p95_m",
)


def fetch(client, manifest, out_dir, *, members_format: str = "parquet", stream=None) -> dict:
    """Download the results: ``statistics.csv`` (one row per fragment and ensemble),
    ``members/NAME[.LABEL].parquet``, ``figures/NAME[.LABEL]/*.png`` and the cross-fragment
    figures in ``figures/catalogue/``; returns what was written and what was skipped."""
    from services.api import query as q
    from services.client.errors import ConflictError, NotFoundError

    stream = stream or sys.stderr
    state = _need_state(manifest)
    out = Path(out_dir)
    (out / "members").mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    written, skipped, stats, main_rows = [], [], [], []
    items = sorted(state["rows"].items(), key=lambda kv: kv[1].get("line", 0))
    n_ens = sum(len(r.get("ensembles") or {}) for _, r in items)
    stage = Stage("fetch", n_ens, stream=stream, unit="ensemble")
    for name, r in items:
        frag = client.get_fragment(r["fragment_id"])
        for label, eid in (r.get("ensembles") or {}).items():
            e = client.get_ensemble(eid)
            flat = q.flatten(
                {"fragment": frag.model_dump(mode="json"), "ensemble": e.model_dump(mode="json")}
            )
            stats.append({"name": name, "ensemble": label, "status": e.status, **flat})
            if label == "orientation" or len(r["ensembles"]) == 1:
                main_rows.append(flat)
            stem = name if len(r["ensembles"]) == 1 else f"{name}.{label}"
            if e.n_done == 0:
                skipped.append(f"{stem}: no members yet ({e.status})")
                stage.update(1, stem)
                continue
            p = out / "members" / f"{stem}.{members_format}"
            p.write_bytes(client.members_file(eid, members_format))
            written.append(str(p))
            fig_dir = out / "figures" / stem
            fig_dir.mkdir(exist_ok=True)
            for fig in FIGURES:
                try:
                    png = client.figure(eid, fig)
                except (ConflictError, NotFoundError) as exc:
                    skipped.append(f"{stem}/{fig}.png: {exc.message}")
                    continue
                (fig_dir / f"{fig}.png").write_bytes(png)
                written.append(str(fig_dir / f"{fig}.png"))
            stage.update(1, stem)
    stage.close()
    with open(out / "statistics.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(STAT_COLUMNS)
        for s in stats:
            w.writerow(["" if s.get(c) is None else s.get(c) for c in STAT_COLUMNS])
    written.append(str(out / "statistics.csv"))
    made = q.catalogue_figures(client, main_rows, out / "figures" / "catalogue")
    for k, v in made.items():
        if k != "skipped":
            written.append(str(v))
    skipped += [f"catalogue {k}: {v}" for k, v in made["skipped"].items()]
    return {"written": written, "skipped": skipped, "statistics": stats}


# ------------------------------------------------------------------------------ commands


def one_line_errors(func):
    """Run a command; an unreachable server or an API error becomes one line on stderr (exit 2)."""
    import functools

    import httpx

    from services.client.errors import ApiError, CatalogueError

    @functools.wraps(func)
    def run(args) -> int:
        try:
            return func(args)
        except httpx.TransportError as exc:
            raise ValueError(
                f"cannot reach the catalogue at {args.api}: {type(exc).__name__}: {exc}"
            ) from None
        except ApiError as exc:
            raise ValueError(f"{exc.status} {exc.code}: {exc.message}") from None
        except CatalogueError as exc:
            raise ValueError(str(exc)) from None

    return run


def _client(args):
    from services.client import CatalogueClient

    key = getattr(args, "key", None) or os.environ.get("FRAGCAT_API_KEY")
    return CatalogueClient(args.api, key, progress=False, timeout_s=args.timeout_s)


def _common(p) -> None:
    p.add_argument("manifest", help="the manifest CSV (one row per fragment)")
    p.add_argument("--api", required=True, help="the catalogue server, e.g. http://127.0.0.1:8000")
    p.add_argument("--key", default=None, help="API key (default: $FRAGCAT_API_KEY)")
    p.add_argument("--timeout-s", type=float, default=120.0, help="per-request timeout, s (default 120)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def add_parsers(sub) -> None:
    """Register ``submit``, ``status`` and ``fetch`` on the ``fragcat`` subparsers."""
    p = sub.add_parser(
        "submit",
        help="submit a campaign manifest (idempotent: re-run to resume)",
        description=__doc__.split("\n\n")[0],
    )
    _common(p)
    p.add_argument(
        "--template",
        default=None,
        metavar="STUDY.toml",
        help="study template (fragmodel study sections without [fragment]); default: built in",
    )
    p.add_argument("--skip-bad-rows", action="store_true", help="submit the good rows, report the bad ones")
    p.add_argument("--wait", action="store_true", help="wait until every ensemble is done")
    p.add_argument(
        "--check", action="store_true", help="validate the manifest and template only, send nothing"
    )
    p.set_defaults(func=cmd_submit)
    p = sub.add_parser("status", help="status of a submitted manifest's tables and ensembles")
    _common(p)
    p.set_defaults(func=cmd_status)
    p = sub.add_parser("fetch", help="download a manifest's statistics, members and figures")
    _common(p)
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--members-format", choices=("parquet", "csv"), default="parquet")
    p.set_defaults(func=cmd_fetch)


@one_line_errors
def cmd_submit(args) -> int:
    template = load_template(args.template)
    if args.check:
        rows, problems = read_manifest(args.manifest, template)
        for p in problems:
            print(str(p), file=sys.stderr)
        print(f"fragcat submit: {len(rows)} good row(s), {len(problems)} problem(s)", file=sys.stderr)
        return 2 if problems else 0
    with _client(args) as client:
        try:
            report = submit(client, args.manifest, template, skip_bad_rows=args.skip_bad_rows, wait=args.wait)
        except ManifestError as exc:
            for p in exc.problems:
                print(str(p), file=sys.stderr)
            print(
                f"fragcat submit: {len(exc.problems)} problem(s) in {args.manifest}; nothing submitted "
                "(--skip-bad-rows submits the good rows)",
                file=sys.stderr,
            )
            return 2
    if args.json:
        print(json.dumps(report))
    else:
        n = len(report["rows"])
        print(f"fragcat submit: {n} fragment(s) submitted; state in {report['state']}", file=sys.stderr)
    for name, why in report["failed"].items():
        print(f"fragcat submit: {name}: {why}", file=sys.stderr)
    return 1 if report["failed"] else 0


@one_line_errors
def cmd_status(args) -> int:
    with _client(args) as client:
        lines = status(client, args.manifest)
    if args.json:
        print(json.dumps(lines))
        return 0
    print(f"{'name':<24} {'table':<8} {'ensemble':<14} {'status':<8} {'members':>11} {'p50 dist m':>10}")
    for s in lines:
        members = "" if s["n_done"] is None else f"{s['n_done']}/{s['n_requested']}"
        dist = "" if s["distance_p50_m"] is None else f"{s['distance_p50_m']:.4g}"
        print(
            f"{s['name']:<24} {s['table_status'] or '-':<8} {s['ensemble'] or '-':<14} "
            f"{s['status'] or '-':<8} "
            f"{members:>11} {dist:>10}" + (f"  {s['error']}" if s.get("error") else "")
        )
    return 0


@one_line_errors
def cmd_fetch(args) -> int:
    with _client(args) as client:
        report = fetch(client, args.manifest, args.out, members_format=args.members_format)
    if args.json:
        print(json.dumps({k: v for k, v in report.items() if k != "statistics"}))
    else:
        print(f"fragcat fetch: {len(report['written'])} file(s) in {args.out}", file=sys.stderr)
        for s in report["skipped"]:
            print(f"fragcat fetch: skipped {s}", file=sys.stderr)
    return 0


__all__ = [
    "MATERIALS",
    "DEFAULT_TEMPLATE",
    "ManifestError",
    "Problem",
    "Row",
    "Template",
    "load_template",
    "parse_template",
    "read_manifest",
    "submit",
    "status",
    "fetch",
    "add_parsers",
]
