"""The codec of the ensemble tree: user input (TOML tables, JSON bodies, stored specs) ->
canonical tree (every field filled with its default, numbers as floats, vectors as lists,
``"version": 2``), with a :class:`~fragmodel.schema.errors.SchemaError` naming the path of the
first refused value.

The value checkers (:func:`decode_value` and the small :func:`number`, :func:`integer`,
:func:`boolean`, :func:`numbers`, :func:`check_keys`) are also what the TOML parsers use for
their own tables (``[fragment]``, ``[aero]``, ``[analyses]``), so a number is checked one way.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, cast

import numpy as np

from fragmodel.schema.errors import SchemaError, did_you_mean, join_path
from fragmodel.schema.fields import (
    AERO_DEFAULT,
    AERO_KINDS,
    DISTRIBUTION_KINDS,
    ENSEMBLE_FIELDS,
    FLIGHT_SECTIONS,
    INPUT_SPELLINGS,
    SECTION_NAMES,
    SECTIONS,
    TOLERANCE_GROUPS,
    Field,
    Section,
    rules_of,
)

__all__ = [
    "SCHEMA_VERSION",
    "MISSING",
    "decode_ensemble",
    "decode_flight",
    "decode_section",
    "decode_aero",
    "decode_value",
    "canonical_json",
    "check_keys",
    "number",
    "integer",
    "boolean",
    "numbers",
    "is_number",
]

SCHEMA_VERSION = 2


class _Missing:
    def __repr__(self) -> str:
        return "MISSING"


#: A table or value that is not given at all (``None`` is JSON null, a value).
MISSING = _Missing()


#: A canonical value of a field (see :meth:`Field.expected`): bool, string or choice, number,
#: integer, vector or numbers list, distribution or tolerance table, or null.
Value = bool | str | int | float | list[float] | dict[str, Any] | None


# ----------------------------------------------------------------------------- values

def is_number(v: Any) -> bool:
    """A finite real number that is not a bool (numpy scalars included)."""
    if isinstance(v, bool | np.bool_):
        return False
    ok = isinstance(v, int | float | np.integer | np.floating)
    try:
        return ok and math.isfinite(v)
    except OverflowError:  # an int beyond the float range
        return False


def _is_int(v: object) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _unit(f: Field) -> str:
    return f" ({f.unit})" if f.unit else ""


def _scalar(f: Field, v: Any, path: str, where: str) -> bool | str | int | float:
    if f.type == "bool":
        if not isinstance(v, bool):
            raise SchemaError(path, f"must be true or false, got {v!r}", where)
        return v
    if f.type == "string":
        if not isinstance(v, str):
            raise SchemaError(path, f"must be a string, got {v!r}", where)
        if f.max_length is not None and len(v) > f.max_length:
            raise SchemaError(path, f"must be at most {f.max_length} characters, got {len(v)}", where)
        return v
    if f.type == "choice":
        if not isinstance(v, str) or v not in f.choices:
            hint = did_you_mean(v, f.choices) if isinstance(v, str) else ""
            hint = hint if hint.startswith("; did") else ""
            raise SchemaError(path, f"must be one of {list(f.choices)}, got {v!r}{hint}", where)
        return v
    if f.type in ("number", "integer"):
        if not (is_number(v) or (f.type == "integer" and _is_int(v))):
            raise SchemaError(path, f"must be {'a finite number' if f.type == 'number' else 'a whole number'}"
                                    f"{_unit(f)}{' or null' if f.nullable else ''}, got {v!r}", where)
        given = v
        if f.type == "integer" and not f.whole_floats and not _is_int(v):
            raise SchemaError(path, f"must be an integer, got {v!r}", where)
        if f.type == "integer":
            if not _is_int(v) and not float(v).is_integer():
                raise SchemaError(path, f"must be a whole number, got {v!r}", where)
            num: int | float = int(v)
        else:
            num = float(v)
        problem = f.bound_problem(num)
        if problem:
            raise SchemaError(path, f"{problem}, got {given!r}", where)
        return num
    raise AssertionError(f.type)  # pragma: no cover


def _float(f: Field, v: Any, path: str, where: str) -> float:
    """:func:`_scalar` of a ``number`` field: ``float(v)`` within the bounds."""
    return cast(float, _scalar(f, v, path, where))  # a number field returns float(v)


def _list(f: Field, v: Any, path: str, where: str, length: int | None) -> list[float]:
    if not isinstance(v, list | tuple):
        n = f"{length} " if length else ""
        raise SchemaError(path, f"must be a list of {n}numbers{_unit(f)}, got {v!r}", where)
    if length is not None and len(v) != length:
        raise SchemaError(path, f"must be a list of {length} finite numbers{_unit(f)}, got {list(v)!r}",
                          where)
    element = Field(f.name, "number", unit=f.unit, gt=f.gt, ge=f.ge, lt=f.lt, le=f.le)
    out = [_float(element, x, f"{path}[{i}]", where) for i, x in enumerate(v)]
    if f.increasing and any(b <= a for a, b in zip(out, out[1:], strict=False)):
        raise SchemaError(path, f"must be strictly increasing, got {out}", where)
    return out


def decode_distribution(v: Any, path: str, where: str = "ensemble") -> dict[str, Any]:
    """A number (= fixed) or a kind table -> the canonical ``{"kind": ..., ...}`` dict."""
    if is_number(v):
        return {"kind": "fixed", "value": float(v)}
    if not isinstance(v, dict):
        raise SchemaError(path, f"must be a number or a distribution table with kind (one of "
                                f"{list(DISTRIBUTION_KINDS)}), got {v!r}", where)
    if "kind" not in v:
        raise SchemaError(join_path(path, "kind"), f"missing (one of {list(DISTRIBUTION_KINDS)})", where)
    kind = v["kind"]
    if not isinstance(kind, str) or kind not in DISTRIBUTION_KINDS:
        hint = did_you_mean(kind, DISTRIBUTION_KINDS) if isinstance(kind, str) else ""
        raise SchemaError(join_path(path, "kind"), f"must be one of {list(DISTRIBUTION_KINDS)}, got {kind!r}"
                          + (hint if hint.startswith("; did") else ""), where)
    sec = DISTRIBUTION_KINDS[kind]
    values = decode_table(sec, {k: x for k, x in v.items() if k != "kind"}, path, where,
                          rules=f"distribution.{kind}", extra_keys=("kind",))
    return {"kind": kind, **values}


def _tolerance(f: Field, v: Any, path: str, where: str) -> float | dict[str, float]:
    if isinstance(v, dict):
        check_keys(v, TOLERANCE_GROUPS, path, where)
        element = Field(f.name, "number", gt=f.gt)
        out: dict[str, float] = {}
        for g in TOLERANCE_GROUPS:
            if g not in v:
                raise SchemaError(join_path(path, g), f"missing (a tolerance table gives every group: "
                                                      f"{list(TOLERANCE_GROUPS)})", where)
            out[g] = _float(element, v[g], join_path(path, g), where)
        return out
    if not is_number(v):
        raise SchemaError(path, f"must be {f.expected()}, got {v!r}", where)
    return _float(Field(f.name, "number", gt=f.gt), v, path, where)


def decode_value(f: Field, v: Any, path: str, where: str = "ensemble") -> Value:
    """One value of field ``f`` -> its canonical form (SchemaError naming ``path``)."""
    if v is None:
        if f.nullable:
            return None
        raise SchemaError(path, f"must be {f.expected()}, got None", where)
    t = f.type
    if t in ("bool", "string", "choice", "number", "integer"):
        return _scalar(f, v, path, where)
    if t == "vector":
        return _list(f, v, path, where, f.length)
    if t == "numbers":
        return _list(f, v, path, where, None)
    if t == "distribution":
        return decode_distribution(v, path, where)
    if t == "tolerance":
        return _tolerance(f, v, path, where)
    raise AssertionError(t)  # pragma: no cover


def check_keys(d: Mapping[Any, Any], allowed: Iterable[str], path: str, where: str = "ensemble", *,
               tree: bool = False) -> None:
    """Refuse the first key of ``d`` not in ``allowed`` with a did-you-mean (``tree``: ``d`` is
    a table of the ensemble tree, so a key renamed in version 2 gets its new name as the hint)."""
    from fragmodel.schema.fields import RENAMED

    allowed = tuple(allowed)
    for key in d:
        if key not in allowed:
            p = join_path(path, str(key))
            new = RENAMED.get(p) if tree else None
            hint = (f"; renamed in version 2 of the ensemble tree: use {new}" if new
                    else did_you_mean(key, allowed))
            raise SchemaError(p, f"unknown key{hint}", where)


def number(v: Any, path: str, *, unit: str = "", gt: float | None = None, ge: float | None = None,
           lt: float | None = None, le: float | None = None, where: str = "ensemble") -> float:
    """A finite number within the bounds, as float."""
    return _float(Field(path, "number", unit=unit, gt=gt, ge=ge, lt=lt, le=le), v, path, where)


def integer(v: Any, path: str, *, gt: float | None = None, ge: float | None = None, le: float | None = None,
            where: str = "ensemble") -> int:
    """A whole number (an int, or a float without fraction) within the bounds, as int."""
    # an integer field returns int(v)
    return cast(int, _scalar(Field(path, "integer", gt=gt, ge=ge, le=le), v, path, where))


def boolean(v: Any, path: str, where: str = "ensemble") -> bool:
    return cast(bool, _scalar(Field(path, "bool"), v, path, where))  # a bool field returns v, a bool


def numbers(v: Any, path: str, *, unit: str = "", gt: float | None = None, ge: float | None = None,
            increasing: bool = False, nonempty: bool = False, where: str = "ensemble") -> list[float]:
    """A list of finite numbers (each within the bounds), as floats."""
    out = _list(Field(path, "numbers", unit=unit, gt=gt, ge=ge, increasing=increasing), v, path, where, None)
    if nonempty and not out:
        raise SchemaError(path, f"must be a non-empty list of numbers, got {v!r}", where)
    return out


# ----------------------------------------------------------------------------- tables

def _apply_rules(section: str, values: dict[str, Any], given: frozenset[str], path: str, where: str) -> None:
    for rule in rules_of(section):
        bad = rule.check(values, given)
        if bad is not None:
            key, problem = bad
            raise SchemaError(join_path(path, key) if key else path, problem, where)


def decode_table(sec: Section, d: object, path: str, where: str = "ensemble", *, rules: str | None = None,
                 extra_keys: Sequence[str] = (), spellings: Sequence[Field] = (),
                 require: Sequence[str] = ()) -> dict[str, Any]:
    """The fields of one table: keys checked, values decoded, defaults filled, rules applied.

    Returns the canonical values of the fields (and of the given ``spellings``; the caller
    converts those)."""
    if not isinstance(d, dict):
        raise SchemaError(path, f"must be a table, got {type(d).__name__}", where)
    fields = tuple(sec.fields) + tuple(spellings)
    check_keys(d, tuple(f.name for f in fields) + tuple(sec.keys()[len(sec.fields):]) + tuple(extra_keys),
               path, where, tree=True)
    out: dict[str, Any] = {}
    for f in fields:
        p = join_path(path, f.name)
        if f.name in d:
            out[f.name] = decode_value(f, d[f.name], p, where)
        elif f.required or f.name in require:
            raise SchemaError(p, "missing", where)
        else:
            out[f.name] = copy.deepcopy(f.default)
    given = frozenset(k for k in d if k not in extra_keys)
    _apply_rules(sec.name if rules is None else rules, out, given, path, where)
    return out


def decode_section(name: str, d: Any = MISSING, path: str | None = None, where: str = "ensemble",
                   require: Sequence[str] = ()) -> dict[str, Any]:
    """One section of the tree (``initial``, ``stop``, ``environment``, ``integrator``,
    ``output``) -> its canonical table. ``d`` may be :data:`MISSING` (not given: the defaults,
    or an error for ``stop``); ``require`` names fields that this input format needs (the fly
    format's ``initial.velocity_m_s``)."""
    sec = SECTIONS[name]
    path = name if path is None else path
    if d is MISSING:
        if sec.required:
            raise SchemaError(path, "missing section", where)
        d = {}
        if require:
            raise SchemaError(join_path(path, require[0]), "missing", where)
    spellings = INPUT_SPELLINGS.get(name, ())
    sub = {s.rsplit(".", 1)[-1]: s for s in sec.subsections}
    values = decode_table(sec, {k: v for k, v in d.items() if k not in sub} if isinstance(d, dict) else d,
                          path, where, spellings=spellings, require=require, extra_keys=tuple(sub))
    for key, full in sub.items():
        values[key] = decode_table(SECTIONS[full], d.get(key, {}), join_path(path, key), where, rules=full)
    given = frozenset(d)
    if name == "initial":
        _initial_spellings(values, given)
    elif name == "output":
        _output_spellings(values)
    for f in spellings:
        values.pop(f.name, None)
    return values


def _initial_spellings(values: dict[str, Any], given: frozenset[str]) -> None:
    if values.get("euler_deg") is not None:
        from fragmodel.frames import matrix_to_quat, rotation_matrix_ypr

        yaw, pitch, roll = np.deg2rad(np.asarray(values["euler_deg"], dtype=float))
        values["quaternion"] = [float(x) for x in matrix_to_quat(rotation_matrix_ypr(yaw, pitch, roll).T)]
    elif values.get("attitude") == "identity":
        values["quaternion"] = [1.0, 0.0, 0.0, 0.0]
    if values.get("angular_velocity_body_deg_s") is not None:
        values["angular_velocity_body_rad_s"] = [
            float(x) for x in np.deg2rad(np.asarray(values["angular_velocity_body_deg_s"], dtype=float))]


def _output_spellings(values: dict[str, Any]) -> None:
    every = values.get("drift_station_every_m")
    if every is not None:
        to = values["drift_station_to_m"]
        k = np.arange(1, int(math.floor(to / every + 1e-9)) + 1)
        values["drift_stations_m"] = [float(x) for x in every * k]


def decode_aero(d: object = MISSING, path: str = "aero", where: str = "ensemble") -> dict[str, Any]:
    """The ``aero`` table (``kind`` = table | constant_drag | none, plus ``rate_damping``)."""
    if d is MISSING:
        return dict(AERO_DEFAULT)
    if not isinstance(d, dict):
        raise SchemaError(path, f"must be a table with kind (one of {list(AERO_KINDS)}), got {d!r}", where)
    if "kind" not in d:
        raise SchemaError(join_path(path, "kind"), f"missing (one of {list(AERO_KINDS)})", where)
    kind = d["kind"]
    if not isinstance(kind, str) or kind not in AERO_KINDS:
        hint = did_you_mean(kind, AERO_KINDS) if isinstance(kind, str) else ""
        raise SchemaError(join_path(path, "kind"), f"must be one of {list(AERO_KINDS)}, got {kind!r}"
                          + (hint if hint.startswith("; did") else ""), where)
    values = decode_table(AERO_KINDS[kind], d, path, where, rules=f"aero.{kind}", extra_keys=("kind",))
    return {"kind": kind, **values}


def _top(tree: object, where: str) -> dict[str, Any]:
    if not isinstance(tree, dict):
        raise SchemaError("", f"must be a table (object), got {type(tree).__name__}", where)
    return tree


def decode_ensemble(tree: dict[str, Any], where: str = "ensemble") -> dict[str, Any]:
    """An ensemble tree (version 2; see :mod:`fragmodel.schema`) -> its canonical form.

    Raises
    ------
    SchemaError naming the path of the first refused value (``stop.speed_m_s``,
    ``initial.velocity_m_s[2]``) with what was expected, and a did-you-mean for unknown keys.
    A version-1 spec or API body is refused: pass it through :func:`~fragmodel.schema.upgrade`.
    """
    tree = _top(tree, where)
    if "version" in tree and tree["version"] != SCHEMA_VERSION and not isinstance(tree["version"], bool):
        v = tree["version"]
        if v == 1:
            raise SchemaError("version", "a version-1 ensemble spec: read it with fragmodel.schema.upgrade() "
                                         "(EnsembleSpec.from_dict does)", where)
    top = {f.name: f for f in ENSEMBLE_FIELDS}
    check_keys(tree, tuple(top) + SECTION_NAMES + ("aero",), "", where, tree=True)
    out = decode_table(_TOP, {k: v for k, v in tree.items() if k in top}, "", where, rules="")
    out["version"] = SCHEMA_VERSION
    for name in SECTION_NAMES:
        out[name] = decode_section(name, tree.get(name, MISSING), name, where)
    out["aero"] = decode_aero(tree.get("aero", MISSING), "aero", where)
    return out


_TOP = Section("", ENSEMBLE_FIELDS)


def decode_flight(tree: dict[str, Any], where: str = "flight") -> dict[str, Any]:
    """A flight-configuration tree (``stop``, ``environment``, ``integrator``, ``output`` and
    ``aero.rate_damping``) -> its canonical form ``{stop, environment, integrator, output,
    aero: {rate_damping}}``. An ``aero`` table with a ``kind`` is checked as the ensemble's."""
    tree = _top(tree, where)
    check_keys(tree, FLIGHT_SECTIONS + ("aero",), "", where, tree=True)
    out = {name: decode_section(name, tree.get(name, MISSING), name, where) for name in FLIGHT_SECTIONS}
    aero = tree.get("aero", MISSING)
    if isinstance(aero, dict) and "kind" not in aero:
        check_keys(aero, ("rate_damping",), "aero", where)
        aero = {"kind": "none", **aero}
    out["aero"] = {"rate_damping": decode_aero(aero, "aero", where)["rate_damping"]}
    return out


def canonical_json(tree: dict[str, Any]) -> bytes:
    """Sorted keys, no whitespace, floats by ``repr`` (Python's shortest round-trip form), no
    NaN/inf: the bytes the input hash is taken of. Pass a canonical tree
    (:func:`decode_ensemble` output)."""
    return json.dumps(tree, sort_keys=True, separators=(",", ":"), allow_nan=False,
                      ensure_ascii=True).encode("ascii")
