"""``SchemaError`` (a ValueError naming the field path) and the did-you-mean hint."""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["SchemaError", "did_you_mean", "join_path", "toml_location"]


class SchemaError(ValueError):
    """A refused value of the ensemble tree.

    Attributes
    ----------
    path : str, the field's path in the tree ("stop.speed_m_s", "initial.velocity_m_s[2]",
        "" for the whole tree)
    problem : str, what is wrong and what was expected ("must be positive (m/s), got -1")
    where : str, what the tree is ("ensemble", a file...), used when ``path`` is empty

    ``str(error)`` is ``"<path>: <problem>"``.
    """

    def __init__(self, path: str, problem: str, where: str = "ensemble") -> None:
        self.path = path
        self.problem = problem
        self.where = where
        head = path or where
        super().__init__(f"{head}: {problem}" if head else problem)

    def __reduce__(self) -> tuple[type[SchemaError], tuple[str, str, str]]:
        return (type(self), (self.path, self.problem, self.where))


def did_you_mean(key: object, allowed: Iterable[object]) -> str:
    """``"; did you mean 'n'?"`` for a close match among ``allowed``, else the list of them."""
    names = [str(a) for a in allowed]
    close = difflib.get_close_matches(str(key), names, n=1)
    if close:
        return f"; did you mean {close[0]!r}?"
    return f"; expected one of {sorted(names)}"


def join_path(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else str(key)


def toml_location(path: str, top: str = "top level") -> str:
    """A tree path as a TOML file names it: ``stop.speed_m_s`` -> ``[stop] speed_m_s``,
    ``integrator.atol.position_m`` -> ``[integrator.atol] position_m``, ``stop`` -> ``[stop]``,
    a top-level key ``n`` or ``scale.low`` -> ``[<top>] n``, ``[<top>] scale.low``."""
    first = path.split(".", 1)[0].split("[", 1)[0]
    if first not in _SECTIONS:
        return f"[{top}] {path}" if path else f"[{top}]"
    if path in _TABLES:
        return f"[{path}]"
    head, _, last = path.rpartition(".")
    return f"[{head}] {last}"


_SECTIONS = ("initial", "stop", "environment", "integrator", "output", "aero")
_TABLES = _SECTIONS + ("integrator.control", "integrator.rtol", "integrator.atol")
