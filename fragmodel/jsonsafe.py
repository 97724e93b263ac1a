"""numpy values to plain JSON values: the one walker for summaries, specs and stored rows.

:func:`to_jsonable` turns dicts, lists, tuples, numpy arrays and numpy scalars into the plain
Python values ``json.dumps(..., allow_nan=False)`` accepts; what to do with NaN and infinities
is the caller's explicit choice (``nonfinite="null"`` for results, where a statistic of no
member is missing; ``"error"`` for inputs, where a non-finite number is a mistake).
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

__all__ = ["to_jsonable"]


def to_jsonable(obj: Any, nonfinite: Literal["null", "error"] = "null", where: str = "value") -> Any:
    """A copy of ``obj`` made of plain JSON values.

    Parameters
    ----------
    obj : nested dicts (keys become ``str``), lists, tuples and numpy arrays (become lists),
        ``bool`` / ``np.bool_`` (-> bool), ``int`` / ``np.integer`` (-> int), ``float`` /
        ``np.floating`` (-> float), other numpy scalars (-> ``.item()``); anything else
        (str, None, ...) is returned as it is
    nonfinite : "null": NaN and +-inf become ``None`` (strict JSON has no NaN); "error": they
        raise ``ValueError`` naming where the value is
    where : the name of ``obj`` in the error message (the path of the value is appended:
        ``spec.config.wind_m_s[1]``)

    Raises
    ------
    ValueError for a non-finite number with ``nonfinite="error"``, or an unknown ``nonfinite``.
    """
    if nonfinite not in ("null", "error"):
        raise ValueError(f"nonfinite must be 'null' or 'error', got {nonfinite!r}")
    return _walk(obj, nonfinite == "error", where)


def _walk(v: Any, strict: bool, where: str) -> Any:
    if isinstance(v, dict):
        return {str(k): _walk(x, strict, f"{where}.{k}") for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_walk(x, strict, f"{where}[{i}]") for i, x in enumerate(v)]
    if isinstance(v, np.ndarray):
        return [_walk(x, strict, f"{where}[{i}]") for i, x in enumerate(v.tolist())]
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        f = float(v)
        if math.isfinite(f):
            return f
        if strict:
            raise ValueError(f"{where}: the non-finite number {f} has no JSON form")
        return None
    if isinstance(v, np.generic):  # np.str_, np.complex_ ...: their Python value
        return _walk(v.item(), strict, where)
    return v
