"""Results of :func:`fragmodel.flight.fly` (:class:`FlightResult`, one trajectory) and of
:func:`fragmodel.flight.fly_batch` (:class:`BatchResult`, per-member arrays), SI throughout.

A :class:`BatchResult` is built from parts and cut into parts without losing anything:
``BatchResult.concat([r.slice(0, k), r.slice(k, len(r))])`` equals ``r`` member for member
(e.g. a batch flown in parts, or several cases flown in one batch and cut apart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from fragmodel.flight.state import STOP_REASONS

__all__ = ["FlightResult", "BatchResult", "HISTORY_COLUMNS"]

HISTORY_COLUMNS = ("time_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "qw", "qx", "qy", "qz",
                   "p_rad_s", "q_rad_s", "r_rad_s")


@dataclass
class FlightResult:
    """One trajectory's summary (SI).

    Attributes
    ----------
    stop_reason : str, one of ``STOP_REASONS`` (not "running")
    time_s : float, s
    position_m, velocity_m_s : (3,) float, inertial axes
    quaternion : (4,) float, body -> inertial
    omega_body_rad_s : (3,) float, body axes, rad/s
    distance_m : float, m, downrange distance x at the stop
    steps : int, accepted steps; rejected_steps : int (adaptive only)
    stations_m, station_drift_m, station_speed_m_s, station_angular_speed_rad_s,
    station_time_s : (k,) float (NaN for a station not reached)
    history : (m, 14) float or None, columns ``HISTORY_COLUMNS``
    mach_clamped_evaluations : int, load evaluations whose Mach was outside the table
    """

    stop_reason: str
    time_s: float
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    quaternion: np.ndarray
    omega_body_rad_s: np.ndarray
    distance_m: float
    steps: int
    rejected_steps: int
    stations_m: np.ndarray
    station_drift_m: np.ndarray
    station_speed_m_s: np.ndarray
    station_angular_speed_rad_s: np.ndarray
    station_time_s: np.ndarray
    history: np.ndarray | None = None
    mach_clamped_evaluations: int = 0

    @property
    def final_speed_m_s(self) -> float:
        return float(np.linalg.norm(self.velocity_m_s))

    @property
    def final_angular_speed_deg_s(self) -> float:
        return float(np.degrees(np.linalg.norm(self.omega_body_rad_s)))

    @property
    def lateral_drift_m(self) -> float:
        return float(np.hypot(self.position_m[1], self.position_m[2]))

    def to_dict(self) -> dict:
        """JSON-ready summary with the keys of ``fragmodel fly --json``."""
        def fl(a):
            return [float(x) for x in np.asarray(a)]

        return {
            "stop_reason": self.stop_reason,
            "time_s": float(self.time_s),
            "distance_m": float(self.distance_m),
            "final_speed_m_s": self.final_speed_m_s,
            "final_angular_speed_deg_s": self.final_angular_speed_deg_s,
            "lateral_drift_m": self.lateral_drift_m,
            "position_m": fl(self.position_m),
            "velocity_m_s": fl(self.velocity_m_s),
            "quaternion": fl(self.quaternion),
            "angular_velocity_body_rad_s": fl(self.omega_body_rad_s),
            "steps": int(self.steps),
            "rejected_steps": int(self.rejected_steps),
            "mach_clamped_evaluations": int(self.mach_clamped_evaluations),
            "stations": [
                {"x_m": float(x), "drift_m": _none_nan(d), "speed_m_s": _none_nan(s),
                 "angular_speed_deg_s": _none_nan(np.degrees(w)), "time_s": _none_nan(t)}
                for x, d, s, w, t in zip(self.stations_m, self.station_drift_m, self.station_speed_m_s,
                                         self.station_angular_speed_rad_s, self.station_time_s,
                                         strict=True)
            ],
        }


def _none_nan(v) -> float | None:
    v = float(v)
    return None if math.isnan(v) else v


@dataclass
class BatchResult:
    """Per-member arrays of :func:`fly_batch` (n members, k drift stations).

    Attributes
    ----------
    stop_reason : (n,) str; stop_code : (n,) int (index into ``STOP_REASONS``)
    time_s, distance_m : (n,) float
    position_m, velocity_m_s, omega_body_rad_s : (n, 3) float; quaternion : (n, 4) float
    steps, rejected_steps, mach_clamped_evaluations : (n,) int
    stations_m : (k,) float; station_drift_m, station_speed_m_s, station_angular_speed_rad_s,
    station_time_s : (n, k) float (NaN where a station was not reached)
    ranges_m : (kr,) float, radii of the range spheres about the origin
    range_crossings : (n, kr, 9) float, the state at each member's first outward crossing of
        each range sphere, columns ``fragmodel.flight.kernels.RS_*`` (time s, speed m/s,
        position x, y, z m, velocity x, y, z m/s, angular speed rad/s); NaN where not crossed
    histories : list of (m_i, 14) arrays, or None
    kernel : "lanes" or "scalar", the integrator kernel that flew the batch
    kernel_note : str or None, why the scalar kernel flew a batch the lane kernel could not
        (the adaptive integrator), None otherwise
    parallel : "threads", "processes" or "none" (one worker)
    """

    stop_code: np.ndarray
    time_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    quaternion: np.ndarray
    omega_body_rad_s: np.ndarray
    steps: np.ndarray
    rejected_steps: np.ndarray
    mach_clamped_evaluations: np.ndarray
    stations_m: np.ndarray
    station_drift_m: np.ndarray
    station_speed_m_s: np.ndarray
    station_angular_speed_rad_s: np.ndarray
    station_time_s: np.ndarray
    ranges_m: np.ndarray
    range_crossings: np.ndarray
    histories: list | None = None
    kernel: str = "scalar"
    kernel_note: str | None = None
    parallel: str = "none"

    @property
    def stop_reason(self) -> np.ndarray:
        return np.array(STOP_REASONS, dtype=object)[self.stop_code].astype(str)

    @property
    def distance_m(self) -> np.ndarray:
        return self.position_m[:, 0].copy()

    @property
    def speed_m_s(self) -> np.ndarray:
        return np.linalg.norm(self.velocity_m_s, axis=1)

    def __len__(self) -> int:
        return int(self.stop_code.shape[0])

    def member(self, i: int) -> FlightResult:
        """Member ``i`` as a :class:`FlightResult`."""
        return FlightResult(
            stop_reason=STOP_REASONS[int(self.stop_code[i])], time_s=float(self.time_s[i]),
            position_m=self.position_m[i].copy(), velocity_m_s=self.velocity_m_s[i].copy(),
            quaternion=self.quaternion[i].copy(), omega_body_rad_s=self.omega_body_rad_s[i].copy(),
            distance_m=float(self.position_m[i, 0]), steps=int(self.steps[i]),
            rejected_steps=int(self.rejected_steps[i]), stations_m=self.stations_m.copy(),
            station_drift_m=self.station_drift_m[i].copy(),
            station_speed_m_s=self.station_speed_m_s[i].copy(),
            station_angular_speed_rad_s=self.station_angular_speed_rad_s[i].copy(),
            station_time_s=self.station_time_s[i].copy(),
            history=None if self.histories is None else self.histories[i],
            mach_clamped_evaluations=int(self.mach_clamped_evaluations[i]),
        )

    @classmethod
    def member_fields(cls) -> tuple[str, ...]:
        """Names of the per-member array fields (first axis n): everything but ``stations_m``,
        ``histories`` and the run descriptions ``kernel``, ``kernel_note``, ``parallel``."""
        return tuple(f.name for f in fields(cls) if f.name not in _BATCH_WIDE)

    @classmethod
    def concat(cls, parts) -> BatchResult:
        """One batch from consecutive parts (members in the order given), e.g. a pilot and the
        rest of a batch flown with another number of workers.

        The parts must share their drift stations (ValueError otherwise). ``histories`` is the
        parts' lists joined when every part has histories, else None. ``kernel`` and
        ``parallel`` are the parts' values when they agree, else the distinct values joined
        with "+" in order of first appearance (``"none+processes"``: a serial pilot, then a
        process pool); ``kernel_note`` is the first part's note that is not None.
        """
        parts = list(parts)
        if not parts:
            raise ValueError("BatchResult.concat needs at least one part")
        for j, p in enumerate(parts):
            if not isinstance(p, BatchResult):
                raise ValueError(f"BatchResult.concat: part {j} is a {type(p).__name__}, not a BatchResult")
        stations = np.asarray(parts[0].stations_m, dtype=float)
        ranges = np.asarray(parts[0].ranges_m, dtype=float)
        for j, p in enumerate(parts[1:], start=1):
            if not np.array_equal(np.asarray(p.stations_m, dtype=float), stations):
                raise ValueError(f"BatchResult.concat: part {j} has drift stations "
                                 f"{np.asarray(p.stations_m).tolist()}, part 0 {stations.tolist()}")
            if not np.array_equal(np.asarray(p.ranges_m, dtype=float), ranges):
                raise ValueError(f"BatchResult.concat: part {j} has range spheres "
                                 f"{np.asarray(p.ranges_m).tolist()}, part 0 {ranges.tolist()}")
        arrays = {k: np.concatenate([np.asarray(getattr(p, k)) for p in parts]) for k in cls.member_fields()}
        histories = None
        if all(p.histories is not None for p in parts):
            histories = [h for p in parts for h in p.histories]

        def joined(name):
            seen = list(dict.fromkeys(getattr(p, name) for p in parts))
            return seen[0] if len(seen) == 1 else "+".join(seen)

        return cls(**arrays, stations_m=stations.copy(), ranges_m=ranges.copy(), histories=histories,
                   kernel=joined("kernel"),
                   kernel_note=next((p.kernel_note for p in parts if p.kernel_note is not None), None),
                   parallel=joined("parallel"))

    def slice(self, a: int, b: int) -> BatchResult:
        """Members ``a`` to ``b - 1`` as a new batch (copies; ``0 <= a <= b <= len(self)``,
        ValueError otherwise); stations and run descriptions are kept."""
        n = len(self)
        if not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in (a, b)) \
                or not 0 <= a <= b <= n:
            raise ValueError(f"BatchResult.slice(a, b) needs integers 0 <= a <= b <= {n}, got ({a!r}, {b!r})")
        a, b = int(a), int(b)
        arrays = {k: np.asarray(getattr(self, k))[a:b].copy() for k in self.member_fields()}
        histories = None if self.histories is None else [h.copy() for h in self.histories[a:b]]
        return type(self)(**arrays, stations_m=np.asarray(self.stations_m).copy(),
                          ranges_m=np.asarray(self.ranges_m).copy(), histories=histories,
                          kernel=self.kernel, kernel_note=self.kernel_note, parallel=self.parallel)

    def to_dict(self) -> dict:
        """JSON-ready arrays (lists)."""
        d = {k: np.asarray(getattr(self, k)).tolist() for k in (
            "time_s", "position_m", "velocity_m_s", "quaternion", "omega_body_rad_s", "steps",
            "rejected_steps", "mach_clamped_evaluations", "stations_m", "station_drift_m",
            "station_speed_m_s", "station_angular_speed_rad_s", "station_time_s")}
        d["stop_reason"] = self.stop_reason.tolist()
        d["distance_m"] = self.distance_m.tolist()
        return d


_BATCH_WIDE = frozenset({"stations_m", "ranges_m", "histories", "kernel", "kernel_note", "parallel"})
