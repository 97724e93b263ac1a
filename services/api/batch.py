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
* ``density_kg_m3``, or ``material`` with a known density (:data:`MATERIALS`, the library's one
  table :data:`fragmodel.geometry.plausibility.MATERIALS`: steel 7800 kg/m^3); a mesh needs one;
* ``allow_implausible`` (true/false): the explicit override of the plausibility check for the row
  (``--allow-implausible`` does it for every row), sent to the API as ``allow_implausible``;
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
good ones. Every row is checked for a unit slip first (:mod:`fragmodel.geometry.plausibility`:
the density against its material and the plausible range, the mass and characteristic length
from the mesh or the mass properties), reported like the other problems on the column to fix.
Progress per stage: tqdm bars on a terminal, plain log lines otherwise.

**Warnings** reach every output: ``submit`` says before anything flies which rows leave the
table's Mach range (``flight_outside_table_mach``), and ``submit``, ``status`` and ``fetch``
(human and ``--json``) give every science warning the catalogue stored for the tables and
ensembles (``mach_clamped``, ``members_failed``, ``max_steps``, ``station_not_reached``,
``stop_distance_not_reached``, ``tumbling_not_classified`` and the table's own kinds).
``fetch`` writes ``statistics.csv`` (:data:`STAT_COLUMNS`: one row per fragment and ensemble, the
angular speeds in deg/s, the scenario and the warnings with a member count per kind),
``drift.csv`` (:data:`DRIFT_COLUMNS`: one row per fragment, ensemble and drift station: mean,
median, p95 and max lateral drift of the members that reached it, and how many did) and the
cross-fragment figures, whose captions (and ``figures/catalogue/captions.txt``) name the
scenarios mixed and the warnings. CSV text cells that a spreadsheet would run as a formula get a
leading ``'``; manifest names become safe file names (:func:`safe_stem`), nothing is written
outside ``--out``; control characters in names are escaped on the terminal.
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


def __getattr__(name: str):
    """``MATERIALS``: the densities of the ``material`` column, kg/m^3, which are the project's
    one materials table :data:`fragmodel.geometry.plausibility.MATERIALS` (steel 7800, the
    report's); imported on first use, so that ``fragcat --help`` loads no science code."""
    if name == "MATERIALS":
        from fragmodel.geometry.plausibility import MATERIALS

        return MATERIALS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
    "allow_implausible",
)
#: values of the ``allow_implausible`` column that turn the plausibility check off for the row
TRUE_WORDS = ("1", "true", "yes", "y")
STOP_KEYS = ("horizontal_speed_m_s", "speed_m_s", "distance_m", "ground", "time_s")
#: The template used without ``--template``: a coarse Newtonian table from Mach 2 to 8 (the
#: flights go from Mach 7.3, 2.5 km/s at 298 K, down to the stop at 1 km/s, Mach 2.9: inside the
#: table, no load is extrapolated) and 50 members flown until the horizontal speed falls to
#: 1 km/s, drift stations every 10 m.
DEFAULT_TEMPLATE = """
[aero]
method = "newtonian"
mach = [2.0, 3.0, 5.0, 8.0]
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
    allow_implausible: bool = False  # the explicit override of the plausibility check, sent to the API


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


def _plausible(row: Row, problems: list, where, *, mass_kg=None, length_m=None, unit=None) -> None:
    """:func:`fragmodel.geometry.plausibility.check_fragment` on a row (unless it is allowed):
    a unit slip becomes a problem on the column to fix (``length_unit``, ``density_kg_m3`` or
    ``material``, ``mass_kg``, ``characteristic_length_m``)."""
    from fragmodel.geometry.plausibility import ImplausibleFragment, check_fragment

    try:
        check_fragment(
            mass_kg=mass_kg,
            characteristic_length_m=length_m,
            density_kg_m3=row.density_kg_m3,
            material=row.material,
            length_unit=unit,
            allow_implausible=row.allow_implausible,
        )
    except ImplausibleFragment as exc:
        problems.append(
            where(
                exc.field,
                str(exc).replace("--allow-implausible on the command line", "--allow-implausible"),
            )
        )


def read_manifest(
    path: str | Path, template: Template, *, check_meshes: bool = True, allow_implausible: bool = False
) -> tuple[list[Row], list[Problem]]:
    """Validate every row; returns ``(good rows, problems)`` (nothing is sent).

    Every row's fragment is checked for plausibility (a unit slip: density against its material
    and the plausible range, mass and characteristic length, from the mesh or the mass
    properties; :mod:`fragmodel.geometry.plausibility`) unless ``allow_implausible`` (the
    ``--allow-implausible`` flag) or the row's ``allow_implausible`` column says otherwise."""
    from fragmodel.geometry import MeshError, characteristic_length, load_mesh
    from fragmodel.geometry.plausibility import MATERIALS, material_density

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
        flag = vals.get("allow_implausible", "").lower()
        if flag and flag not in TRUE_WORDS + ("0", "false", "no", "n"):
            problems.append(
                where("allow_implausible", f"use true or false, got {vals['allow_implausible']!r}")
            )
        row.allow_implausible = allow_implausible or flag in TRUE_WORDS
        material = vals.get("material") or None
        row.material = material
        if vals.get("density_kg_m3"):
            row.density_kg_m3 = _float(vals["density_kg_m3"], "density_kg_m3", problems, where)
        elif material:
            row.density_kg_m3 = material_density(material)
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
                    loaded = load_mesh(p, unit)
                except MeshError as exc:
                    problems.append(where("mesh", str(exc)))
                else:
                    if row.density_kg_m3 is not None:
                        _plausible(
                            row,
                            problems,
                            where,
                            mass_kg=float(loaded.mesh.volume) * row.density_kg_m3,
                            length_m=characteristic_length(loaded.mesh),
                            unit=unit,
                        )
            elif row.density_kg_m3 is not None:
                _plausible(row, problems, where)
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
            if mass is not None:
                _plausible(row, problems, where, mass_kg=mass, length_m=length)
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
        from services.api.query import terminal_safe

        print(terminal_safe(f"fragcat: {msg}"), file=self.stream, flush=True)

    def update(self, n: int = 1, note: str = "") -> None:
        self.set(self.done + n, note)

    def set(self, done: int, note: str = "") -> None:
        self.done = done
        if self._bar is not None:
            self._bar.n = done
            if note:
                from services.api.query import terminal_safe

                self._bar.set_postfix_str(terminal_safe(note)[:40])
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
    """Create (or find: the server deduplicates) the row's fragment; the row's explicit override
    of the plausibility check goes with it (``allow_implausible``, sent only when true)."""
    allow = {"allow_implausible": True} if row.allow_implausible else {}
    if row.mesh_path is not None:
        return client.create_fragment_from_mesh(
            row.mesh_path,
            length_unit=row.length_unit,
            density_kg_m3=row.density_kg_m3,
            name=row.name,
            material=row.material,
            tags=row.tags,
            notes=row.notes,
            **allow,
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
        **allow,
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


def flight_mach_range(tree: dict) -> tuple[float, float | None, float]:
    """``(launch Mach, stop Mach or None, speed of sound m/s)`` of an ensemble tree: the launch
    speed and the stop speed (``stop.horizontal_speed_m_s`` or ``stop.speed_m_s``; None with only a
    time, distance or ground stop) over the speed of sound at the start (the constant
    atmosphere's temperature, or the standard atmosphere's at ``start_altitude_m``)."""
    env = tree.get("environment") or {}
    if env.get("atmosphere", "constant") == "constant":
        temperature = float(env.get("temperature_k", 298.0))
    else:  # US-1976 troposphere lapse rate, isothermal above 11 km
        temperature = 288.15 - 0.0065 * min(max(float(env.get("start_altitude_m", 0.0)), 0.0), 11000.0)
    a = math.sqrt(float(env.get("gamma", 1.4)) * float(env.get("gas_constant_j_kg_k", 287.097)) * temperature)
    v = (tree.get("initial") or {}).get("velocity_m_s") or [2500.0, 0.0, 0.0]
    stop = tree.get("stop") or {}
    v_stop = stop.get("horizontal_speed_m_s") or stop.get("speed_m_s")
    return math.sqrt(sum(float(x) ** 2 for x in v)) / a, (float(v_stop) / a if v_stop else None), a


def flight_mach_warnings(template: Template, rows: list[Row]) -> list[dict]:
    """Before anything flies: the rows whose flights leave the template's table Mach range
    (``[aero] mach``), kind ``flight_outside_table_mach``, in the shape of :func:`warnings_report`.
    Once flown, the same flights carry the ensemble warning ``mach_clamped``."""
    mach = (template.table or {}).get("mach") or []
    if len(set(mach)) < 2:  # no table, or one Mach: used at every Mach unchanged (report 3.2.2), no clamp
        return []
    lo, hi = min(mach), max(mach)
    out = []
    for row in rows:
        for e in template.ensembles:
            m0, m_stop, a = flight_mach_range(_override(e, row))
            if m0 <= hi * (1 + 1e-9) and (m_stop is None or m_stop >= lo * (1 - 1e-9)):
                continue
            to = f" to Mach {m_stop:.3g} (the stop speed)" if m_stop is not None else ""
            out.append(
                {
                    "name": row.name,
                    "ensemble": e["label"],
                    "ensemble_id": None,
                    "kind": "flight_outside_table_mach",
                    "count": None,
                    "message": f"flies from Mach {m0:.3g} (speed of sound {a:.4g} m/s){to}, outside the "
                    f"table's Mach range [{lo:g}, {hi:g}] ([aero] mach of the template): the loads "
                    "there will be the table's end values (extrapolated, not computed); widen [aero] mach",
                }
            )
    return out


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
    allow_implausible: bool = False,
) -> dict:
    """Validate, then submit every row; returns the report (``rows``, ``problems``, ``failed``,
    ``warnings``: the science warnings of every table and ensemble, see :func:`warnings_report`).

    Raises :class:`ManifestError` when rows are bad and ``skip_bad_rows`` is false (nothing sent).
    ``allow_implausible``: the explicit override of the plausibility check for every row (and
    ``allow_implausible: true`` sent to the API), as the row's own ``allow_implausible`` column.
    """
    from services.client.errors import ApiError, AuthError

    stream = stream or sys.stderr
    check = Stage("validate", 1, tty=tty, stream=stream)
    rows, problems = read_manifest(manifest, template, allow_implausible=allow_implausible)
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
        "warnings": flight_mach_warnings(template, rows) + warnings_report(client, state),
    }


def warnings_report(client, state: dict) -> list[dict]:
    """Every science warning of a submission's tables and ensembles, as stored by the catalogue
    (``EnsemblePublic.warnings``, ``AeroDatabasePublic.warnings``): one dict per warning with
    ``name``, ``ensemble`` (the label; None for a table's own warning before its ensembles have
    members), ``ensemble_id``, ``kind``, ``count`` (members), ``message`` and the stored extras."""
    out: list[dict] = []
    for name, r in sorted(state["rows"].items(), key=lambda kv: kv[1].get("line", 0)):
        ens = r.get("ensembles") or {}
        seen_table = False
        for label, eid in ens.items():
            e = client.get_ensemble(eid)
            for w in e.warnings or []:
                seen_table = seen_table or w.get("source") == "aero_database"
                out.append({"name": name, "ensemble": label, "ensemble_id": eid, **w})
        if r.get("aero_database_id") is not None and not seen_table:
            t = client.get_aero_database(r["fragment_id"], r["aero_database_id"])
            for w in t.warnings or []:
                where = {"name": name, "ensemble": None, "ensemble_id": None}
                out.append({**where, **w, "source": "aero_database"})
    return out


def warning_lines(warnings: list[dict]) -> list[str]:
    """The warnings of :func:`warnings_report` as lines for a terminal (control characters escaped)."""
    from services.api.query import terminal_safe, warning_kind

    return [
        terminal_safe(f"warning: {w['name']}" + (f" {w['ensemble']}" if w.get("ensemble") else " (table)")
                      + f": {warning_kind(w)}: {w.get('message', '')}")
        for w in warnings
    ]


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
            "warnings": [],
            "warning_kinds": [],
        }
        if r.get("aero_database_id") is not None:
            t = client.get_aero_database(r["fragment_id"], r["aero_database_id"])
            item["table_status"] = t.status
            item["table_progress"] = t.progress
            # the table's own warnings until an ensemble's members repeat them (source aero_database)
            item["warnings"] = [{**w, "source": "aero_database"} for w in t.warnings or []]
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
                    "warnings": list(e.warnings or []) if e.n_done else item["warnings"],
                }
            )
    from services.api.query import warning_kind

    for s in out:
        s["warning_kinds"] = [warning_kind(w) for w in s["warnings"]]
    return out


#: Columns of ``statistics.csv`` (one row per fragment and ensemble). The angular speeds are
#: in deg/s (they were ``..._rad_s`` before issue 25: one unit per quantity, the report's); the
#: drift columns are those of the farthest station any member reached, with the members that
#: reached it (every station is in ``drift.csv``); then the scenario (launch speed, stop,
#: environment: :mod:`services.catalog.scenarios`) and the science warnings with a member count
#: per kind (:data:`services.api.query.WARNING_COLUMNS`).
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
    "final_angular_speed_p50_deg_s",
    "final_angular_speed_p95_deg_s",
    "tumbling_fraction_max_axis",
    "tumbling_fraction_min_axis",
    "drift_station_m",
    "drift_p95_m",
    "drift_n_reached",
    "n_requested",
    "scenario_key",
    "scenario",
    "launch_speed_m_s",
    "stop_condition",
    "environment",
    "warnings",
    "warning_kinds",
    "members_outside_mach_range",
    "members_failed",
    "members_max_steps",
    "members_station_not_reached",
    "members_stop_distance_not_reached",
    "members_tumbling_not_classified",
    "mach_clamped_evaluations",
    "warning_messages",
)
#: Columns of ``drift.csv``: one row per fragment, ensemble and drift station, the lateral drift
#: of the members that reached the station (the report's Figure 5-5: mean, median, p95, max).
DRIFT_COLUMNS = (
    "name",
    "ensemble",
    "fragment_id",
    "ensemble_id",
    "scenario_key",
    "station_m",
    "n_members",
    "n_reached",
    "drift_mean_m",
    "drift_median_m",
    "drift_p95_m",
    "drift_max_m",
    "drift_mean_ratio",
)


def drift_rows(name: str, label: str, ensemble, scenario_key: str | None) -> list[dict]:
    """The :data:`DRIFT_COLUMNS` rows of one ensemble (``EnsemblePublic``): one per station of
    its summary's ``lateral_drift``, a station no member reached with ``n_reached`` 0."""
    summary = ensemble.summary or {}
    out = []
    for st in summary.get("lateral_drift") or []:
        d = st.get("drift_m") or {}
        reached = int(st.get("n_reached") or 0)
        out.append(
            {
                "name": name,
                "ensemble": label,
                "fragment_id": ensemble.fragment_id,
                "ensemble_id": ensemble.id,
                "scenario_key": scenario_key,
                "station_m": st.get("x_m"),
                "n_members": summary.get("n", ensemble.n_done),
                "n_reached": reached,
                "drift_mean_m": d.get("mean", st.get("mean_m")) if reached else None,
                "drift_median_m": d.get("median") if reached else None,
                "drift_p95_m": d.get("p95") if reached else None,
                "drift_max_m": d.get("max", st.get("max_m")) if reached else None,
                "drift_mean_ratio": st.get("mean_ratio") if reached else None,
            }
        )
    return out


#: Characters kept in a file name made from a manifest name; anything else becomes ``_``.
_SAFE_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-+")


def safe_stem(name: str) -> str:
    """A file name for a manifest name: letters, digits and ``. _ - +`` kept, anything else
    (``/``, ``\\``, ``..``, control characters, spaces) replaced; a changed name gets 8 hex
    digits of its SHA-256 so two names never share a file. Never empty, never starts with a dot,
    at most 120 characters."""
    import hashlib

    stem = "".join(c if c in _SAFE_CHARS else "_" for c in name).lstrip(".")[:100] or "_"
    if stem != name:
        stem += "-" + hashlib.sha256(name.encode("utf-8", "surrogatepass")).hexdigest()[:8]
    return stem


def _inside(out: Path, p: Path) -> Path:
    """``p`` if it lies inside ``out`` (resolved), else ValueError: nothing is written outside."""
    if not p.resolve().is_relative_to(out.resolve()):
        raise ValueError(f"refusing to write {p}: outside the output directory {out}")
    return p


def _write_csv(path: Path, columns: tuple, rows: list[dict]) -> None:
    from fragmodel.textsafe import csv_cell

    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(columns)
        for s in rows:
            w.writerow([csv_cell(s.get(c)) for c in columns])


def fetch(client, manifest, out_dir, *, members_format: str = "parquet", stream=None) -> dict:
    """Download the results: ``statistics.csv`` (one row per fragment and ensemble, with its
    scenario and warnings), ``drift.csv`` (one row per fragment, ensemble and drift station),
    ``members/STEM[.LABEL].parquet``, ``figures/STEM[.LABEL]/*.png`` and the cross-fragment figures
    in ``figures/catalogue/``, STEM the manifest name made a safe file name (:func:`safe_stem`);
    returns what was written, what was skipped and every warning (:func:`warnings_report`)."""
    from services.api import query as q
    from services.client.errors import ConflictError, NotFoundError

    stream = stream or sys.stderr
    state = _need_state(manifest)
    out = Path(out_dir)
    (out / "members").mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    written: list[str] = []
    skipped: list[str] = []
    stats: list[dict] = []
    main_rows: list[dict] = []
    drifts: list[dict] = []
    warns: list[dict] = []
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
            stats.append({**flat, "name": name, "ensemble": label, "status": e.status})
            drifts += drift_rows(name, label, e, flat.get("scenario_key"))
            warns += [{"name": name, "ensemble": label, "ensemble_id": eid, **w} for w in e.warnings or []]
            if label == "orientation" or len(r["ensembles"]) == 1:
                main_rows.append(flat)
            stem = safe_stem(name if len(r["ensembles"]) == 1 else f"{name}.{label}")
            if e.n_done == 0:
                skipped.append(f"{stem}: no members yet ({e.status})")
                stage.update(1, stem)
                continue
            p = _inside(out, out / "members" / f"{stem}.{members_format}")
            p.write_bytes(client.members_file(eid, members_format))
            written.append(str(p))
            fig_dir = _inside(out, out / "figures" / stem)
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
    _write_csv(out / "statistics.csv", STAT_COLUMNS, stats)
    written.append(str(out / "statistics.csv"))
    _write_csv(out / "drift.csv", DRIFT_COLUMNS, drifts)
    written.append(str(out / "drift.csv"))
    made = q.catalogue_figures(client, main_rows, out / "figures" / "catalogue")
    for k, v in made.items():
        if k != "skipped":
            written.append(str(v))
    skipped += [f"catalogue {k}: {v}" for k, v in made["skipped"].items()]
    note = q.mixed_scenarios_note(main_rows)
    return {
        "written": written,
        "skipped": skipped,
        "statistics": stats,
        "warnings": warns,
        "scenarios": [{"key": k, "scenario": t, "rows": n} for k, t, n in q.scenarios_of(main_rows)],
        "mixed_scenarios": note,
    }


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
    p.add_argument(
        "--allow-implausible",
        action="store_true",
        help="accept fragments whose density, mass or size look like a unit slip (every row; the "
        "manifest column allow_implausible does it per row); sent to the API as allow_implausible",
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


def _say(text: str) -> None:
    """One line on stderr, control characters escaped (names come from the manifest)."""
    from services.api.query import terminal_safe

    print(terminal_safe(text), file=sys.stderr)


@one_line_errors
def cmd_submit(args) -> int:
    template = load_template(args.template)
    if args.check:
        rows, problems = read_manifest(args.manifest, template, allow_implausible=args.allow_implausible)
        for p in problems:
            _say(str(p))
        for line in warning_lines(flight_mach_warnings(template, rows)):
            _say(f"fragcat submit: {line}")
        _say(f"fragcat submit: {len(rows)} good row(s), {len(problems)} problem(s)")
        return 2 if problems else 0
    with _client(args) as client:
        try:
            report = submit(
                client,
                args.manifest,
                template,
                skip_bad_rows=args.skip_bad_rows,
                wait=args.wait,
                allow_implausible=args.allow_implausible,
            )
        except ManifestError as exc:
            for p in exc.problems:
                _say(str(p))
            _say(
                f"fragcat submit: {len(exc.problems)} problem(s) in {args.manifest}; nothing submitted "
                "(--skip-bad-rows submits the good rows)"
            )
            return 2
    if args.json:
        print(json.dumps(report))
    else:
        n = len(report["rows"])
        _say(f"fragcat submit: {n} fragment(s) submitted; state in {report['state']}")
        for line in warning_lines(report["warnings"]):
            _say(f"fragcat submit: {line}")
    for name, why in report["failed"].items():
        _say(f"fragcat submit: {name}: {why}")
    return 1 if report["failed"] else 0


@one_line_errors
def cmd_status(args) -> int:
    from services.api.query import terminal_safe

    with _client(args) as client:
        lines = status(client, args.manifest)
    if args.json:
        print(json.dumps(lines))
        return 0
    print(
        f"{'name':<24} {'table':<8} {'ensemble':<14} {'status':<8} {'members':>11} {'p50 dist m':>10} "
        f"{'warnings':<8}"
    )
    warnings = []
    for s in lines:
        members = "" if s["n_done"] is None else f"{s['n_done']}/{s['n_requested']}"
        dist = "" if s["distance_p50_m"] is None else f"{s['distance_p50_m']:.4g}"
        kinds = ",".join(s["warning_kinds"]) or "-"
        print(
            terminal_safe(
                f"{s['name']:<24} {s['table_status'] or '-':<8} {s['ensemble'] or '-':<14} "
                f"{s['status'] or '-':<8} "
                f"{members:>11} {dist:>10} {kinds:<8}" + (f"  {s['error']}" if s.get("error") else "")
            )
        )
        warnings += [{"name": s["name"], "ensemble": s["ensemble"], **w} for w in s["warnings"]]
    for line in warning_lines(warnings):
        print(line)
    return 0


@one_line_errors
def cmd_fetch(args) -> int:
    with _client(args) as client:
        report = fetch(client, args.manifest, args.out, members_format=args.members_format)
    if args.json:
        print(json.dumps({k: v for k, v in report.items() if k != "statistics"}))
    else:
        _say(f"fragcat fetch: {len(report['written'])} file(s) in {args.out}")
        for s in report["skipped"]:
            _say(f"fragcat fetch: skipped {s}")
        for line in warning_lines(report["warnings"]):
            _say(f"fragcat fetch: {line}")
        if report["mixed_scenarios"]:
            _say(f"fragcat fetch: warning: {report['mixed_scenarios']}")
    return 0


__all__ = [
    "MATERIALS",  # noqa: F822 - module __getattr__: fragmodel's table, imported on first use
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
