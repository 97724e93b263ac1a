"""The CFD-corrected surrogate on synthetic data whose correction is known exactly."""

from __future__ import annotations

import numpy as np
import pytest

from fragmodel.aero.build import build_table
from fragmodel.aero.correction import (
    PROVENANCE_CODES,
    corrected_table,
    fit_correction,
    mirror_data,
    newtonian_parts,
    real_spherical_harmonics,
)
from fragmodel.aero.newtonian import compute_coefficients
from fragmodel.aero.table import CoefficientTable
from fragmodel.frames import fibonacci_directions
from fragmodel.geometry.shapes import box, synthetic_fragment
from tests.aero.helpers import centred

MACH = 3.0


fibonacci = fibonacci_directions


@pytest.fixture(scope="module")
def fragment():
    body = centred(synthetic_fragment(3, 0.04))
    return body, float(body.area) / 4, 0.04


def _known_residual(directions, seed=0, l_true=2):
    """A smooth residual field: random harmonic coefficients up to degree l_true, scaled to 0.1."""
    rng = np.random.default_rng(seed)
    basis, _ = real_spherical_harmonics(directions, l_true)
    coef = 0.1 * rng.standard_normal((basis.shape[1], 6)) / basis.shape[1] ** 0.5
    return basis @ coef


def test_real_spherical_harmonics_are_orthonormal():
    # midpoint rule in (theta, phi) with the sin(theta) weight: exact to ~1e-5 at this resolution
    nt, nph = 200, 400
    th = (np.arange(nt) + 0.5) * np.pi / nt
    ph = (np.arange(nph) + 0.5) * 2 * np.pi / nph
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], -1).reshape(-1, 3)
    w = (np.sin(tt) * (np.pi / nt) * (2 * np.pi / nph)).ravel()
    y, deg = real_spherical_harmonics(d, 3)
    gram = (y * w[:, None]).T @ y
    np.testing.assert_allclose(gram, np.eye(16), atol=1e-4,
                               err_msg="real SH must be orthonormal on the sphere")
    assert deg.tolist() == [0] + [1] * 3 + [2] * 5 + [3] * 7


def test_known_smooth_residual_is_recovered_on_held_out_directions(fragment):
    body, area, length = fragment
    train, test = fibonacci(30), fibonacci(301)[::3]
    sur_train = compute_coefficients(body, train, MACH, area, length)
    sur_test = compute_coefficients(body, test, MACH, area, length)
    cfd_train = sur_train + _known_residual(train)
    fit = fit_correction(train, cfd_train, sur_train, kinds=("sh",))
    pred = fit.predict(test, sur_test)
    truth = sur_test + _known_residual(test)
    err = np.max(np.abs(pred - truth))
    assert err < 1e-6, f"a degree-2 residual from 30 directions must be recovered exactly (max error {err})"
    assert fit.l_max >= 2 and fit.cv[fit.chosen]["rmse"] < 1e-6
    assert fit.cv["surrogate"]["rmse"] > 0.01  # the uncorrected surrogate misses by the residual
    # with noise on the "CFD" the held-out error reflects the noise, not zero, and the fit
    # still beats the uncorrected surrogate clearly
    rng = np.random.default_rng(1)
    noisy = cfd_train + 0.005 * rng.standard_normal(cfd_train.shape)
    fit_n = fit_correction(train, noisy, sur_train, kinds=("sh",))
    err_n = np.sqrt(np.mean((fit_n.predict(test, sur_test) - truth) ** 2))
    assert err_n < 0.5 * fit_n.cv["surrogate"]["rmse"] and fit_n.cv[fit_n.chosen]["rmse"] > 0.001


def test_known_pressure_levels_are_recovered(fragment):
    body, area, length = fragment
    d = fibonacci(24)
    sur, base = newtonian_parts(body, d, MACH, area, length)
    np.testing.assert_allclose(sur, compute_coefficients(body, d, MACH, area, length), atol=1e-12)
    assert np.max(np.abs(base)) > 1e-3  # the base pressure matters
    cfd = 0.9 * (sur - base) + 1.6 * base  # stagnation level -10 %, base pressure +60 %
    fit = fit_correction(d, cfd, sur, base, kinds=("physical",))
    np.testing.assert_allclose(fit.scale, [0.9, 1.6], rtol=1e-9)
    assert fit.cv["physical"]["rmse"] < 1e-10
    # among all candidates the selection finds a model with (near) zero held-out error
    auto = fit_correction(d, cfd, sur, base)
    assert auto.kind in ("physical", "physical+sh") and auto.cv[auto.chosen]["rmse"] < 1e-8


def test_mirror_images_of_a_symmetric_body_are_its_coefficients():
    """eq. 3.5-3.8: a box's coefficients at S d are (S F, det(S) S M) of those at d."""
    body = box((0.03, 0.02, 0.012))
    d = fibonacci(7)  # d[3] lies in the xy plane (z = 0): its xy image is itself, kept once
    c = compute_coefficients(body, d, MACH, 1e-4, 0.03)
    md, gid, (mc,) = mirror_data(d, c, planes=["xy", "xz", "yz"])
    assert md.shape == (52, 3) and np.bincount(gid).tolist() == [8, 8, 8, 4, 8, 8, 8]
    np.testing.assert_allclose(mc, compute_coefficients(body, md, MACH, 1e-4, 0.03), atol=1e-10)


def test_corrected_table_provenance_and_values(fragment):
    body, area, length = fragment
    t = build_table(body, [2.0, MACH], 22.5, reference_area_m2=area, reference_length_m=length,
                    symmetry="none")
    im = 1
    grid = t.directions().reshape(-1, 3)
    rng = np.random.default_rng(4)
    pick = rng.choice(grid.shape[0], 25, replace=False)
    sur_nodes = t.coefficients[im].reshape(-1, 6)
    cfd = sur_nodes[pick] + _known_residual(grid[pick], seed=2)
    out = corrected_table(t, {MACH: (grid[pick], cfd)}, kinds=("sh",))
    prov = np.array(out.flags["provenance"])
    assert prov.shape == t.coefficients.shape[:3]
    assert out.flags["provenance_codes"] == {str(k): v for k, v in PROVENANCE_CODES.items()}
    # Mach 2 had no CFD: untouched surrogate
    assert np.all(prov[0] == 2)
    np.testing.assert_array_equal(out.coefficients[0], t.coefficients[0])
    # CFD nodes carry the CFD values; the rest the corrected surrogate = surrogate + residual
    flat = prov[im].reshape(-1)
    # poles: every alpha of a pole row is one direction, so a CFD pole marks the whole row
    assert set(np.flatnonzero(flat == 1)) >= set(pick.tolist())
    got = out.coefficients[im].reshape(-1, 6)
    np.testing.assert_allclose(got, sur_nodes + _known_residual(grid, seed=2), atol=1e-6)
    assert out.method == "newtonian+cfd" and out.parameters["correction"][repr(MACH)]["kind"] == "sh"
    back = CoefficientTable.from_npz_bytes(out.to_npz_bytes())
    assert back.flags["provenance"] == out.flags["provenance"]


def test_bad_inputs_are_refused(fragment):
    body, area, length = fragment
    d = fibonacci(10)
    sur = compute_coefficients(body, d, MACH, area, length)
    with pytest.raises(ValueError, match="at least 4"):
        fit_correction(d[:3], sur[:3], sur[:3])
    with pytest.raises(ValueError, match=r"\(K, 6\)"):
        fit_correction(d, sur[:, :3], sur)
    with pytest.raises(ValueError, match="kinds"):
        fit_correction(d, sur, sur, sur * 0, kinds=("spline",))
    t = build_table(body, MACH, 45.0, reference_area_m2=area, reference_length_m=length)
    with pytest.raises(ValueError, match="Mach 4"):
        corrected_table(t, {4.0: (d, sur)})
