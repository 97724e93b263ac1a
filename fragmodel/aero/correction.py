"""A CFD-corrected surrogate: CFD at K flow directions, the Newtonian surrogate everywhere else.

CFD costs minutes per orientation, so a catalogue cannot afford it at the thousands of
directions of a table; the surrogate is free but wrong by an amount only CFD can tell. This
module fits a correction of the surrogate to K CFD directions (K from ~20), measures it on
held-out CFD directions, and fills a whole table.

Models (all linear least squares, per Mach number)
--------------------------------------------------
``"physical"``: ``C = a W(d) + b B(d)``, with W the surrogate's windward (impact) part and B its
    base-pressure part (``C_newton = W + B``; both from :func:`newtonian_parts`). Two numbers
    for all six coefficients of all directions: ``a`` rescales the stagnation pressure level
    (modified Newtonian's Cp_max), ``b`` the base pressure. Robust with few directions; cannot
    change the direction dependence (e.g. the side-to-drag ratio at fixed a/b) beyond that.
``"sh"``: the residual ``C_cfd - C_newton`` of each coefficient as a smooth field over the sphere
    of directions: real spherical harmonics up to degree ``l_max`` with a roughness penalty
    ``lambda * (l (l + 1))^2`` on each degree-l coefficient (a thin-plate prior: degree 0 is
    free, high degrees cost most). ``(l_max + 1)^2`` numbers per coefficient.
``"physical+sh"``: the physical model, then the smooth field on what it leaves.

Selection: each model (and each ``l_max``, ``lambda`` of the harmonic ones) is scored by
leave-one-out cross-validation over the CFD directions -- every direction is predicted by a
fit that has not seen it (nor its mirror images, when symmetry planes are used to mirror the
data) -- and the lowest root-mean-square held-out error over all six coefficients wins. The
uncorrected surrogate's error on the same directions is reported beside it. Why these models:
the pressure forces of a blunt body at supersonic speed are set by the stagnation and base
pressure levels (Newtonian theory gets the shape of the windward distribution roughly right and
the base level poorly), so two scalars capture the first-order disagreement; what remains
depends on the direction smoothly except near shadow changes, which low-degree harmonics
follow without chasing noise; cross-validation decides between them on the data rather than
by taste.

Table (:func:`corrected_table`): nodes that are CFD directions keep the CFD values
(provenance 1); all others get the corrected surrogate (0); Mach layers without CFD keep the
surrogate (2). ``flags["provenance"]`` is the (n_mach, n_alpha, n_beta) code array,
``flags["provenance_codes"]`` names the codes, and ``parameters["correction"]`` records every
Mach layer's model, parameters and held-out errors.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.special import sph_harm_y

from fragmodel.aero.symmetry import PLANE_NORMAL_AXIS
from fragmodel.aero.table import CoefficientTable

__all__ = ["real_spherical_harmonics", "newtonian_parts", "CorrectionFit", "fit_correction",
           "corrected_table", "PROVENANCE_CODES", "mirror_data"]

PROVENANCE_CODES = {0: "corrected_surrogate", 1: "cfd", 2: "surrogate"}
KINDS = ("physical", "sh", "physical+sh")


def real_spherical_harmonics(directions, l_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal real spherical harmonics of unit directions.

    Parameters
    ----------
    directions : (n, 3) float (normalised here)
    l_max : int >= 0

    Returns
    -------
    basis : (n, (l_max + 1)^2) float ; degree : ((l_max + 1)^2,) int, the l of each column
    """
    d = np.atleast_2d(np.asarray(directions, dtype=float))
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    theta = np.arccos(np.clip(d[:, 2], -1.0, 1.0))
    phi = np.arctan2(d[:, 1], d[:, 0])
    cols, deg = [], []
    for ell in range(int(l_max) + 1):
        for m in range(-ell, ell + 1):
            y = sph_harm_y(ell, abs(m), theta, phi)
            if m == 0:
                cols.append(y.real)
            elif m > 0:
                cols.append(math.sqrt(2.0) * (-1) ** m * y.real)
            else:
                cols.append(math.sqrt(2.0) * (-1) ** m * y.imag)
            deg.append(ell)
    return np.stack(cols, axis=1), np.array(deg)


def newtonian_parts(body_mesh, directions, mach: float, reference_area_m2: float, reference_length_m: float,
                    options=None) -> tuple[np.ndarray, np.ndarray]:
    """The surrogate's coefficients and their base-pressure part at directions.

    The Newtonian model is linear in the base pressure coefficient Cp_b (leeward and shadowed
    panels carry Cp_b, the others do not depend on it), so ``base = C(Cp_b) - C(0)``.

    Returns
    -------
    total : (n, 6) ; base : (n, 6) (``total - base`` is the windward part)
    """
    from dataclasses import replace

    from fragmodel.aero.newtonian import NewtonianOptions, base_pressure_coefficient, compute_coefficients

    o = NewtonianOptions.from_dict(options) if not isinstance(options, NewtonianOptions) else options
    cpb = base_pressure_coefficient(mach, o)
    total = compute_coefficients(body_mesh, directions, mach, reference_area_m2, reference_length_m,
                                 replace(o, base_pressure_coefficient=cpb))
    windward = compute_coefficients(body_mesh, directions, mach, reference_area_m2, reference_length_m,
                                    replace(o, base_pressure_coefficient=0.0))
    return total, total - windward


def _group(planes) -> list[tuple[np.ndarray, float]]:
    planes = list(dict.fromkeys(planes or ()))
    out = []
    for r in range(len(planes) + 1):
        for e in itertools.combinations(planes, r):
            s = np.diag([-1.0 if any(PLANE_NORMAL_AXIS[p] == ax for p in e) else 1.0 for ax in range(3)])
            out.append((s, (-1.0) ** len(e)))
    return out


def _mirror_coeffs(c: np.ndarray, s: np.ndarray, det: float) -> np.ndarray:
    return np.concatenate([c[..., :3] @ s.T, det * (c[..., 3:] @ s.T)], axis=-1)


def mirror_data(directions, *arrays, planes=()) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Add the mirror images of data points under grid-aligned symmetry planes (eq. 3.5-3.8).

    Returns ``(directions, group_id, arrays)``: each input point and its images, ``group_id``
    the index of the original point (for leave-one-group-out validation). Images that coincide
    with their original (a direction on the mirror plane) are kept once.
    """
    d = np.asarray(directions, dtype=float)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    dirs: list[np.ndarray] = []
    gid: list[int] = []
    outs: list[list[np.ndarray]] = [[] for _ in arrays]
    for s, det in _group(planes):
        sd = d @ s.T
        for i in range(d.shape[0]):
            if any(np.allclose(sd[i], dd, atol=1e-9) for dd, g in zip(dirs, gid, strict=True) if g == i):
                continue
            dirs.append(sd[i])
            gid.append(i)
            for k, a in enumerate(arrays):
                outs[k].append(_mirror_coeffs(np.asarray(a, dtype=float)[i], s, det))
    return np.array(dirs), np.array(gid), [np.array(o) for o in outs]


@dataclass
class CorrectionFit:
    """A fitted correction; :meth:`predict` applies it to surrogate values at any directions.

    Attributes
    ----------
    kind : "none", "physical", "sh" or "physical+sh"
    scale : (2,) float, (a, b) of the physical part ((1, 1) when not used)
    l_max : int or None ; ridge : float or None
    sh_coefficients : ((l_max+1)^2, 6) float or None, the residual field per coefficient
    cv : dict, held-out (leave-one-out) errors of every candidate and of the uncorrected
        surrogate: ``{"surrogate": {...}, "<kind> l=<l_max> lambda=<ridge>": {...}, ...}``,
        each with ``rmse`` (all six coefficients), ``rmse_per_coefficient`` (6,), ``max_abs``
    chosen : str, the key of ``cv`` that was selected
    n_directions : int, CFD directions used (before mirroring)
    """

    kind: str
    scale: np.ndarray
    l_max: int | None
    ridge: float | None
    sh_coefficients: np.ndarray | None
    cv: dict = field(default_factory=dict)
    chosen: str = ""
    n_directions: int = 0

    def predict(self, directions, surrogate, base_part=None) -> np.ndarray:
        """Corrected coefficients (n, 6) from the surrogate's (n, 6) (and its base part)."""
        s = np.atleast_2d(np.asarray(surrogate, dtype=float))
        out = s.copy()
        if self.kind in ("physical", "physical+sh"):
            if base_part is None:
                raise ValueError(f"correction kind {self.kind!r} needs the surrogate's base_part")
            b = np.atleast_2d(np.asarray(base_part, dtype=float))
            out = self.scale[0] * (s - b) + self.scale[1] * b
        if self.kind in ("sh", "physical+sh"):
            assert self.l_max is not None, "a spherical-harmonic correction has an l_max"
            basis, _ = real_spherical_harmonics(directions, self.l_max)
            out = out + basis @ self.sh_coefficients
        return out

    def summary(self) -> dict:
        """JSON-ready description (for a table's parameters)."""
        return {"kind": self.kind, "scale_windward_base": [float(x) for x in self.scale],
                "l_max": self.l_max, "ridge": self.ridge, "chosen": self.chosen,
                "n_directions": self.n_directions,
                "sh_coefficients": None if self.sh_coefficients is None else self.sh_coefficients.tolist(),
                "cv": self.cv}


def _fit_physical(cfd, sur, base):
    w = (sur - base).ravel()
    b = base.ravel()
    a_mat = np.stack([w, b], axis=1)
    sol, *_ = np.linalg.lstsq(a_mat, cfd.ravel(), rcond=None)
    return sol


def _fit_sh(directions, resid, l_max, ridge):
    basis, deg = real_spherical_harmonics(directions, l_max)
    pen = ridge * (deg * (deg + 1.0)) ** 2 + 1e-12
    lhs = basis.T @ basis + np.diag(pen) * basis.shape[0]
    return np.linalg.solve(lhs, basis.T @ resid)


def _fit(kind, directions, cfd, sur, base, l_max, ridge) -> CorrectionFit:
    scale = np.array([1.0, 1.0])
    out = sur
    if kind in ("physical", "physical+sh"):
        scale = _fit_physical(cfd, sur, base)
        out = scale[0] * (sur - base) + scale[1] * base
    coefs = None
    if kind in ("sh", "physical+sh"):
        coefs = _fit_sh(directions, cfd - out, l_max, ridge)
    return CorrectionFit(kind=kind, scale=scale, l_max=l_max if coefs is not None else None,
                         ridge=ridge if coefs is not None else None, sh_coefficients=coefs)


def _errors(err: np.ndarray) -> dict:
    return {"rmse": float(np.sqrt(np.mean(err**2))),
            "rmse_per_coefficient": [float(x) for x in np.sqrt(np.mean(err**2, axis=0))],
            "max_abs": float(np.max(np.abs(err)))}


def fit_correction(directions, cfd, surrogate, base_part=None, *, kinds=KINDS, l_max_values=(0, 1, 2, 3, 4),
                   ridge_values=(0.0, 1e-4, 1e-3, 1e-2, 1e-1), symmetry_planes=()) -> CorrectionFit:
    """Fit and select a correction of the surrogate to CFD coefficients (see the module text).

    Parameters
    ----------
    directions : (K, 3) float, body-axis flight directions of the CFD runs
    cfd : (K, 6) float, CFD coefficients there
    surrogate : (K, 6) float, the surrogate's coefficients at the same directions
    base_part : (K, 6) float or None, the surrogate's base-pressure part
        (:func:`newtonian_parts`); without it only ``"sh"`` is tried
    kinds : candidate models
    l_max_values, ridge_values : the harmonic candidates (degree above what the data can
        determine is allowed: the ridge and the cross-validation keep it in check)
    symmetry_planes : grid-aligned mirror planes of the body ("yz", "xz", "xy"): each CFD point
        also stands for its mirror images (left out together in the validation)

    Returns
    -------
    CorrectionFit (the selected model refitted on all data; ``cv`` holds every candidate's
    held-out error and the uncorrected surrogate's)
    """
    d = np.asarray(directions, dtype=float)
    cfd = np.asarray(cfd, dtype=float)
    sur = np.asarray(surrogate, dtype=float)
    k = d.shape[0]
    if d.ndim != 2 or d.shape[1] != 3 or cfd.shape != (k, 6) or sur.shape != (k, 6):
        raise ValueError(f"directions must be (K, 3) and cfd, surrogate (K, 6); got {d.shape}, {cfd.shape}, "
                         f"{sur.shape}")
    if k < 4:
        raise ValueError(f"need at least 4 CFD directions to fit and validate a correction, got {k}")
    if not (np.all(np.isfinite(cfd)) and np.all(np.isfinite(sur)) and np.all(np.isfinite(d))):
        raise ValueError("directions, cfd and surrogate must be finite")
    if base_part is None:
        kinds = [x for x in kinds if x == "sh"]
        base = np.zeros_like(sur)
    else:
        base = np.asarray(base_part, dtype=float)
        if base.shape != (k, 6):
            raise ValueError(f"base_part must have shape ({k}, 6), got {base.shape}")
    unknown = [x for x in kinds if x not in KINDS]
    if unknown or not kinds:
        raise ValueError(f"kinds must be a non-empty subset of {KINDS}, got {list(kinds)}")
    dd, gid, (cc, ss, bb) = mirror_data(d, cfd, sur, base, planes=symmetry_planes)

    candidates: list[tuple[str, int | None, float | None]] = []
    for kind in kinds:
        if kind == "physical":
            candidates.append((kind, None, None))
        else:
            candidates += [(kind, lm, r) for lm in l_max_values for r in ridge_values]
    cv = {"surrogate": _errors(cfd - sur)}
    best: tuple[str, str, int | None, float | None] | None = None
    for kind, lm, r in candidates:
        pred = np.zeros_like(cfd)
        for i in range(k):
            train = gid != i
            fit = _fit(kind, dd[train], cc[train], ss[train], bb[train], lm, r)
            pred[i] = fit.predict(d[i:i + 1], sur[i:i + 1], base[i:i + 1])[0]
        key = kind if lm is None else f"{kind} l={lm} lambda={r:g}"
        cv[key] = _errors(cfd - pred)
        if best is None or cv[key]["rmse"] < cv[best[0]]["rmse"] - 1e-15:
            best = (key, kind, lm, r)
    if best is None:
        raise ValueError("no correction candidate could be fitted")
    key, kind, lm, r = best
    fit = _fit(kind, dd, cc, ss, bb, lm, r)
    fit.cv, fit.chosen, fit.n_directions = cv, key, k
    return fit


def corrected_table(surrogate_table: CoefficientTable, cfd_by_mach: dict, *,
                    base_table: CoefficientTable | None = None,
                    symmetry_planes=None, match_tol_deg: float = 1e-3, **fit_options) -> CoefficientTable:
    """The whole table: CFD at its directions, the corrected surrogate elsewhere.

    Parameters
    ----------
    surrogate_table : CoefficientTable of the surrogate (e.g. ``build_table(..., "newtonian")``)
    cfd_by_mach : ``{mach: (directions (K, 3), coefficients (K, 6))}``; each mach must be one
        of the table's (to 1e-9)
    base_table : CoefficientTable of the surrogate's base-pressure part on the same grid
        (``newtonian_parts`` at ``table.directions()``), enabling the physical models; the
        surrogate values at the CFD directions are then interpolated from both tables, so
        CFD directions on grid nodes are best (exact)
    symmetry_planes : default the table's ``flags["symmetry_planes"]``
    match_tol_deg : a grid node within this angle of a CFD direction (or of its mirror image)
        takes the CFD value
    fit_options : passed to :func:`fit_correction`

    Returns
    -------
    CoefficientTable with ``method = surrogate.method + "+cfd"``, flags ``provenance`` and
    ``provenance_codes``, and ``parameters["correction"]`` (per Mach layer: the fit summary).
    """
    t = surrogate_table
    planes = t.flags.get("symmetry_planes", []) if symmetry_planes is None else list(symmetry_planes)
    if base_table is not None and base_table.coefficients.shape != t.coefficients.shape:
        raise ValueError("base_table must be on the same (mach, alpha, beta) grid as the surrogate table")
    grid_d = t.directions().reshape(-1, 3)
    coefs = t.coefficients.copy()
    prov = np.full(coefs.shape[:3], 2, dtype=int)
    report = {}
    cos_tol = math.cos(math.radians(match_tol_deg))
    for mach, (dirs, cfd) in sorted(cfd_by_mach.items()):
        hits = np.flatnonzero(np.abs(t.mach - float(mach)) < 1e-9)
        if hits.size != 1:
            raise ValueError(f"CFD at Mach {mach} but the table has Mach {t.mach.tolist()}")
        im = int(hits[0])
        dirs = np.asarray(dirs, dtype=float)
        dirs = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        cfd = np.asarray(cfd, dtype=float)
        sur = t.evaluate(dirs, float(mach))
        base = base_table.evaluate(dirs, float(mach)) if base_table is not None else None
        fit = fit_correction(dirs, cfd, sur, base, symmetry_planes=planes, **fit_options)
        layer_sur = t.coefficients[im].reshape(-1, 6)
        layer_base = base_table.coefficients[im].reshape(-1, 6) if base_table is not None else None
        layer = fit.predict(grid_d, layer_sur, layer_base)
        code = np.zeros(layer.shape[0], dtype=int)
        md, _, (mc,) = mirror_data(dirs, cfd, planes=planes)
        cosang = grid_d @ md.T  # (nodes, images)
        hit = cosang.max(axis=1) >= cos_tol
        layer[hit] = mc[cosang[hit].argmax(axis=1)]
        code[hit] = 1
        coefs[im] = layer.reshape(coefs.shape[1:])
        prov[im] = code.reshape(prov.shape[1:])
        report[repr(float(mach))] = fit.summary()
    out = CoefficientTable(
        mach=t.mach, alpha_deg=t.alpha_deg, beta_deg=t.beta_deg, coefficients=coefs,
        reference_area_m2=t.reference_area_m2, reference_length_m=t.reference_length_m,
        moment_center_m=t.moment_center_m, method=f"{t.method}+cfd",
        parameters={**t.parameters, "correction": report}, fragment=t.fragment,
        flags={**t.flags, "provenance": prov.tolist(),
               "provenance_codes": {str(k): v for k, v in PROVENANCE_CODES.items()}},
        damping=t.damping)
    return out
