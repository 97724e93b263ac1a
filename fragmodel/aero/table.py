"""Aerodynamic coefficient table over the whole sphere of flow directions (and Mach).

Coefficients follow eq. 3.2-3.4 of the report with the square on U restored:
``C_F = F / (0.5 rho U^2 A_r)`` and ``C_M = M_C / (0.5 rho U^2 A_r L_r)``, body axes, moments
about the moment centre (the centre of mass). Column order everywhere: ``[Cx, Cy, Cz, Cl, Cm, Cn]``.

Files
-----
``save(path)`` / ``CoefficientTable.load(path)``: a ``.npz`` archive of the arrays plus one JSON
document (``metadata``) that names every array, its unit and the conventions, so the file can be
read without this package. ``to_npz_bytes()`` / ``from_npz_bytes(b)`` do the same in memory (the
catalogue stores tables as blobs). ``to_csv`` / ``from_csv``: see :mod:`fragmodel.aero.csvio`.
"""

from __future__ import annotations

import io
import json
import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from fragmodel.aero.interp import interp_many
from fragmodel.frames import flight_direction

__all__ = ["CoefficientTable", "COEFFICIENT_NAMES", "direction_grid", "MachClampWarning",
           "FILE_FORMAT", "FILE_FORMAT_VERSION", "MIN_STEP_DEG"]

#: Finest grid spacing accepted (degrees): 1440 x 721 = 1.04 million directions per Mach value
#: (50 MB of coefficients, 200 MB with damping derivatives), 400 times the report's 11.25-degree
#: grid. A finer step would only exhaust memory (0.01 degrees needs 5 GB per coefficient array).
MIN_STEP_DEG = 0.25

FILE_FORMAT = "fragmodel.aero.CoefficientTable"
FILE_FORMAT_VERSION = 1
_CONVENTIONS = (
    "Body axes: the fragment mesh's own axes translated to the moment centre (centre of mass). "
    "Flight direction in body axes d = (cos a cos b, sin b, sin a cos b), a = alpha (angle of attack), "
    "b = beta (Euler sideslip), eq. 3.1 of SAND report; the free stream flows along -d. "
    "Coefficients C_F = F / (0.5 rho U^2 A_r), C_M = M / (0.5 rho U^2 A_r L_r) in body axes, moments "
    "about moment_center_m (eq. 3.2 with the square on U). coefficients[m, i, j, :] = "
    "[Cx, Cy, Cz, Cl, Cm, Cn] at mach[m], alpha_deg[i], beta_deg[j]. damping[m, i, j, c, k] = "
    "d coefficient c / d(omega_k L_r / U), omega = (p, q, r) body rates."
)

COEFFICIENT_NAMES = ("Cx", "Cy", "Cz", "Cl", "Cm", "Cn")


def _json_default(o):
    """numpy scalars and arrays in parameters/fragment/flags become plain JSON."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON-serialisable")


class MachClampWarning(UserWarning):
    """A query asked for a Mach number outside the table; the end value was used."""


def direction_grid(step_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The regular whole-sphere grid for a spacing in degrees.

    Returns
    -------
    alpha_deg : (360/step,) float, -180 <= alpha < 180
    beta_deg : (180/step + 1,) float, -90 <= beta <= 90 (both poles included)

    Raises
    ------
    ValueError if 360/step and 90/step are not whole numbers, or the step is finer than
    :data:`MIN_STEP_DEG`.
    """
    step = float(step_deg)
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"step_deg must be a positive number, got {step_deg!r}")
    if step < MIN_STEP_DEG - 1e-12:
        raise ValueError(f"step_deg={step_deg} is finer than the finest supported grid spacing "
                         f"{MIN_STEP_DEG} deg ({360 / step:.3g} x {180 / step + 1:.3g} directions)")
    na, nb2 = 360.0 / step, 90.0 / step
    if abs(na - round(na)) > 1e-9 or abs(nb2 - round(nb2)) > 1e-9:
        raise ValueError(f"step_deg={step_deg} must divide 90 degrees into a whole number of steps")
    na, nb = int(round(na)), 2 * int(round(nb2)) + 1
    return -180.0 + step * np.arange(na), -90.0 + step * np.arange(nb)


@dataclass
class CoefficientTable:
    """Six aerodynamic coefficients on a regular (Mach, alpha, beta_E) grid.

    Attributes
    ----------
    mach : (nm,) float, strictly increasing
    alpha_deg : (na,) float, regular, -180 <= alpha < 180, covering the full circle
    beta_deg : (nb,) float, regular, from -90 to 90 inclusive
    coefficients : (nm, na, nb, 6) float, ``[Cx, Cy, Cz, Cl, Cm, Cn]`` in body axes
    reference_area_m2 : float, A_r
    reference_length_m : float, L_r
    moment_center_m : (3,) float, the point moments are taken about, in the mesh's axes
        (the centre of mass)
    method : str, e.g. "newtonian", "import"
    parameters : dict, the method's parameters (JSON-serialisable)
    fragment : dict, what the table belongs to (name, mesh hash, ...; JSON-serialisable)
    flags : dict, e.g. ``{"subsonic_extrapolated_mach": [...]}`` (JSON-serialisable);
        ``pole_rows_averaged_max_spread`` records the largest difference between the values given
        along a pole row (one flow direction) before they were averaged to one value
    damping : (nm, na, nb, 6, 3) float or None
        Optional rate derivatives: d(coefficient)/d(omega_b * L_r / U), per body rate p, q, r.
    """

    mach: np.ndarray
    alpha_deg: np.ndarray
    beta_deg: np.ndarray
    coefficients: np.ndarray
    reference_area_m2: float
    reference_length_m: float
    moment_center_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    method: str = "unknown"
    parameters: dict = field(default_factory=dict)
    fragment: dict = field(default_factory=dict)
    flags: dict = field(default_factory=dict)
    damping: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.mach = np.atleast_1d(np.asarray(self.mach, dtype=float))
        self.alpha_deg = np.asarray(self.alpha_deg, dtype=float)
        self.beta_deg = np.asarray(self.beta_deg, dtype=float)
        self.coefficients = np.array(self.coefficients, dtype=float, order="C", copy=True)
        self.moment_center_m = np.asarray(self.moment_center_m, dtype=float).reshape(3)
        self.reference_area_m2 = float(self.reference_area_m2)
        self.reference_length_m = float(self.reference_length_m)
        nm, na, nb = self.mach.size, self.alpha_deg.size, self.beta_deg.size
        if self.coefficients.shape != (nm, na, nb, 6):
            raise ValueError(f"coefficients must have shape (n_mach, n_alpha, n_beta, 6) = "
                             f"({nm}, {na}, {nb}, 6), got {self.coefficients.shape}")
        if nm > 1 and np.any(np.diff(self.mach) <= 0):
            raise ValueError("mach values must be strictly increasing")
        if not np.all(np.isfinite(self.mach)) or np.any(self.mach <= 0):
            raise ValueError("mach values must be finite and positive")
        if na < 4 or nb < 3:
            raise ValueError("the direction grid needs at least 4 alpha and 3 beta values")
        da = 360.0 / na
        if not np.allclose(self.alpha_deg, -180.0 + da * np.arange(na), atol=1e-6):
            raise ValueError("alpha_deg must be the regular grid -180, -180+d, ..., 180-d")
        db = 180.0 / (nb - 1)
        if not np.allclose(self.beta_deg, -90.0 + db * np.arange(nb), atol=1e-6):
            raise ValueError("beta_deg must be the regular grid -90, -90+d, ..., 90")
        if not np.all(np.isfinite(self.coefficients)):
            raise ValueError("coefficients must be finite")
        if not (self.reference_area_m2 > 0 and self.reference_length_m > 0):
            raise ValueError("reference_area_m2 and reference_length_m must be positive")
        if self.damping is not None:
            self.damping = np.array(self.damping, dtype=float, order="C", copy=True)
            if self.damping.shape != (nm, na, nb, 6, 3):
                raise ValueError(f"damping must have shape ({nm}, {na}, {nb}, 6, 3), "
                                 f"got {self.damping.shape}")
        # A pole is one flow direction whatever alpha says: make its row single-valued. Data
        # from elsewhere (a CSV of another solver's runs at each alpha) may disagree there; the
        # largest disagreement is recorded in flags so that it is not averaged away unseen.
        spread = 0.0
        for arr in (self.coefficients,) + ((self.damping,) if self.damping is not None else ()):
            for j in (0, nb - 1):
                row = arr[:, :, j]
                if np.any(row != row[:, :1]):  # leave an already single-valued row bit-exact
                    spread = max(spread, float(np.max(row.max(axis=1) - row.min(axis=1))))
                    arr[:, :, j] = row.mean(axis=1, keepdims=True)
        if spread > 0.0:
            self.flags = {**self.flags, "pole_rows_averaged_max_spread": spread}

    # ------------------------------------------------------------------ grid helpers
    @property
    def step_alpha_rad(self) -> float:
        return 2.0 * np.pi / self.alpha_deg.size

    @property
    def step_beta_rad(self) -> float:
        return np.pi / (self.beta_deg.size - 1)

    def directions(self) -> np.ndarray:
        """Body-axis flight directions of the grid nodes, shape (na, nb, 3)."""
        a, b = np.meshgrid(np.deg2rad(self.alpha_deg), np.deg2rad(self.beta_deg), indexing="ij")
        return flight_direction(a, b)

    def kernel_arrays(self) -> tuple:
        """Plain arrays and floats for :func:`fragmodel.aero.interp.interp_coefficients`.

        Returns ``(coef, mach_grid, alpha0, dalpha, beta0, dbeta)``; ``coef`` has 6 columns, or
        24 when damping is present (6 coefficients then 6x3 rate derivatives, row-major).
        """
        coef = self.coefficients
        if self.damping is not None:
            nm, na, nb = coef.shape[:3]
            coef = np.concatenate([coef, self.damping.reshape(nm, na, nb, 18)], axis=-1)
        return (np.ascontiguousarray(coef), np.ascontiguousarray(self.mach),
                float(np.deg2rad(self.alpha_deg[0])), self.step_alpha_rad,
                float(np.deg2rad(self.beta_deg[0])), self.step_beta_rad)

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, directions, mach=None) -> np.ndarray:
        """Interpolated coefficients at body-axis flight directions.

        Parameters
        ----------
        directions : (3,) or (n, 3) float, flight direction in body axes (any length > 0)
        mach : float or (n,) float; default the first Mach of the table. Values outside the
            table are clamped and a :class:`MachClampWarning` is issued.

        Returns
        -------
        (6,) or (n, 6) float
        """
        d = np.asarray(directions, dtype=float)
        single = d.ndim == 1
        d = np.atleast_2d(d)
        if d.shape[1] != 3:
            raise ValueError(f"directions must have shape (n, 3), got {d.shape}")
        if not np.all(np.isfinite(d)) or np.any(np.linalg.norm(d, axis=1) == 0):
            raise ValueError("directions must be finite and non-zero")
        m = np.broadcast_to(np.asarray(self.mach[0] if mach is None else mach, dtype=float),
                            (d.shape[0],)).copy()
        coef, mg, a0, da, b0, db = self.kernel_arrays()
        out = np.empty((d.shape[0], coef.shape[-1]))
        nclamped = interp_many(coef, mg, a0, da, b0, db, np.ascontiguousarray(d), m, out)
        if nclamped:
            warnings.warn(f"{nclamped} queries outside the table's Mach range "
                          f"[{self.mach[0]}, {self.mach[-1]}] were clamped", MachClampWarning,
                          stacklevel=2)
        out = out[:, :6]
        return out[0] if single else out

    # ------------------------------------------------------------------ derived quantities
    def drag_coefficient(self, directions, mach=None) -> np.ndarray:
        """Drag coefficient ``C_D = -C_F . d_hat`` (positive for drag) on A_r; (n,) or float."""
        d = np.asarray(directions, dtype=float)
        c = self.evaluate(d, mach)
        u = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return -np.sum(c[..., :3] * u, axis=-1)

    def summary(self, mach_index: int = 0) -> dict:
        """JSON-ready summary: reference quantities, Mach list, mean/min/max drag and orientations."""
        from fragmodel.aero.derived import drag_extrema, mean_drag

        lo, hi = drag_extrema(self, mach_index)
        return {
            "reference_area_m2": self.reference_area_m2,
            "reference_length_m": self.reference_length_m,
            "moment_center_m": self.moment_center_m.tolist(),
            "mach": self.mach.tolist(),
            "summary_mach": float(self.mach[mach_index]),
            "method": self.method,
            "step_alpha_deg": 360.0 / self.alpha_deg.size,
            "step_beta_deg": 180.0 / (self.beta_deg.size - 1),
            "mean_cd": mean_drag(self, mach_index),
            "min_cd": lo[0],
            "min_cd_direction_deg": [lo[1], lo[2]],
            "max_cd": hi[0],
            "max_cd_direction_deg": [hi[1], hi[2]],
            "has_damping": self.damping is not None,
            "flags": self.flags,
            "fragment": self.fragment,
        }

    # ------------------------------------------------------------------ persistence
    def _metadata(self) -> dict:
        return {
            "format": FILE_FORMAT,
            "format_version": FILE_FORMAT_VERSION,
            "arrays": {
                "mach": {"shape": ["n_mach"], "unit": "1"},
                "alpha_deg": {"shape": ["n_alpha"], "unit": "deg"},
                "beta_deg": {"shape": ["n_beta"], "unit": "deg"},
                "coefficients": {"shape": ["n_mach", "n_alpha", "n_beta", 6], "unit": "1",
                                 "columns": list(COEFFICIENT_NAMES)},
                "moment_center_m": {"shape": [3], "unit": "m"},
                **({"damping": {"shape": ["n_mach", "n_alpha", "n_beta", 6, 3], "unit": "1",
                                "rates": ["p_hat", "q_hat", "r_hat"]}} if self.damping is not None else {}),
            },
            "conventions": _CONVENTIONS,
            "reference_area_m2": self.reference_area_m2,
            "reference_length_m": self.reference_length_m,
            "method": self.method,
            "parameters": self.parameters,
            "fragment": self.fragment,
            "flags": self.flags,
        }

    def _write_npz(self, fh) -> None:
        arrays = {
            "mach": self.mach, "alpha_deg": self.alpha_deg, "beta_deg": self.beta_deg,
            "coefficients": self.coefficients, "moment_center_m": self.moment_center_m,
            "metadata": np.array(json.dumps(self._metadata(), sort_keys=True, default=_json_default)),
        }
        if self.damping is not None:
            arrays["damping"] = self.damping
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]  # numpy's stub reads **kwds as allow_pickle

    def save(self, path) -> None:
        """Write the table to ``path`` (``.npz`` with embedded JSON metadata)."""
        path = os.fspath(path)
        with open(path, "wb") as fh:
            self._write_npz(fh)

    def to_npz_bytes(self) -> bytes:
        """The ``.npz`` file content as bytes (same format as :meth:`save`)."""
        buf = io.BytesIO()
        self._write_npz(buf)
        return buf.getvalue()

    @classmethod
    def _from_npz(cls, fh, source: str) -> CoefficientTable:
        not_table = f"{source}: not a coefficient table file (expected the .npz archive written by " \
                    "'fragmodel aero build' or CoefficientTable.save)"
        try:
            z = np.load(fh, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            # numpy's own text suggests allow_pickle=True for object arrays: never do that here
            reason = "it is not an .npz archive" if "pickle" in str(exc) else str(exc)
            raise ValueError(f"{not_table}: {reason}") from None
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError(f"{not_table}: it is a single .npy array")
        with z:
            missing = [k for k in ("mach", "alpha_deg", "beta_deg", "coefficients", "metadata")
                       if k not in z.files]
            if missing:
                raise ValueError(f"{not_table}: missing arrays {missing}")
            try:
                meta = json.loads(str(z["metadata"][()]))
            except (json.JSONDecodeError, ValueError) as exc:
                raise ValueError(f"{source}: metadata is not valid JSON: {exc}") from None
            if not isinstance(meta, dict):
                raise ValueError(f"{source}: metadata must be a JSON object, got {type(meta).__name__}")
            if meta.get("format") != FILE_FORMAT:
                raise ValueError(f"{source}: format {meta.get('format')!r} is not {FILE_FORMAT!r}")
            version = meta.get("format_version", 0)
            if not isinstance(version, int) or isinstance(version, bool):
                raise ValueError(f"{source}: format_version must be an integer, got {version!r}")
            if version > FILE_FORMAT_VERSION:
                raise ValueError(f"{source}: format version {version} is newer than this software reads "
                                 f"({FILE_FORMAT_VERSION})")
            for key in ("reference_area_m2", "reference_length_m"):
                v = meta.get(key)
                if isinstance(v, bool) or not isinstance(v, int | float):
                    raise ValueError(f"{source}: metadata {key} must be a number, got {v!r}")
            for key in ("parameters", "fragment", "flags"):
                if not isinstance(meta.get(key, {}), dict):
                    raise ValueError(f"{source}: metadata {key} must be a JSON object")
            if not isinstance(meta.get("method", "unknown"), str):
                raise ValueError(f"{source}: metadata method must be a string")
            try:
                return cls(
                    mach=z["mach"], alpha_deg=z["alpha_deg"], beta_deg=z["beta_deg"],
                    coefficients=z["coefficients"],
                    reference_area_m2=meta["reference_area_m2"],
                    reference_length_m=meta["reference_length_m"],
                    moment_center_m=z["moment_center_m"] if "moment_center_m" in z.files else np.zeros(3),
                    method=meta.get("method", "unknown"), parameters=meta.get("parameters", {}),
                    fragment=meta.get("fragment", {}), flags=meta.get("flags", {}),
                    damping=z["damping"] if "damping" in z.files else None,
                )
            except (KeyError, ValueError, TypeError) as exc:
                raise ValueError(f"{source}: invalid coefficient table: {exc}") from None

    @classmethod
    def load(cls, path) -> CoefficientTable:
        """Read a table written by :meth:`save`; a bad file raises ValueError naming it."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(f"{path}: no such coefficient table file")
        if os.path.isdir(path):
            raise ValueError(f"{path}: is a directory, not a coefficient table file")
        with open(path, "rb") as fh:
            return cls._from_npz(fh, path)

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> CoefficientTable:
        """Inverse of :meth:`to_npz_bytes`."""
        return cls._from_npz(io.BytesIO(data), "<bytes>")

    def to_csv(self, path) -> None:
        """Write one row per (mach, alpha, beta); see :func:`fragmodel.aero.csvio.write_csv`."""
        from fragmodel.aero.csvio import write_csv

        write_csv(self, path)

    @classmethod
    def from_csv(cls, path, **kwargs) -> CoefficientTable:
        """Read and validate a CSV table; see :func:`fragmodel.aero.csvio.read_csv`."""
        from fragmodel.aero.csvio import read_csv

        return read_csv(path, **kwargs)
