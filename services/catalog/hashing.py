"""Deterministic input hashes: canonical JSON of a computation's inputs plus the model version.

Two submissions that mean the same thing hash the same: keys are sorted, floats are rounded to
12 significant digits (so ``0.1 + 0.2`` and ``0.3`` agree, and ``1`` and ``1.0`` agree), numpy
scalars and arrays become plain numbers and lists, tuples become lists. ``MODEL_VERSION`` is part
of every hash, so a change of the science invalidates cached results instead of serving them.
"""

from __future__ import annotations

import hashlib
import json
import math
from importlib import metadata
from typing import Any

import numpy as np

FLOAT_SIGNIFICANT_DIGITS = 12


def _package_version() -> str:
    try:
        return metadata.version("fragment-catalogue")
    except metadata.PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        return "0+unknown"


#: Version string of the science code, part of every input hash. Bump the suffix when a result
#: changes without a package version change.
MODEL_VERSION = f"fragmodel-{_package_version()}+catalog1"


def _normalise(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return [_normalise(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int | float):
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"cannot hash a non-finite number ({value!r})")
        if x == 0.0:
            return 0.0  # -0.0 and 0.0 agree
        return float(f"{x:.{FLOAT_SIGNIFICANT_DIGITS}g}")
    if isinstance(value, dict):
        return {str(k): _normalise(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_normalise(v) for v in value]
    raise TypeError(f"cannot hash a value of type {type(value).__name__}")


def canonical_json(value: Any) -> str:
    """The canonical JSON text of ``value`` (sorted keys, normalised floats, no spaces)."""
    return json.dumps(_normalise(value), sort_keys=True, separators=(",", ":"), allow_nan=False)


def input_hash(kind: str, inputs: dict, *, model_version: str = MODEL_VERSION) -> str:
    """SHA-256 (hex) of ``{"kind", "inputs", "model_version"}`` in canonical JSON."""
    doc = {"kind": kind, "inputs": inputs, "model_version": model_version}
    return hashlib.sha256(canonical_json(doc).encode()).hexdigest()


def ensemble_input_hash(
    *,
    fragment_hash: str,
    aero_hash: str | None,
    tree: dict,
    moments_transferred_from_m: list | None = None,
    model_version: str = MODEL_VERSION,
) -> str:
    """The input hash of an ensemble: its fragment's and coefficient table's hashes (``aero_hash``
    None for an analytic model) and ``tree``, the canonical ensemble tree
    (``EnsembleSpec.to_dict()``, i.e. ``fragmodel.schema`` codec output: every field filled with
    its default, unit-suffixed names, ``"version"``), so a request given in the v1 or the v2 body
    shape, or with defaults spelled out, hashes the same. ``moments_transferred_from_m``: the
    table's moments were moved to the centre of mass when flown (issue 9), a different computation.

    The one function used by the service (``services.catalog.ensembles.creation``) and by the
    spec v2 migration (``migrations/versions/2026_12_20_spec_v2.py``) that rewrites stored hashes.
    """
    inputs: dict = {"fragment": fragment_hash, "aero": aero_hash}
    if moments_transferred_from_m is not None:
        inputs["moments_transferred_from_m"] = moments_transferred_from_m
    inputs["spec"] = tree
    return input_hash("ensemble", inputs, model_version=model_version)
