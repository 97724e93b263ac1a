"""What a hazard study gives: the simulated fragments (:class:`HazardMembers`) and the study's
result (:class:`HazardResult`), from which ``hazard.json``, ``hazard.nc``, ``members.parquet``,
the figures and ``report.html`` are written.

Frame (docs/hazard.md): origin at the item, ``z`` up, ``x`` east, ``y`` north; the ground is
``z = -height_m``. Azimuths in degrees counter-clockwise from +x in ``[0, 360)``; elevations in
degrees, up positive; path and impact angles in degrees below the horizontal.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

__all__ = ["HazardMembers", "HazardResult", "MEMBER_COLUMNS", "CROSSING_COLUMNS"]

#: The per-member columns of ``members.parquet`` (one value per simulated fragment), in order.
MEMBER_COLUMNS = (
    "member", "shape", "zone", "weight", "mass_kg", "scale", "launch_speed_m_s", "launch_azimuth_deg",
    "launch_elevation_deg", "launch_angular_speed_deg_s", "stop_reason", "time_s", "steps", "landed",
    "impact_x_m", "impact_y_m", "impact_range_m", "impact_azimuth_deg", "impact_speed_m_s",
    "impact_energy_j", "impact_angle_deg", "final_angular_speed_deg_s", "mach_clamped", "subsonic",
)
#: The per-member, per-sphere columns (n, nr): NaN where the sphere ``range_m[k]`` was not crossed.
CROSSING_COLUMNS = ("cross_time_s", "cross_speed_m_s", "cross_energy_j", "cross_azimuth_deg",
                    "cross_elevation_deg", "cross_path_angle_deg")


@dataclass
class HazardMembers:
    """The simulated fragments of a hazard study and what their flights gave.

    Attributes (n members; see :data:`MEMBER_COLUMNS`)
    ----------
    member : (n,) int64, member index (its random stream: ``SeedSequence(seed, spawn_key=(i,))``)
    shape : (n,) str, the name of the fragment shape flown
    zone : (n,) int64, emission zone of the source
    weight : (n,) float, real fragments this member stands for
    mass_kg, scale : (n,) float, mass and the length factor applied to the shape
    launch_speed_m_s, launch_azimuth_deg, launch_elevation_deg, launch_angular_speed_deg_s : (n,)
    stop_reason : (n,) str (``fragmodel.flight.state.STOP_REASONS``), time_s : (n,) s,
    steps : (n,) int64 integration steps
    landed : (n,) bool, stopped on the ground
    impact_x_m, impact_y_m, impact_range_m (horizontal distance from the item),
    impact_azimuth_deg, impact_speed_m_s, impact_energy_j, impact_angle_deg (below the
    horizontal) : (n,) float, NaN where not landed
    final_angular_speed_deg_s : (n,)
    mach_clamped : (n,) bool, the table was evaluated outside its Mach range
    subsonic : (n,) bool, the flight went below the table's lowest computed (not extrapolated) Mach
    range_m : (nr,) m, the sphere radii of the crossings (the grid's ring centres)
    cross_* : (n, nr), at the first outward crossing of ``|r| = range_m[k]``; NaN if none
    """

    member: np.ndarray
    shape: np.ndarray
    zone: np.ndarray
    weight: np.ndarray
    mass_kg: np.ndarray
    scale: np.ndarray
    launch_speed_m_s: np.ndarray
    launch_azimuth_deg: np.ndarray
    launch_elevation_deg: np.ndarray
    launch_angular_speed_deg_s: np.ndarray
    stop_reason: np.ndarray
    time_s: np.ndarray
    steps: np.ndarray
    landed: np.ndarray
    impact_x_m: np.ndarray
    impact_y_m: np.ndarray
    impact_range_m: np.ndarray
    impact_azimuth_deg: np.ndarray
    impact_speed_m_s: np.ndarray
    impact_energy_j: np.ndarray
    impact_angle_deg: np.ndarray
    final_angular_speed_deg_s: np.ndarray
    mach_clamped: np.ndarray
    subsonic: np.ndarray
    range_m: np.ndarray
    cross_time_s: np.ndarray
    cross_speed_m_s: np.ndarray
    cross_energy_j: np.ndarray
    cross_azimuth_deg: np.ndarray
    cross_elevation_deg: np.ndarray
    cross_path_angle_deg: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.member)
        for name in MEMBER_COLUMNS:
            if len(getattr(self, name)) != n:
                raise ValueError(f"HazardMembers.{name} has {len(getattr(self, name))} rows, expected {n}")
        nr = len(self.range_m)
        for name in CROSSING_COLUMNS:
            if np.shape(getattr(self, name)) != (n, nr):
                raise ValueError(f"HazardMembers.{name} must have shape ({n}, {nr}), "
                                 f"got {np.shape(getattr(self, name))}")

    @property
    def n(self) -> int:
        return int(len(self.member))

    def columns(self) -> dict[str, np.ndarray]:
        """The (n,) columns by name, in :data:`MEMBER_COLUMNS` order."""
        return {name: getattr(self, name) for name in MEMBER_COLUMNS}

    def crossing_columns(self) -> dict[str, np.ndarray]:
        """The (n, nr) crossing arrays by name."""
        return {name: getattr(self, name) for name in CROSSING_COLUMNS}

    def subset(self, indices) -> HazardMembers:
        """The members at ``indices`` (an index array, a boolean mask or a slice); weights are
        copied as they are (a caller that needs them for the subset recomputes them)."""
        kw: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            kw[f.name] = v if f.name == "range_m" else v[indices]
        return HazardMembers(**kw)

    @classmethod
    def concat(cls, parts: list[HazardMembers]) -> HazardMembers:
        """Members of several parts, in order (the parts share ``range_m``)."""
        if not parts:
            raise ValueError("concat needs at least one part")
        kw: dict[str, Any] = {}
        for f in fields(cls):
            if f.name == "range_m":
                kw[f.name] = parts[0].range_m
            else:
                kw[f.name] = np.concatenate([getattr(p, f.name) for p in parts])
        return cls(**kw)

    def to_npz_bytes(self) -> bytes:
        """Every field as one ``.npz`` (compressed; float64 and int64 exactly, strings as
        unicode arrays): how a batch of members is stored and sent between processes."""
        import io

        buf = io.BytesIO()
        arrays = {f.name: np.asarray(getattr(self, f.name)) for f in fields(self)}
        for name in ("shape", "stop_reason"):
            arrays[name] = np.asarray(arrays[name], dtype=str)
        np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
        return buf.getvalue()

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> HazardMembers:
        """The members of :meth:`to_npz_bytes`'s bytes."""
        import io

        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            missing = [f.name for f in fields(cls) if f.name not in z.files]
            if missing:
                raise ValueError(f"hazard members file lacks {', '.join(missing)}")
            return cls(**{f.name: z[f.name] for f in fields(cls)})


@dataclass
class HazardResult:
    """A hazard study's result: everything the output files, figures and page are made from.

    Attributes
    ----------
    config : the :class:`fragmodel.hazard.config.HazardConfig` flown
    source : dict, ``Source.describe()`` (hazard.json ``source``)
    grid : :class:`fragmodel.hazard.grid.PolarGrid`
    criteria : :class:`fragmodel.hazard.criteria.Criteria`
    members : HazardMembers
    analysis : :class:`fragmodel.hazard.analysis.Analysis` of all members
    convergence : dict, ``{"n": [n/4, n], "hfd_m": [...], "ci95": [[lo, hi], ...]}``: the
        distance from the first quarter of the members (a study of n/4) beside all of them
    tp12 : dict, the TP-12 closed form for the same source (``hfd_m``, its inputs)
    policy : dict, the DoD / 14 CFR 420 default distance (``hfd_m``, labelled policy)
    shapes : list of dict, each shape flown (name, kind, members, table Mach range, ...)
    warnings : list of str, every warning of the study (the analysis's and the flights')
    timing_s : dict, wall time of the parts (tables, flights, analysis)
    seed, n : the ensemble's seed and member count
    """

    config: Any
    source: dict
    grid: Any
    criteria: Any
    members: HazardMembers
    analysis: Any
    convergence: dict
    tp12: dict
    policy: dict
    shapes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    timing_s: dict = field(default_factory=dict)
    seed: int = 0
    n: int = 0

    def to_summary(self) -> dict:
        """``hazard.json``'s dict (JSON-ready through :func:`fragmodel.jsonsafe.to_jsonable`).

        Keys scripts rely on (issue 22): ``source.n_fragments``, ``source.initial_speed_m_s``,
        ``source.mott.mu_kg``, ``source.mott.mean_mass_kg``, ``hfd_m.value``, ``hfd_m.ci95``,
        ``hfd_m.by_sector``, ``tp12.hfd_m``, ``policy.hfd_m``, ``warnings``.
        """
        from dataclasses import asdict

        from fragmodel.jsonsafe import to_jsonable

        a = self.analysis.to_dict()
        out = {
            "n_members": self.n,
            "seed": self.seed,
            "source": self.source,
            "criteria": asdict(self.criteria),
            "grid": self.grid.to_dict() if hasattr(self.grid, "to_dict") else asdict(self.grid),
            "hfd_m": a["hfd_m"],
            "p_hit_range_m": a.get("p_hit_range_m"),
            "furthest_hazardous_m": a.get("furthest_hazardous_m"),
            "tp12": self.tp12,
            "policy": self.policy,
            "convergence": self.convergence,
            "shapes": self.shapes,
            "flights": _flight_counts(self.members),
            "warnings": list(self.warnings),
            "timing_s": self.timing_s,
            "config": self.config.to_dict() if hasattr(self.config, "to_dict") else self.config,
        }
        return to_jsonable(out)


def _flight_counts(m: HazardMembers) -> dict:
    """How the flights ended: counts by stop reason, landed, Mach-clamped and subsonic members."""
    reasons, counts = np.unique(np.asarray(m.stop_reason, dtype=str), return_counts=True)
    return {"stop_reasons": {str(r): int(c) for r, c in zip(reasons, counts, strict=True)},
            "landed": int(np.count_nonzero(m.landed)),
            "mach_clamped": int(np.count_nonzero(m.mach_clamped)),
            "subsonic": int(np.count_nonzero(m.subsonic)),
            "steps_total": int(np.sum(m.steps)), "time_s_median": float(np.median(m.time_s)) if m.n else None}
