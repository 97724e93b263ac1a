"""Hypothesis strategies of ensemble trees, valid and not: values inside and outside the bounds,
wrong types (strings, bool for a number, null, lists, tables), unknown and misspelled keys,
missing sections, nested distributions and aero kinds, the fly format's input spellings.

Generated from the schema's field table (names, types, bounds), so every field is exercised; the
values are JSON values (what a request body can hold)."""

from __future__ import annotations

from hypothesis import strategies as st

from fragmodel.schema import fields as F

_JUNK = st.one_of(
    st.booleans(),
    st.none(),
    st.text(max_size=4),
    st.sampled_from(["10", "1e3", "true", "", "rk4", "fixed", "none", "table"]),
    st.integers(min_value=-(2 ** 70), max_value=2 ** 70),
    st.floats(allow_nan=False, allow_infinity=False, width=64),
    st.lists(st.floats(-10, 10), max_size=4),
    st.just({}),
    st.dictionaries(st.sampled_from(["kind", "value", "x"]), st.integers(0, 3), max_size=2),
)


def _misspell(name: str) -> st.SearchStrategy:
    """A key close to ``name`` (one character dropped, doubled or swapped) or unrelated."""
    n = len(name)
    return st.one_of(
        st.integers(0, n - 1).map(lambda i: name[:i] + name[i + 1:]),
        st.integers(0, n - 1).map(lambda i: name[:i] + name[i] + name[i:]),
        st.integers(0, max(0, n - 2)).map(lambda i: name[:i] + name[i + 1:i + 2] + name[i:i + 1]
                                          + name[i + 2:]),
        st.sampled_from(["bogus", "speed_kmh", "omega_body_rad_s", "config", "sampling"]),
    ).filter(lambda k: k != name)


def _edge_numbers(f: F.Field) -> st.SearchStrategy:
    edges = [x for x in (f.gt, f.ge, f.lt, f.le) if x is not None]
    around = [v for e in edges for v in (e, e - 1e-9, e + 1e-9, e - 1, e + 1, int(e), int(e) - 1, int(e) + 1)]
    return st.sampled_from(around or [0, -1, 1])


def _number_in(f: F.Field, integer: bool = False) -> st.SearchStrategy:
    lo = f.gt if f.gt is not None else f.ge
    hi = f.lt if f.lt is not None else f.le
    if integer:
        lo_i = None if lo is None else int(lo) + (1 if f.gt is not None else 0)
        hi_i = None if hi is None else int(hi) - (1 if f.lt is not None else 0)
        ints = st.integers(min_value=lo_i if lo_i is not None else -1000,
                           max_value=hi_i if hi_i is not None else 10 ** 6)
        return st.one_of(ints, ints.map(float))
    floats = st.floats(min_value=lo, max_value=hi, exclude_min=f.gt is not None, exclude_max=f.lt is not None,
                       allow_nan=False, allow_infinity=False)
    ints = st.integers(min_value=int(lo) + 1 if lo is not None else -1000,
                       max_value=int(hi) - 1 if hi is not None else 1000)
    return st.one_of(floats, ints) if (hi is None or lo is None or hi - lo > 2) else floats


def good(f: F.Field, clean: bool = True) -> st.SearchStrategy:
    """A value the field's type and bounds accept (cross-field rules may still refuse it)."""
    t = f.type
    if t == "number":
        s = _number_in(f)
    elif t == "integer":
        s = _number_in(f, integer=True)
    elif t == "bool":
        s = st.booleans()
    elif t == "string":
        s = st.text(max_size=(f.max_length or 20) + 2)
    elif t == "choice":
        s = st.sampled_from(f.choices)
    elif t == "vector":
        element = st.one_of(st.floats(-1e4, 1e4), st.integers(-10, 10))
        s = st.lists(element, min_size=f.length, max_size=f.length)
    elif t == "numbers":
        element = _number_in(F.Field(f.name, "number", gt=f.gt, ge=f.ge, le=1e4 if f.le is None else f.le))
        s = st.lists(element, max_size=4)
        if f.increasing:
            s = st.one_of(s.map(lambda v: sorted(set(v))), s)
    elif t == "distribution":
        s = distributions(clean)
    elif t == "tolerance":
        s = st.one_of(_number_in(f), tolerance_tables(f, clean))
    else:  # pragma: no cover
        raise AssertionError(t)
    return st.one_of(s, st.none()) if f.nullable else s


def value(f: F.Field, clean: bool = False) -> st.SearchStrategy:
    """``clean``: a good value; else mostly good values, sometimes edges of the bounds, sometimes
    anything."""
    if clean:
        return good(f, True)
    bad = [_JUNK]
    if f.type in ("number", "integer", "tolerance"):
        bad.append(_edge_numbers(f))
    if f.type == "vector":
        bad.append(st.lists(st.one_of(st.floats(-10, 10), _JUNK), min_size=0, max_size=5))
    return st.one_of(good(f, False), good(f, False), good(f, False), *bad)


def tolerance_tables(f: F.Field, clean: bool = False) -> st.SearchStrategy:
    number = _number_in(F.Field(f.name, "number", gt=f.gt))
    if clean:
        return st.fixed_dictionaries({g: number for g in F.TOLERANCE_GROUPS})
    groups = {g: st.one_of(number, _edge_numbers(f), _JUNK) for g in F.TOLERANCE_GROUPS}
    full = st.fixed_dictionaries(groups)
    partial = st.fixed_dictionaries({}, optional=groups)
    return st.one_of(full, full, partial)


def table(sec: F.Section, extra: dict | None = None, spellings=(), clean: bool = False) -> st.SearchStrategy:
    """A table of ``sec``'s keys (each optional; required ones usually present), sometimes with
    an unknown or misspelled key (``clean``: good values, required keys present, no other key)."""
    required = {f.name: value(f, clean) for f in sec.fields if f.required}
    optional = {f.name: value(f, clean) for f in tuple(sec.fields) + tuple(spellings) if not f.required}
    optional.update(extra or {})
    base = st.fixed_dictionaries(required, optional=optional)
    if clean:
        return base
    maybe_missing = st.fixed_dictionaries({}, optional={**required, **optional})
    keys = [f.name for f in sec.fields] or ["kind"]
    typo = st.tuples(base, st.sampled_from(keys).flatmap(_misspell), _JUNK).map(
        lambda t: {**t[0], t[1]: t[2]})
    return st.one_of(base, base, base, base, maybe_missing, typo)


def distributions(clean: bool = False) -> st.SearchStrategy:
    kinds = [table(sec, clean=clean).map(lambda d, k=kind: {"kind": k, **d})
             for kind, sec in F.DISTRIBUTION_KINDS.items()]
    numbers_ = st.one_of(st.floats(-10, 1e5), st.integers(-5, 10 ** 5))
    if clean:
        return st.one_of(numbers_, *kinds)
    wrong = st.one_of(st.sampled_from(["fixd", "gauss", "Uniform"]), _JUNK)
    wrong_kind = st.fixed_dictionaries({"kind": wrong}, optional={"value": st.floats(0, 10)})
    no_kind = st.fixed_dictionaries({"value": st.floats(0, 10)})
    return st.one_of(numbers_, *kinds, wrong_kind, no_kind)


def aero(clean: bool = False) -> st.SearchStrategy:
    kinds = [table(sec, clean=clean).map(lambda d, k=kind: {"kind": k, **d})
             for kind, sec in F.AERO_KINDS.items()]
    if clean:
        return st.one_of(*kinds)
    return st.one_of(*kinds, st.fixed_dictionaries({"kind": _JUNK}), st.just({}), _JUNK)


def section(name: str, clean: bool = False) -> st.SearchStrategy:
    sec = F.SECTIONS[name]
    extra = {}
    control = table(F.SECTIONS["integrator.control"], clean=clean)
    if name == "integrator":
        extra["control"] = control if clean else st.one_of(control, _JUNK)
    t = table(sec, extra, F.INPUT_SPELLINGS.get(name, ()), clean)
    return t if clean else st.one_of(t, t, _JUNK)


def _tree(clean: bool) -> st.SearchStrategy:
    top = {f.name: value(f, clean) for f in F.ENSEMBLE_FIELDS}
    n = top.pop("n")
    sections = {name: section(name, clean) for name in F.SECTION_NAMES}
    stop = sections.pop("stop")
    usual = st.fixed_dictionaries({"n": n, "stop": stop}, optional={**top, **sections, "aero": aero(clean)})
    if clean:
        return usual
    sparse = st.fixed_dictionaries({}, optional={"n": n, "stop": stop, **top, **sections, "aero": aero()})
    names = [f.name for f in F.ENSEMBLE_FIELDS] + list(F.SECTION_NAMES)
    typo = st.tuples(usual, st.sampled_from(names).flatmap(_misspell), _JUNK).map(
        lambda t: {**t[0], t[1]: t[2]})
    return st.one_of(usual, usual, sparse, typo)


def _field_paths() -> list:
    """(path, field) of every field of the tree, nested tables included."""
    out = [((f.name,), f) for f in F.ENSEMBLE_FIELDS]
    for name in F.SECTION_NAMES:
        out += [((name, f.name), f) for f in F.SECTIONS[name].fields + F.INPUT_SPELLINGS.get(name, ())]
    out += [(("integrator", "control", f.name), f) for f in F.SECTIONS["integrator.control"].fields]
    for kind, sec in F.AERO_KINDS.items():
        out += [(("aero", kind, f.name), f) for f in sec.fields]
    return out


FIELD_PATHS = _field_paths()


def _set_field(tree: dict, data) -> dict:
    """A clean tree with one field set to an edge of its bounds, junk or another good value."""
    import copy

    t = copy.deepcopy(tree)
    path, f = data.draw(st.sampled_from(FIELD_PATHS))
    if path[0] == "aero":
        same = t.get("aero", {}).get("kind") == path[1]
        t["aero"] = {"kind": path[1], **(t["aero"] if same else {})}
        path = ("aero", path[2])
    target = t
    for k in path[:-1]:
        target = target.setdefault(k, {})
    choices = [_JUNK, good(f, False)]
    if f.type in ("number", "integer", "tolerance"):
        choices.insert(0, _edge_numbers(f))
    if f.type == "numbers":
        choices.insert(0, st.lists(_edge_numbers(f), min_size=1, max_size=3))
    target[path[-1]] = data.draw(st.one_of(*choices))
    return t


def _mutate(tree: dict, data) -> dict:
    """One change somewhere in a clean tree: a value replaced by junk, a key dropped or misspelled."""
    import copy

    t = copy.deepcopy(tree)
    target = t
    while True:
        keys = sorted(target)
        if not keys:
            break
        k = data.draw(st.sampled_from(keys))
        if isinstance(target[k], dict) and data.draw(st.booleans()):
            target = target[k]
            continue
        how = data.draw(st.sampled_from(["junk", "drop", "misspell"]))
        if how == "junk":
            target[k] = data.draw(_JUNK)
        elif how == "drop":
            del target[k]
        else:
            target[data.draw(_misspell(k))] = target.pop(k)
        break
    return t


def trees() -> st.SearchStrategy:
    """Whole trees: clean ones (good values; the rules may still refuse some), clean ones with one
    change, and dirty ones (any field may be junk, an edge of its bounds, misspelled, missing)."""
    clean = _tree(True)
    mutated = st.tuples(clean, st.data()).map(lambda t: _mutate(t[0], t[1]))
    one_field = st.tuples(clean, st.data()).map(lambda t: _set_field(t[0], t[1]))
    return st.one_of(clean, clean, one_field, one_field, one_field, mutated, _tree(False))
