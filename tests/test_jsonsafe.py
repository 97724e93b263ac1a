"""fragmodel.jsonsafe.to_jsonable: numpy in, plain JSON out; non-finite numbers by choice."""

import json
import math

import numpy as np
import pytest

from fragmodel.jsonsafe import to_jsonable


def test_numpy_values_become_plain_python():
    doc = {1: np.arange(3), "b": (np.float32(0.5), np.bool_(True), np.int16(-2)), "s": np.str_("x"),
           "m": np.array([[1.5, 2.0]]), "none": None, "t": "text"}
    out = to_jsonable(doc)
    assert out == {"1": [0, 1, 2], "b": [0.5, True, -2], "s": "x", "m": [[1.5, 2.0]], "none": None,
                   "t": "text"}
    assert type(out["b"][1]) is bool and type(out["b"][2]) is int and type(out["m"][0][0]) is float
    assert type(out["s"]) is str
    json.dumps(out, allow_nan=False)


def test_floats_are_kept_bit_for_bit():
    x = np.array([0.1 + 0.2, 1e-300, -0.0, np.nextafter(1.0, 2.0)])
    out = to_jsonable(x)
    assert [v.hex() for v in out] == [float(v).hex() for v in x]


def test_nonfinite_null_or_error_with_the_path():
    doc = {"a": [1.0, {"b": np.array([0.0, np.nan])}], "c": float("inf")}
    assert to_jsonable(doc) == {"a": [1.0, {"b": [0.0, None]}], "c": None}
    with pytest.raises(ValueError, match=r"spec\.a\[1\]\.b\[1\]: the non-finite number nan"):
        to_jsonable(doc, nonfinite="error", where="spec")
    with pytest.raises(ValueError, match="nonfinite must be"):
        to_jsonable(doc, nonfinite="drop")
    assert math.isnan(doc["a"][1]["b"][1]), "the input is not modified"
