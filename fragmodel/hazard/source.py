"""Fragment sources: the explosives table, Gurney speeds, Mott mass distributions, launch zones.

A source says how many real fragments an item throws (``n_fragments``, Mott's ``N0``), how
heavy, how fast and where: a list of polar emission zones about the item's axis, each with a
count of real fragments, a launch speed and a mass distribution. :meth:`Source.sample` draws
simulated members from it (zone, mass, direction) with one random stream per member and gives
each the weight it stands for.

Formulas
--------
* Gurney (as in Cooper 1996, as quoted): ``V = sqrt(2E) (M/C + n/(n+2))^(-1/2)`` with ``M``
  the casing (metal) mass, ``C`` the charge mass, ``n = 1`` plate, ``2`` cylinder, ``3``
  sphere. More metal per unit of charge is slower: swapping ``M`` and ``C`` (pitfall 6 of the
  notes) is caught by the tests.
* Mott (Proc. R. Soc. A 189, 1947): ``N(>m) = N0 exp(-(m/mu)^beta)`` with ``beta = 1/2``
  for ductile steel. The mean mass is ``mu Gamma(1 + 1/beta)`` (``2 mu`` for ``beta = 1/2``,
  not ``mu``: pitfall 2), so ``N0 = M / mean mass`` for a casing of mass ``M``. Scale (Cooper
  1996 and IATG 01.80, as quoted): ``sqrt(mu) = B t^(5/6) d^(1/3) (1 + t/d)`` with ``mu`` in
  lb, wall ``t`` and inner diameter ``d`` in inches, ``B`` in lb^(1/2) in^(-7/6). Cooper prints
  ``t^(5/16)``, a misprint (pitfall 1). Masses are sampled by inversion:
  ``m = mu (-ln u)^(1/beta)``, ``u`` uniform in (0, 1].
* Taylor deflection of the launch direction from the casing normal, towards the direction
  the detonation runs: ``sin(delta) = V0 / (2 D)`` with ``D`` the detonation speed.
* Solid angle of the polar zone ``theta1 <= theta <= theta2`` about the axis:
  ``2 pi (cos theta1 - cos theta2)``; a belt of half-width ``w`` about the normal: ``4 pi sin w``.

Random streams
--------------
Member ``i`` draws four uniforms, in this order, from
``np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,)))``: zone, mass, polar
angle (uniform in ``cos theta`` within the zone: pitfall 7), azimuth about the axis (uniform).
A member's draws therefore do not depend on which other members are sampled, or in which
batch. Code drawing other quantities for member ``i`` (shape, attitude, spin) should use a
different spawn key (e.g. ``(i, 1)``) so its numbers are not these.

Weights
-------
A member of zone ``z`` stands for ``count_z / n_z`` real fragments, ``n_z`` the number of
members of that zone in the sample, so the weights of each zone add up to its count and those
of the sample to ``N0``. A zone with a positive count that draws no member is missing from the
sum: :attr:`FragmentField.warnings` says so.

All lengths m, masses kg, speeds m/s, densities kg/m^3, angles in the ``_deg`` / ``_rad`` the
name says.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol, cast, runtime_checkable

import numpy as np

from fragmodel.schema.errors import did_you_mean

__all__ = [
    "INCH_M",
    "POUND_KG",
    "MOTT_B_SOURCE",
    "Explosive",
    "EXPLOSIVES",
    "explosive",
    "gurney_cylinder_speed_m_s",
    "gurney_speed_m_s",
    "mott_mu_kg",
    "mott_mean_mass_kg",
    "mott_count",
    "mott_masses_kg",
    "taylor_angle_rad",
    "zone_solid_angle_sr",
    "Zone",
    "FragmentField",
    "Source",
    "CylinderSource",
    "ZoneSource",
    "IsotropicSource",
    "read_zones_csv",
]

#: 1 inch in m, exact.
INCH_M = 0.0254
#: 1 lb (avoirdupois) in kg, exact.
POUND_KG = 0.45359237

#: Where the Mott constants B of the table come from.
MOTT_B_SOURCE = ("Cooper 1996 Table 27.2 (mild-steel cylinders), as digitised by an open tool "
                 "(second-hand, as quoted)")
_NO_VALUE = "no value in the notes"
_TNT_EQ_ASSUMED = ("assumed 1.0: no value in the notes (net explosive weight = charge mass); "
                   "give source.tnt_equivalence")


@dataclass(frozen=True)
class Explosive:
    """One row of the explosives table, each number with its source.

    Attributes
    ----------
    name : str
    gurney_m_s : float or None, m/s, the Gurney speed sqrt(2E) (None: give it in the config)
    gurney_source : str
    mott_b : float or None, lb^(1/2) in^(-7/6), Mott's B for mild-steel cylinders
    mott_source : str
    detonation_speed_m_s : float or None, m/s
    detonation_source : str
    tnt_equivalence : float, mass of TNT per mass of this explosive
    tnt_source : str
    """

    name: str
    gurney_m_s: float | None
    gurney_source: str
    mott_b: float | None
    mott_source: str
    detonation_speed_m_s: float | None
    detonation_source: str
    tnt_equivalence: float
    tnt_source: str


def _row(name, mott_b, gurney=None, gurney_source=_NO_VALUE, det=None, det_source=_NO_VALUE,
         tnt=1.0, tnt_source=_TNT_EQ_ASSUMED) -> Explosive:
    return Explosive(name, gurney, gurney_source, mott_b, MOTT_B_SOURCE, det, det_source, tnt, tnt_source)


#: The explosives table (keys are display names; look rows up with :func:`explosive`, which
#: ignores case, spaces and punctuation). Second-hand values are labelled "as quoted"; values
#: not taken from the notes are labelled "assumed".
EXPLOSIVES: dict[str, Explosive] = {
    e.name: e
    for e in (
        _row("TNT", 0.0779,
             gurney=2440.0, gurney_source="Cooper 1996, as quoted (IATG 01.80 as quoted: 2438 m/s)",
             det=6900.0, det_source="assumed: typical handbook value for cast TNT (about 6.9 km/s), "
                                    "not from a source read",
             tnt=1.0, tnt_source="1 by definition"),
        _row("Comp B", 0.0554,
             gurney=2774.0, gurney_source="IATG 01.80, as quoted (about 2700 m/s elsewhere)",
             det=7900.0, det_source="assumed: typical handbook value for Comp B (about 7.9 km/s), "
                                    "not from a source read",
             tnt=1.33, tnt_source="assumed: a commonly quoted air-blast equivalence, not from a source read"),
        _row("Cyclotol 75/25", 0.0493),
        _row("H-6", 0.069),
        _row("HBX-1", 0.0639),
        _row("Pentolite 50/50", 0.062),
        _row("Tetryl", 0.0681),
        _row("Baratol", 0.128),
    )
}


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", str(name).lower())


_ALIASES = {_norm(k): k for k in EXPLOSIVES}
_ALIASES.update({"compositionb": "Comp B", "cyclotol": "Cyclotol 75/25", "pentolite": "Pentolite 50/50",
                 "trinitrotoluene": "TNT"})


def explosive(name: str, key: str = "source.explosive") -> Explosive:
    """The row of :data:`EXPLOSIVES` for ``name`` (case, spaces and punctuation ignored:
    ``"comp_b"``, ``"Composition B"`` and ``"COMP B"`` are Comp B).

    Raises
    ------
    ValueError naming ``key`` with a did-you-mean for an unknown name.
    """
    hit = _ALIASES.get(_norm(name))
    if hit is None:
        raise ValueError(f"{key}: unknown explosive {name!r}{did_you_mean(name, EXPLOSIVES)}")
    return EXPLOSIVES[hit]


_explosive_row = explosive  # CylinderSource's parameter `explosive` shadows the function


def _num(value, key: str, unit: str, *, positive: bool = True, allow_zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{key}: must be a number ({unit}), got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{key}: must be finite ({unit}), got {value!r}")
    if positive and (x < 0.0 or (x == 0.0 and not allow_zero)):
        what = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{key}: must be {what} ({unit}), got {value!r}")
    return x


# --------------------------------------------------------------------------------------------
# Gurney, Mott, Taylor, solid angles
# --------------------------------------------------------------------------------------------


def gurney_speed_m_s(gurney_m_s: float, casing_mass_kg: float, charge_mass_kg: float, n: int) -> float:
    """Gurney launch speed ``V = sqrt(2E) (M/C + n/(n+2))^(-1/2)``.

    Parameters
    ----------
    gurney_m_s : float, m/s, the Gurney speed sqrt(2E) of the explosive
    casing_mass_kg : float, kg, ``M`` (the metal driven)
    charge_mass_kg : float, kg, ``C`` (the explosive)
    n : 1 (plate), 2 (cylinder) or 3 (sphere)

    Returns
    -------
    float, m/s
    """
    if n not in (1, 2, 3):
        raise ValueError(f"n: must be 1 (plate), 2 (cylinder) or 3 (sphere), got {n!r}")
    g = _num(gurney_m_s, "gurney_m_s", "m/s")
    m = _num(casing_mass_kg, "casing_mass_kg", "kg")
    c = _num(charge_mass_kg, "charge_mass_kg", "kg")
    return g / math.sqrt(m / c + n / (n + 2.0))


def gurney_cylinder_speed_m_s(gurney_m_s: float, casing_mass_kg: float, charge_mass_kg: float) -> float:
    """Gurney speed of a cylinder, ``sqrt(2E) (M/C + 1/2)^(-1/2)`` (``n = 2``), m/s.

    ``M`` casing mass (kg), ``C`` charge mass (kg); Cooper's example ``M/C = 1`` with TNT's
    2440 m/s gives 2440 / sqrt(1.5) = 1992 m/s.
    """
    return gurney_speed_m_s(gurney_m_s, casing_mass_kg, charge_mass_kg, 2)


def mott_mu_kg(mott_b: float, wall_thickness_m: float, inner_diameter_m: float) -> float:
    """Mott's mass scale ``mu`` of a cased cylinder.

    ``sqrt(mu) = B t^(5/6) d^(1/3) (1 + t/d)`` in Mott's units (``mu`` lb, ``t``, ``d`` in),
    as in Cooper 1996 and IATG 01.80 (as quoted); the exponent of ``t`` is 5/6 (Cooper's
    printed 5/16 is a misprint).

    Parameters
    ----------
    mott_b : float, lb^(1/2) in^(-7/6)
    wall_thickness_m : float, m
    inner_diameter_m : float, m

    Returns
    -------
    float, kg (the mean fragment mass is ``2 mu`` for ``beta = 1/2``)
    """
    b = _num(mott_b, "mott_b", "lb^(1/2) in^(-7/6)")
    t_in = _num(wall_thickness_m, "wall_thickness_m", "m") / INCH_M
    d_in = _num(inner_diameter_m, "inner_diameter_m", "m") / INCH_M
    sqrt_mu_lb = b * t_in ** (5.0 / 6.0) * d_in ** (1.0 / 3.0) * (1.0 + t_in / d_in)
    return sqrt_mu_lb ** 2 * POUND_KG


def mott_mean_mass_kg(mu_kg: float, beta: float = 0.5) -> float:
    """Mean fragment mass of ``N(>m) = N0 exp(-(m/mu)^beta)``: ``mu Gamma(1 + 1/beta)``, kg
    (``2 mu`` for ``beta = 1/2``; ``mu`` for ``beta = 1``)."""
    mu = _num(mu_kg, "mu_kg", "kg")
    b = _num(beta, "beta", "1")
    return mu * math.gamma(1.0 + 1.0 / b)


def mott_count(casing_mass_kg: float, mu_kg: float, beta: float = 0.5) -> float:
    """Number of fragments ``N0 = M / mean mass`` of a casing of mass ``M`` (kg).

    A count of fragments (a real number: the expected count), not a percentage (pitfall 9).
    """
    return _num(casing_mass_kg, "casing_mass_kg", "kg") / mott_mean_mass_kg(mu_kg, beta)


def mott_masses_kg(mu_kg: float, u, beta: float = 0.5) -> np.ndarray:
    """Masses by inversion of the Mott distribution: ``m = mu (-ln u)^(1/beta)``.

    Parameters
    ----------
    mu_kg : float, kg
    u : (n,) float, uniform in (0, 1] (``u`` is the fraction ``N(>m) / N0``)
    beta : float

    Returns
    -------
    (n,) float, kg
    """
    mu = _num(mu_kg, "mu_kg", "kg")
    b = _num(beta, "beta", "1")
    uu = np.asarray(u, dtype=float)
    if np.any(~(uu > 0.0) | (uu > 1.0)):
        raise ValueError("u: must lie in (0, 1]")
    return mu * (-np.log(uu)) ** (1.0 / b)


def taylor_angle_rad(initial_speed_m_s: float, detonation_speed_m_s: float) -> float:
    """Taylor deflection of the launch direction from the casing normal, ``asin(V0 / (2 D))``, rad."""
    v = _num(initial_speed_m_s, "initial_speed_m_s", "m/s")
    d = _num(detonation_speed_m_s, "detonation_speed_m_s", "m/s")
    if v >= 2.0 * d:
        raise ValueError(f"detonation_speed_m_s: the Taylor angle needs V0 < 2 D, got V0 = {v:g} m/s, "
                         f"D = {d:g} m/s")
    return math.asin(v / (2.0 * d))


def zone_solid_angle_sr(theta1_rad: float, theta2_rad: float) -> float:
    """Solid angle of the polar zone ``theta1 <= theta <= theta2`` (rad, from the axis):
    ``2 pi (cos theta1 - cos theta2)``, sr. A belt of half-width ``w`` about the normal
    (``pi/2 - w`` to ``pi/2 + w``) is ``4 pi sin w``; the whole sphere ``4 pi``."""
    return 2.0 * math.pi * (math.cos(theta1_rad) - math.cos(theta2_rad))


# --------------------------------------------------------------------------------------------
# Zones and the fragment field
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Zone:
    """One polar emission zone about the item's axis.

    Attributes
    ----------
    theta1_deg, theta2_deg : float, deg, polar angles from the axis, ``0 <= theta1 < theta2 <= 180``
    count : float, real fragments thrown into the zone (>= 0)
    speed_m_s : float, m/s, launch speed
    mu_kg : float or None, kg, Mott scale (with ``beta``); None when ``masses_kg`` is given
    beta : float, Mott exponent (1/2 ductile steel)
    masses_kg : tuple of float or None, kg; members draw one of these uniformly
    """

    theta1_deg: float
    theta2_deg: float
    count: float
    speed_m_s: float
    mu_kg: float | None = None
    beta: float = 0.5
    masses_kg: tuple[float, ...] | None = None

    @property
    def solid_angle_sr(self) -> float:
        """sr."""
        return zone_solid_angle_sr(math.radians(self.theta1_deg), math.radians(self.theta2_deg))

    @property
    def mean_mass_kg(self) -> float:
        """kg: ``mu Gamma(1 + 1/beta)`` or the mean of ``masses_kg``."""
        if self.masses_kg is not None:
            return float(np.mean(self.masses_kg))
        return mott_mean_mass_kg(cast(float, self.mu_kg), self.beta)

    def to_dict(self) -> dict:
        return {
            "theta1_deg": self.theta1_deg, "theta2_deg": self.theta2_deg, "count": self.count,
            "speed_m_s": self.speed_m_s, "mu_kg": self.mu_kg,
            "beta": self.beta if self.mu_kg is not None else None,
            "masses_kg": None if self.masses_kg is None else list(self.masses_kg),
            "solid_angle_sr": self.solid_angle_sr, "mean_mass_kg": self.mean_mass_kg,
        }


def _checked_zone(z, where: str) -> Zone:
    """A validated Zone from a Zone or a mapping of its fields; errors start with ``where``."""
    if isinstance(z, Zone):
        fields = {"theta1_deg": z.theta1_deg, "theta2_deg": z.theta2_deg, "count": z.count,
                  "speed_m_s": z.speed_m_s, "mu_kg": z.mu_kg, "beta": z.beta, "masses_kg": z.masses_kg}
    elif isinstance(z, dict):
        rename = {"mott_mu_kg": "mu_kg", "mott_beta": "beta"}  # the CSV's names are accepted too
        z = {rename.get(k, k): v for k, v in z.items()}
        allowed = ("theta1_deg", "theta2_deg", "count", "speed_m_s", "mu_kg", "beta", "masses_kg")
        for k in z:
            if k not in allowed:
                raise ValueError(f"{where}: unknown key {k!r}{did_you_mean(k, allowed)}")
        for k in ("theta1_deg", "theta2_deg", "count", "speed_m_s"):
            if k not in z:
                raise ValueError(f"{where}: missing {k}")
        fields = {"mu_kg": None, "beta": 0.5, "masses_kg": None, **z}
    else:
        raise ValueError(f"{where}: must be a Zone or a table of its fields, got {type(z).__name__}")
    t1 = _num(fields["theta1_deg"], f"{where}: theta1_deg", "deg", positive=False)
    t2 = _num(fields["theta2_deg"], f"{where}: theta2_deg", "deg", positive=False)
    for name, t in (("theta1_deg", t1), ("theta2_deg", t2)):
        if not 0.0 <= t <= 180.0:
            raise ValueError(f"{where}: {name} {t:g} must lie in [0, 180] deg")
    if t2 <= t1:
        raise ValueError(f"{where}: theta2_deg {t2:g} must be greater than theta1_deg {t1:g}")
    count = _num(fields["count"], f"{where}: count", "fragments", allow_zero=True)
    speed = _num(fields["speed_m_s"], f"{where}: speed_m_s", "m/s")
    mu, masses_in = fields["mu_kg"], fields["masses_kg"]
    masses: tuple[float, ...] | None = None
    if (mu is None) == (masses_in is None):
        raise ValueError(f"{where}: give either mott_mu_kg (with optional mott_beta) or masses_kg, not "
                         f"{'both' if mu is not None else 'neither'}")
    beta = _num(fields["beta"], f"{where}: mott_beta", "1")
    if mu is not None:
        mu = _num(mu, f"{where}: mott_mu_kg", "kg")
    else:
        try:
            masses = tuple(float(m) for m in np.atleast_1d(np.asarray(masses_in, dtype=float)))
        except (TypeError, ValueError):
            raise ValueError(f"{where}: masses_kg must be numbers (kg), "
                             f"got {fields['masses_kg']!r}") from None
        if not masses or not all(math.isfinite(m) and m > 0.0 for m in masses):
            raise ValueError(f"{where}: masses_kg must be a non-empty list of positive masses (kg)")
    return Zone(t1, t2, count, speed, mu, beta, masses)


def _check_zones(zones, label, short) -> list[Zone]:
    """Validate each zone and refuse overlaps; ``label(i)`` / ``short(i)`` name zone i."""
    out = [_checked_zone(z, label(i)) for i, z in enumerate(zones)]
    if not out:
        raise ValueError(f"{label(None)}: no zones")
    order = sorted(range(len(out)), key=lambda i: (out[i].theta1_deg, out[i].theta2_deg))
    for a, b in zip(order, order[1:], strict=False):
        za, zb = out[a], out[b]
        if zb.theta1_deg < za.theta2_deg:
            raise ValueError(f"{label(b)}: theta1_deg {zb.theta1_deg:g} overlaps {short(a)} "
                             f"({za.theta1_deg:g}-{za.theta2_deg:g} deg)")
    if sum(z.count for z in out) <= 0.0:
        raise ValueError(f"{label(None)}: the zones hold no fragments (all counts are 0)")
    return out


def read_zones_csv(path_or_file) -> list[Zone]:
    """Emission zones from a CSV table.

    Columns (header names; order free; cells stripped): ``theta1_deg``, ``theta2_deg`` (deg,
    polar angles from the item's axis), ``count`` (real fragments), ``speed_m_s`` (m/s), and
    per row either ``mott_mu_kg`` (kg, with optional ``mott_beta``, default 0.5) or
    ``masses_kg`` (space-separated masses, kg, drawn uniformly). A row leaves the other
    column(s) empty. Blank lines are skipped.

    Parameters
    ----------
    path_or_file : str or Path (a file name), bytes (the CSV text), or a file-like object
        opened in text or binary mode

    Returns
    -------
    list of Zone

    Raises
    ------
    ValueError with one line naming the file and the row (``zones.csv row 3: ...``; rows are
    the data rows counted from 1 after the header): missing or unknown columns, numbers that
    are not numbers, theta outside [0, 180], theta2 <= theta1, negative counts, overlapping
    zones, neither or both of mott_mu_kg and masses_kg.
    """
    if isinstance(path_or_file, str | Path):
        name = Path(path_or_file).name
        text = Path(path_or_file).read_text(encoding="utf-8-sig")
    elif isinstance(path_or_file, bytes | bytearray):
        name = "zones.csv"
        text = bytes(path_or_file).decode("utf-8-sig")
    else:
        name = Path(str(getattr(path_or_file, "name", "zones.csv"))).name or "zones.csv"
        raw = path_or_file.read()
        text = raw.decode("utf-8-sig") if isinstance(raw, bytes | bytearray) else str(raw)
    rows = [r for r in csv.reader(io.StringIO(text)) if any(c.strip() for c in r)]
    if not rows:
        raise ValueError(f"{name}: empty (no header)")
    header = [h.strip() for h in rows[0]]
    required = ("theta1_deg", "theta2_deg", "count", "speed_m_s")
    allowed = (*required, "mott_mu_kg", "mott_beta", "masses_kg")
    for h in header:
        if h not in allowed:
            raise ValueError(f"{name}: unknown column {h!r}{did_you_mean(h, allowed)}")
    missing = [c for c in required if c not in header]
    if not ("mott_mu_kg" in header or "masses_kg" in header):
        missing.append("mott_mu_kg or masses_kg")
    if missing:
        raise ValueError(f"{name}: missing column(s) {', '.join(missing)} (needs theta1_deg, theta2_deg, "
                         f"count, speed_m_s and mott_mu_kg or masses_kg)")
    zones: list[dict] = []
    for k, row in enumerate(rows[1:], start=1):
        where = f"{name} row {k}"
        if len(row) != len(header):
            raise ValueError(f"{where}: has {len(row)} cells, the header has {len(header)}")
        cells = {h: c.strip() for h, c in zip(header, row, strict=True)}
        z: dict = {}
        for col in required:
            try:
                z[col] = float(cells[col])
            except ValueError:
                raise ValueError(f"{where}: {col} {cells[col]!r} is not a number") from None
        mu_text, masses_text = cells.get("mott_mu_kg", ""), cells.get("masses_kg", "")
        if mu_text:
            try:
                z["mu_kg"] = float(mu_text)
            except ValueError:
                raise ValueError(f"{where}: mott_mu_kg {mu_text!r} is not a number") from None
        if masses_text:
            try:
                z["masses_kg"] = [float(m) for m in masses_text.split()]
            except ValueError:
                raise ValueError(f"{where}: masses_kg {masses_text!r} is not a space-separated list of "
                                 f"numbers") from None
        beta_text = cells.get("mott_beta", "")
        if beta_text:
            try:
                z["beta"] = float(beta_text)
            except ValueError:
                raise ValueError(f"{where}: mott_beta {beta_text!r} is not a number") from None
        zones.append(z)
    return _check_zones(zones, lambda i: name if i is None else f"{name} row {i + 1}",
                        lambda i: f"row {i + 1}")


@dataclass(frozen=True)
class FragmentField:
    """The simulated fragments of a sample, as the flights need them.

    Attributes
    ----------
    mass_kg : (n,) float, kg
    speed_m_s : (n,) float, m/s, launch speed
    direction : (n, 3) float, unit launch directions in the inertial frame (x east, y north, z up)
    zone : (n,) int64, index into the source's ``zones``
    weight : (n,) float, real fragments each member stands for; per zone they add up to the
        zone's count, over the sample to ``N0`` (less the counts of zones without members)
    warnings : tuple of str, e.g. zones with a positive count that drew no member
    """

    mass_kg: np.ndarray
    speed_m_s: np.ndarray
    direction: np.ndarray
    zone: np.ndarray
    weight: np.ndarray
    warnings: tuple[str, ...] = field(default=())

    def __len__(self) -> int:
        return int(self.mass_kg.shape[0])


@runtime_checkable
class Source(Protocol):
    """What a fragment source offers (CylinderSource, ZoneSource, IsotropicSource).

    Attributes
    ----------
    kind : str, "cylinder" | "zones" | "isotropic"
    n_fragments : float, ``N0``, real fragments
    initial_speed_m_s : float, m/s (the fastest zone's for zones)
    height_m : float, m, height of the item's centre above the ground
    axis : (3,) float, unit
    zones : list of Zone
    net_explosive_weight_kg : float or None, kg
    mean_mass_kg : float, kg, count-weighted mean fragment mass
    """

    kind: str
    n_fragments: float
    initial_speed_m_s: float
    height_m: float
    axis: np.ndarray
    zones: list[Zone]
    net_explosive_weight_kg: float | None

    @property
    def mean_mass_kg(self) -> float: ...

    def fragments_per_steradian(self) -> float: ...

    def sample(self, indices, seed: int) -> FragmentField: ...

    def weights(self, zone) -> np.ndarray: ...

    def describe(self) -> dict: ...


def _unit_axis(axis, key: str = "source.axis") -> np.ndarray:
    try:
        a = np.asarray(axis, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{key}: must be a 3-vector, got {axis!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{key}: must be a finite 3-vector, got {axis!r}")
    n = float(np.linalg.norm(a))
    if n == 0.0:
        raise ValueError(f"{key}: must not be the zero vector")
    return a / n


def _axis_basis(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit ``e1, e2`` with ``(e1, e2, a)`` right-handed; for ``a = z``: ``e1 = x``, ``e2 = y``,
    so the azimuth about a vertical axis is the inertial azimuth."""
    ref = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - ref.dot(a) * a
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def _uniforms_loop(indices: np.ndarray, seed: int, k: int) -> np.ndarray:
    """(n, k) uniforms in [0, 1), row j from member ``indices[j]``'s own stream (the reference)."""
    out = np.empty((indices.size, k))
    for j, i in enumerate(indices.tolist()):
        out[j] = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(i),))).random(k)
    return out


# The same numbers, vectorised over members: numpy's SeedSequence (hash mixing of the entropy
# words ``seed`` padded to the pool size of 4, then the spawn key), PCG64's seeding from
# ``generate_state(4, uint64)`` (state and increment, two steps) and its XSL-RR output, with
# 128-bit arithmetic on (hi, lo) uint64 pairs; ``Generator.random`` is ``(raw >> 11) 2^-53``.
# About 30x faster than constructing 100,000 Generators. :func:`_member_uniforms` checks it
# against the reference on the first and last member of every call and falls back to the loop
# if they ever differ (a future numpy changing its algorithms).
_M32 = 0xFFFFFFFF
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_PCG_MULT_HI, _PCG_MULT_LO = 2549297995355413924, 4865540595714422341
_U64 = np.uint64


def _words(n: int) -> list[int]:
    out = [n & _M32]
    n >>= 32
    while n:
        out.append(n & _M32)
        n >>= 32
    return out


def _hashmix(value, hc):
    value = value ^ np.uint32(hc[0])
    hc[0] = (hc[0] * _MULT_A) & _M32
    value = value * np.uint32(hc[0])
    return value ^ (value >> np.uint32(16))


def _mix(x, y):
    r = np.uint32(_MIX_L) * x - np.uint32(_MIX_R) * y
    return r ^ (r >> np.uint32(16))


def _mul64(a, b):
    m = _U64(_M32)
    s = _U64(32)
    a_lo, a_hi, b_lo, b_hi = a & m, a >> s, b & m, b >> s
    p0, p1, p2, p3 = a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi
    mid = (p0 >> s) + (p1 & m) + (p2 & m)
    lo = (p0 & m) | (mid << s)
    hi = p3 + (p1 >> s) + (p2 >> s) + (mid >> s)
    return hi, lo


def _step(sh, sl, ih, il):
    mh, ml = _U64(_PCG_MULT_HI), _U64(_PCG_MULT_LO)
    hi, lo = _mul64(sl, np.full_like(sl, ml))
    hi = hi + sl * mh + sh * ml
    lo2 = lo + il
    hi = hi + ih + (lo2 < lo).astype(np.uint64)
    return hi, lo2


def _uniforms_vectorised(indices: np.ndarray, seed: int, k: int) -> np.ndarray:
    idx = np.asarray(indices, dtype=np.uint64)
    n = idx.size
    out = np.empty((n, k))
    big = idx >= _U64(1 << 32)
    for sel in (~big, big):
        if not np.any(sel):
            continue
        ii = idx[sel]
        run = _words(int(seed))
        if len(run) < 4:
            run = run + [0] * (4 - len(run))
        m = ii.size
        cols = [np.full(m, w, dtype=np.uint32) for w in run]
        cols.append((ii & _U64(_M32)).astype(np.uint32))
        if sel is big:
            cols.append((ii >> _U64(32)).astype(np.uint32))
        hc = [_INIT_A]
        mixer = [_hashmix(cols[i] if i < len(cols) else np.zeros(m, np.uint32), hc) for i in range(4)]
        for i_src in range(4):
            for i_dst in range(4):
                if i_src != i_dst:
                    mixer[i_dst] = _mix(mixer[i_dst], _hashmix(mixer[i_src], hc))
        for i_src in range(4, len(cols)):
            for i_dst in range(4):
                mixer[i_dst] = _mix(mixer[i_dst], _hashmix(cols[i_src], hc))
        hb = _INIT_B
        st = []
        for j in range(8):
            v = mixer[j % 4] ^ np.uint32(hb)
            hb = (hb * _MULT_B) & _M32
            v = v * np.uint32(hb)
            st.append(v ^ (v >> np.uint32(16)))
        w64 = [st[2 * j].astype(np.uint64) | (st[2 * j + 1].astype(np.uint64) << _U64(32)) for j in range(4)]
        s_hi, s_lo, i_hi, i_lo = w64
        # inc = (initseq << 1) | 1
        inc_hi = (i_hi << _U64(1)) | (i_lo >> _U64(63))
        inc_lo = (i_lo << _U64(1)) | _U64(1)
        zh = np.zeros(m, np.uint64)
        h, lo = _step(zh, zh.copy(), inc_hi, inc_lo)
        lo2 = lo + s_lo
        h = h + s_hi + (lo2 < lo).astype(np.uint64)
        h, lo = _step(h, lo2, inc_hi, inc_lo)
        res = np.empty((m, k))
        for j in range(k):
            h, lo = _step(h, lo, inc_hi, inc_lo)
            x = h ^ lo
            rot = h >> _U64(58)
            r = (x >> rot) | (x << ((_U64(64) - rot) & _U64(63)))
            res[:, j] = (r >> _U64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)
        out[sel] = res
    return out


def _member_uniforms(indices: np.ndarray, seed: int, k: int) -> np.ndarray:
    """(n, k) uniforms in [0, 1): row j is ``default_rng(SeedSequence(seed, spawn_key=(i,))).random(k)``
    for ``i = indices[j]``."""
    if indices.size < 8:
        return _uniforms_loop(indices, seed, k)
    fast = _uniforms_vectorised(indices, seed, k)
    probe = np.array([0, indices.size - 1])
    if np.array_equal(fast[probe], _uniforms_loop(indices[probe], seed, k)):
        return fast
    return _uniforms_loop(indices, seed, k)  # pragma: no cover - numpy changed its generators


class _ZonedSource:
    """Common machinery: sampling, weights, Q0, mean mass, the describe() core."""

    kind = "zones"
    zones: list[Zone]
    axis: np.ndarray
    height_m: float
    net_explosive_weight_kg: float | None

    @property
    def n_fragments(self) -> float:
        """``N0``: real fragments (sum of the zones' counts)."""
        return float(sum(z.count for z in self.zones))

    @property
    def initial_speed_m_s(self) -> float:
        """m/s, the fastest zone's launch speed."""
        return float(max(z.speed_m_s for z in self.zones if z.count > 0))

    @property
    def mean_mass_kg(self) -> float:
        """kg, the count-weighted mean fragment mass over the zones."""
        total = self.n_fragments
        return float(sum(z.count * z.mean_mass_kg for z in self.zones) / total)

    def fragments_per_steradian(self) -> float:
        """TP-12's ``Q0``: the densest zone's count / its solid angle, sr^-1."""
        return float(max(z.count / z.solid_angle_sr for z in self.zones))

    def weights(self, zone) -> np.ndarray:
        """Weights of a set of members from their zones: ``count_z / n_z``.

        Parameters
        ----------
        zone : (n,) int, the members' zones (e.g. of a subset of a sample)

        Returns
        -------
        (n,) float, real fragments per member; per zone they add up to the zone's count
        """
        z = np.asarray(zone, dtype=np.int64)
        if z.ndim != 1 or (z.size and (z.min() < 0 or z.max() >= len(self.zones))):
            raise ValueError(f"zone: must be (n,) indices into the {len(self.zones)} zones")
        counts = np.array([zz.count for zz in self.zones], dtype=float)
        n_in = np.bincount(z, minlength=len(self.zones)).astype(float)
        per = np.divide(counts, n_in, out=np.zeros_like(counts), where=n_in > 0)
        return per[z]

    def sample(self, indices, seed: int) -> FragmentField:
        """Draw members ``indices`` (zone, mass, direction) and their weights.

        Parameters
        ----------
        indices : (n,) int >= 0, member numbers (each its own random stream)
        seed : int >= 0, the study's seed

        Returns
        -------
        FragmentField of n members
        """
        idx = np.asarray(indices)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            raise ValueError(f"indices: must be (n,) integers, got shape {idx.shape} of {idx.dtype}")
        idx = idx.astype(np.int64)
        if idx.size and idx.min() < 0:
            raise ValueError("indices: must be non-negative")
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed: must be a non-negative integer, got {seed!r}")
        u = _member_uniforms(idx, int(seed), 4)
        n = idx.size
        counts = np.array([z.count for z in self.zones], dtype=float)
        cum = np.cumsum(counts) / counts.sum()
        cum[-1] = 1.0
        zone = np.minimum(np.searchsorted(cum, u[:, 0], side="right"), len(self.zones) - 1).astype(np.int64)
        mass = np.empty(n)
        speed = np.empty(n)
        cos_t = np.empty(n)
        for k, z in enumerate(self.zones):
            sel = zone == k
            if not np.any(sel):
                continue
            speed[sel] = z.speed_m_s
            if z.masses_kg is not None:
                pick = np.minimum((u[sel, 1] * len(z.masses_kg)).astype(np.int64), len(z.masses_kg) - 1)
                mass[sel] = np.asarray(z.masses_kg)[pick]
            else:
                # 1 - u in (0, 1]; u = 0 (probability 2^-53) would give m = 0: 1 - 2^-53 instead
                frac = np.where(u[sel, 1] > 0.0, 1.0 - u[sel, 1], 1.0 - 2.0 ** -53)
                mass[sel] = mott_masses_kg(cast(float, z.mu_kg), frac, z.beta)
            c1, c2 = math.cos(math.radians(z.theta1_deg)), math.cos(math.radians(z.theta2_deg))
            cos_t[sel] = c1 - u[sel, 2] * (c1 - c2)
        phi = 2.0 * np.pi * u[:, 3]
        sin_t = np.sqrt(np.clip(1.0 - cos_t * cos_t, 0.0, 1.0))
        e1, e2 = _axis_basis(self.axis)
        direction = ((sin_t * np.cos(phi))[:, None] * e1 + (sin_t * np.sin(phi))[:, None] * e2
                     + cos_t[:, None] * self.axis)
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        return FragmentField(mass_kg=mass, speed_m_s=speed, direction=direction, zone=zone,
                             weight=self.weights(zone), warnings=self.missing_zone_warnings(zone))

    def missing_zone_warnings(self, zone) -> tuple[str, ...]:
        """One warning per zone with fragments that none of the members ``zone`` (their zone
        indices) drew: its fragments are missing from the weights."""
        z = np.asarray(zone, dtype=np.int64)
        n_in = np.bincount(z, minlength=len(self.zones))
        return tuple(
            f"source zone {k} ({zz.theta1_deg:g}-{zz.theta2_deg:g} deg, {zz.count:g} fragments) drew no "
            f"member: its fragments are missing from the weights"
            for k, zz in enumerate(self.zones) if zz.count > 0 and n_in[k] == 0 and z.size > 0)

    def _describe_core(self) -> dict:
        return {
            "kind": self.kind,
            "n_fragments": self.n_fragments,
            "initial_speed_m_s": self.initial_speed_m_s,
            "mean_mass_kg": self.mean_mass_kg,
            "fragments_per_steradian": self.fragments_per_steradian(),
            "height_m": float(self.height_m),
            "axis": [float(x) for x in self.axis],
            "net_explosive_weight_kg": self.net_explosive_weight_kg,
            "zones": [z.to_dict() for z in self.zones],
        }


class CylinderSource(_ZonedSource):
    """A cased cylindrical charge: Gurney speed, Mott masses, a side-spray belt.

    Parameters
    ----------
    inner_diameter_m : float, m, the charge diameter ``d``
    wall_thickness_m : float, m, the casing wall ``t`` (< d/2)
    length_m : float, m, the cylinder's length ``L``
    casing_density_kg_m3, charge_density_kg_m3 : float, kg/m^3
    explosive : str or None, a row of :data:`EXPLOSIVES` (supplies the constants not given)
    gurney_m_s : float or None, m/s, sqrt(2E) (overrides the table's)
    mott_b : float or None, lb^(1/2) in^(-7/6) (overrides the table's)
    mott_beta : float, Mott exponent (the B scaling is for 1/2)
    axis : (3,) float, the cylinder's axis, any non-zero vector (normalised); the detonation
        runs along +axis
    height_m : float, m, height of the centre above the ground
    belt_half_width_deg : float, deg, half-width ``w`` of the side-spray belt
    taylor_deflection : bool, tilt the belt towards +axis by the Taylor angle
    detonation_speed_m_s : float or None, m/s (overrides the table's; needed for the deflection)
    tnt_equivalence : float or None (overrides the table's)

    Masses: casing ``M = pi/4 ((d + 2t)^2 - d^2) L rho_c``, charge ``C = pi/4 d^2 L rho_e``
    (end caps and their fragments are not modelled). Speed ``V0`` from Gurney (n = 2). All
    ``N0 = M / mean mass`` fragments are thrown into one zone: polar angles from the axis
    ``90 - delta - w`` to ``90 - delta + w`` deg (``delta`` the Taylor angle or 0), uniform in
    ``cos theta``, azimuth uniform. Net explosive weight ``C x tnt_equivalence``.
    """

    kind = "cylinder"

    def __init__(self, inner_diameter_m, wall_thickness_m, length_m, casing_density_kg_m3,
                 charge_density_kg_m3, explosive=None, gurney_m_s=None, mott_b=None, mott_beta=0.5,
                 axis=(0, 0, 1), height_m=1.0, belt_half_width_deg=15.0, taylor_deflection=True,
                 detonation_speed_m_s=None, tnt_equivalence=None):
        self.inner_diameter_m = _num(inner_diameter_m, "source.inner_diameter_m", "m")
        self.wall_thickness_m = _num(wall_thickness_m, "source.wall_thickness_m", "m")
        self.length_m = _num(length_m, "source.length_m", "m")
        self.casing_density_kg_m3 = _num(casing_density_kg_m3, "source.casing_density_kg_m3", "kg/m^3")
        self.charge_density_kg_m3 = _num(charge_density_kg_m3, "source.charge_density_kg_m3", "kg/m^3")
        if self.wall_thickness_m >= self.inner_diameter_m / 2.0:
            raise ValueError(f"source.wall_thickness_m: a wall of {self.wall_thickness_m:g} m is not thinner "
                             f"than the charge radius {self.inner_diameter_m / 2.0:g} m "
                             f"(inner_diameter_m / 2): the Gurney and Mott cylinder formulas are for t < d/2")
        row = None if explosive is None else _explosive_row(explosive)
        self.explosive = None if row is None else row.name
        self.gurney_m_s, self.gurney_source = self._constant(
            gurney_m_s, row, "gurney_m_s", "source.gurney_m_s", "Gurney speed sqrt(2E)", "m/s",
            None if row is None else row.gurney_source)
        self.mott_b, self.mott_source = self._constant(
            mott_b, row, "mott_b", "source.mott_b", "Mott B", "lb^(1/2) in^(-7/6)",
            None if row is None else row.mott_source)
        self.mott_beta = _num(mott_beta, "source.mott_beta", "1")
        self.axis = _unit_axis(axis)
        self.height_m = _num(height_m, "source.height_m", "m", allow_zero=True)
        self.belt_half_width_deg = _num(belt_half_width_deg, "source.belt_half_width_deg", "deg")
        if self.belt_half_width_deg > 90.0:
            raise ValueError(f"source.belt_half_width_deg: must be in (0, 90] deg, "
                             f"got {belt_half_width_deg!r}")
        if not isinstance(taylor_deflection, bool | np.bool_):
            raise ValueError(f"source.taylor_deflection: must be true or false, got {taylor_deflection!r}")
        self.taylor_deflection = bool(taylor_deflection)
        if tnt_equivalence is not None:
            self.tnt_equivalence = _num(tnt_equivalence, "source.tnt_equivalence", "1")
            self.tnt_source = "given in the configuration"
        elif row is not None:
            self.tnt_equivalence, self.tnt_source = row.tnt_equivalence, row.tnt_source
        else:
            self.tnt_equivalence, self.tnt_source = 1.0, _TNT_EQ_ASSUMED

        d, t, length = self.inner_diameter_m, self.wall_thickness_m, self.length_m
        self.casing_mass_kg = (math.pi / 4.0 * ((d + 2.0 * t) ** 2 - d ** 2) * length
                               * self.casing_density_kg_m3)
        self.charge_mass_kg = math.pi / 4.0 * d ** 2 * length * self.charge_density_kg_m3
        self.net_explosive_weight_kg = self.charge_mass_kg * self.tnt_equivalence
        self.speed_m_s = gurney_cylinder_speed_m_s(self.gurney_m_s, self.casing_mass_kg, self.charge_mass_kg)
        self.mu_kg = mott_mu_kg(self.mott_b, t, d)
        self.mott_mean_mass_kg = mott_mean_mass_kg(self.mu_kg, self.mott_beta)
        self.count = mott_count(self.casing_mass_kg, self.mu_kg, self.mott_beta)

        self.detonation_speed_m_s, self.detonation_source = None, _NO_VALUE
        if detonation_speed_m_s is not None:
            self.detonation_speed_m_s = _num(detonation_speed_m_s, "source.detonation_speed_m_s", "m/s")
            self.detonation_source = "given in the configuration"
        elif row is not None and row.detonation_speed_m_s is not None:
            self.detonation_speed_m_s = row.detonation_speed_m_s
            self.detonation_source = row.detonation_source
        self.taylor_angle_deg = 0.0
        if self.taylor_deflection:
            if self.detonation_speed_m_s is None:
                what = ("no explosive is given" if row is None
                        else f"the explosives table has none for {row.name!r}")
                raise ValueError(f"source.detonation_speed_m_s: needed for the Taylor deflection and {what}; "
                                 f"give source.detonation_speed_m_s (m/s) or set source.taylor_deflection = "
                                 f"false")
            if self.speed_m_s >= 2.0 * self.detonation_speed_m_s:
                raise ValueError(f"source.detonation_speed_m_s: the Taylor angle needs V0 < 2 D, got V0 = "
                                 f"{self.speed_m_s:g} m/s, D = {self.detonation_speed_m_s:g} m/s")
            self.taylor_angle_deg = math.degrees(taylor_angle_rad(self.speed_m_s, self.detonation_speed_m_s))
        t1 = 90.0 - self.taylor_angle_deg - self.belt_half_width_deg
        t2 = 90.0 - self.taylor_angle_deg + self.belt_half_width_deg
        if t1 < 0.0 or t2 > 180.0:
            raise ValueError(f"source.belt_half_width_deg: the belt {t1:g}-{t2:g} deg (with the Taylor angle "
                             f"{self.taylor_angle_deg:g} deg) leaves [0, 180] deg; make it narrower")
        self.zones = [Zone(t1, t2, self.count, self.speed_m_s, self.mu_kg, self.mott_beta, None)]

    @staticmethod
    def _constant(given, row, attr, key, what, unit, row_source):
        if given is not None:
            return _num(given, key, unit), "given in the configuration"
        if row is None:
            raise ValueError(f"{key}: required when source.explosive is not given ({what}, {unit})")
        value = getattr(row, attr)
        if value is None:
            raise ValueError(f"{key}: the explosives table has no {what} for {row.name!r}; "
                             f"give {key} ({unit})")
        return float(value), row_source

    def describe(self) -> dict:
        """hazard.json's ``source``: the core keys, the Mott fit, masses, constants and their sources."""
        out = self._describe_core()
        out.update({
            "mott": {"mu_kg": self.mu_kg, "mean_mass_kg": self.mott_mean_mass_kg, "b": self.mott_b,
                     "beta": self.mott_beta},
            "casing_mass_kg": self.casing_mass_kg,
            "charge_mass_kg": self.charge_mass_kg,
            "tnt_equivalence": self.tnt_equivalence,
            "gurney_m_s": self.gurney_m_s,
            "explosive": self.explosive,
            "detonation_speed_m_s": self.detonation_speed_m_s,
            "taylor_deflection": self.taylor_deflection,
            "taylor_angle_deg": self.taylor_angle_deg,
            "belt_half_width_deg": self.belt_half_width_deg,
            "inner_diameter_m": self.inner_diameter_m,
            "wall_thickness_m": self.wall_thickness_m,
            "length_m": self.length_m,
            "casing_density_kg_m3": self.casing_density_kg_m3,
            "charge_density_kg_m3": self.charge_density_kg_m3,
            "sources": {
                "gurney_m_s": self.gurney_source,
                "mott_b": self.mott_source,
                "detonation_speed_m_s": self.detonation_source if self.taylor_deflection else "not used",
                "tnt_equivalence": self.tnt_source,
                "gurney": "V = sqrt(2E) (M/C + 1/2)^(-1/2), cylinder (Gurney; Cooper 1996, as quoted)",
                "mott": "sqrt(mu) = B t^(5/6) d^(1/3) (1 + t/d), mu lb, t and d in (Mott 1947; Cooper 1996 "
                        "and IATG 01.80, as quoted); N0 = M / (mu Gamma(1 + 1/beta))",
                "taylor": "sin(delta) = V0 / (2 D) (Taylor)",
            },
        })
        return out


class ZoneSource(_ZonedSource):
    """A source given as polar emission zones about ``axis`` (e.g. from an arena test).

    Parameters
    ----------
    zones : list of Zone or of mappings with Zone's field names (``mu_kg``, ``beta``,
        ``masses_kg``), non-overlapping
    axis : (3,) float, the item's axis (normalised; not zero)
    height_m : float, m
    net_explosive_weight_kg : float or None, kg (for the policy distance)
    """

    kind = "zones"

    def __init__(self, zones: Sequence, axis, height_m, net_explosive_weight_kg=None):
        self.zones = _check_zones(list(zones),
                                  lambda i: "source.zones" if i is None else f"source.zones[{i}]",
                                  lambda i: f"zones[{i}]")
        self.axis = _unit_axis(axis)
        self.height_m = _num(height_m, "source.height_m", "m", allow_zero=True)
        self.net_explosive_weight_kg = (None if net_explosive_weight_kg is None else
                                        _num(net_explosive_weight_kg, "source.net_explosive_weight_kg", "kg"))

    @classmethod
    def from_csv(cls, path_or_file, axis, height_m, net_explosive_weight_kg=None) -> ZoneSource:
        """A ZoneSource from :func:`read_zones_csv`."""
        return cls(read_zones_csv(path_or_file), axis, height_m, net_explosive_weight_kg)

    def describe(self) -> dict:
        out = self._describe_core()
        mus = {(z.mu_kg, z.beta) for z in self.zones if z.mu_kg is not None}
        mott = None
        if len(mus) == 1 and all(z.mu_kg is not None for z in self.zones):
            mu, beta = mus.pop()
            mott = {"mu_kg": mu, "mean_mass_kg": mott_mean_mass_kg(mu, beta), "b": None, "beta": beta}
        out.update({"mott": mott, "casing_mass_kg": None, "charge_mass_kg": None, "tnt_equivalence": None,
                    "gurney_m_s": None, "explosive": None,
                    "sources": {"zones": "given in the configuration"}})
        return out


class IsotropicSource(_ZonedSource):
    """``n_fragments`` fragments thrown uniformly over the sphere at one speed.

    Parameters
    ----------
    n_fragments : float, real fragments (> 0)
    mass_kg : float or (k,) float, kg; a list is drawn from uniformly
    speed_m_s : float, m/s
    height_m : float, m
    """

    kind = "isotropic"

    def __init__(self, n_fragments, mass_kg, speed_m_s, height_m=0.0):
        count = _num(n_fragments, "source.n_fragments", "fragments")
        masses = np.atleast_1d(np.asarray(mass_kg, dtype=float))
        if masses.ndim != 1 or masses.size == 0 or not np.all(np.isfinite(masses) & (masses > 0)):
            raise ValueError(f"source.mass_kg: must be a positive mass or a list of them (kg), "
                             f"got {mass_kg!r}")
        speed = _num(speed_m_s, "source.speed_m_s", "m/s")
        self.axis = np.array([0.0, 0.0, 1.0])
        self.height_m = _num(height_m, "source.height_m", "m", allow_zero=True)
        self.net_explosive_weight_kg = None
        self.zones = [Zone(0.0, 180.0, count, speed, None, 0.5, tuple(float(m) for m in masses))]

    def describe(self) -> dict:
        out = self._describe_core()
        out.update({"mott": None, "casing_mass_kg": None, "charge_mass_kg": None, "tnt_equivalence": None,
                    "gurney_m_s": None, "explosive": None,
                    "sources": {"fragments": "given in the configuration"}})
        return out
