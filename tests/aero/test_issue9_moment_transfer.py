"""Issue 9 item 7: the moment transfer is a property of the table and the fragment
(``fragmodel.aero.table_for_fragment``), with a warning for a CSV that gives no moment centre."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from fragmodel.aero import CoefficientTable, MomentCenterWarning, direction_grid, table_for_fragment
from fragmodel.geometry import Fragment


def _table(moment_center, flags=None) -> CoefficientTable:
    a, b = direction_grid(30.0)
    coef = np.zeros((1, a.size, b.size, 6))
    coef[..., 0:3] = [-1.0, 0.5, 0.25]  # the same force everywhere, no moment about moment_center
    return CoefficientTable(mach=[3.0], alpha_deg=a, beta_deg=b, coefficients=coef, reference_area_m2=1e-4,
                            reference_length_m=0.02, moment_center_m=moment_center, flags=flags or {})


def _fragment(com):
    return Fragment.from_mass_properties(0.01, np.diag([1e-6, 2e-6, 2.5e-6]), center_of_mass_m=com,
                                         characteristic_length_m=0.02)


def test_transfer_is_the_exact_cross_product():
    """M_cm = M_P + (r_P - r_cm) x F: with arm (0.01, 0, 0) m over L_r = 0.02 m and C_F = (-1, 0.5,
    0.25), C_M = (0.5, 0, 0) x C_F = (0, -0.125, 0.25), exactly (products of binary fractions)."""
    moved = table_for_fragment(_table([0.01, 0.0, 0.0]), _fragment([0.0, 0.0, 0.0]))
    assert np.array_equal(moved.coefficients[0, 3, 2, 3:6], [0.0, -0.125, 0.25])
    assert np.array_equal(moved.moment_center_m, [0.0, 0.0, 0.0])
    assert moved.flags["moments_transferred_from_m"] == [0.01, 0.0, 0.0]
    assert table_for_fragment(moved, _fragment([0.0, 0.0, 0.0])) is moved, "idempotent"


def test_a_defaulted_moment_center_off_the_centre_of_mass_warns():
    t = _table([0.0, 0.0, 0.0], flags={"moment_center_defaulted": True})
    with pytest.warns(MomentCenterWarning, match="mesh origin"):
        table_for_fragment(t, _fragment([0.003, 0.0, 0.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table_for_fragment(t, _fragment([0.0, 0.0, 0.0]))  # the origin is the centre of mass: silent
        table_for_fragment(_table([0.0, 0.0, 0.0]), _fragment([0.003, 0.0, 0.0]))  # given explicitly: silent


def test_a_csv_without_the_line_is_marked_defaulted(tmp_path):
    from fragmodel.aero.csvio import read_csv

    t = _table([0.0, 0.0, 0.0])
    t.to_csv(tmp_path / "t.csv")
    text = (tmp_path / "t.csv").read_text()
    assert "moment_center_defaulted" not in read_csv(tmp_path / "t.csv").flags
    (tmp_path / "u.csv").write_text("".join(ln for ln in text.splitlines(True) if "moment_center" not in ln))
    assert read_csv(tmp_path / "u.csv").flags["moment_center_defaulted"] is True


def test_the_old_import_path_still_works():
    from fragmodel.flight.toml import moments_about_center_of_mass

    assert moments_about_center_of_mass is table_for_fragment.__globals__["moments_about_center_of_mass"]
