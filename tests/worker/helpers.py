"""Small helpers of the worker tests: a mass-properties fragment, ensembles, member queries."""

from __future__ import annotations

import numpy as np
from sqlalchemy import func, select

from services.catalog.db import session_scope

INERTIA = [[5e-6, 0, 0], [0, 4e-6, 0], [0, 0, 3e-6]]


def make_fragment(client, name="fleet") -> int:
    r = client.post(
        "/fragments",
        json={"name": name, "mass_kg": 0.05, "inertia_kg_m2": INERTIA, "center_of_mass_m": [0, 0, 0]},
    )
    assert r.status_code in (200, 201), r.text
    return r.json()["id"]


def ensemble_body(fragment_id: int, n: int, seed: int, dt_s: float | None = None) -> dict:
    body = {
        "fragment_id": fragment_id,
        "n": n,
        "seed": seed,
        "stop": {"horizontal_speed_m_s": 1500.0},
        "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
        "angular_speed_deg_s": {"kind": "uniform", "low": 0.0, "high": 5000.0},
    }
    if dt_s is not None:
        body["integrator"] = {"method": "rk4", "dt_s": dt_s}
    return body


def member_indices(url: str, ensemble_id: int) -> list[int]:
    from services.catalog.ensembles.models import TrajectoryMember

    with session_scope(url) as s:
        return list(
            s.scalars(
                select(TrajectoryMember.member_index)
                .where(TrajectoryMember.ensemble_id == ensemble_id)
                .order_by(TrajectoryMember.member_index)
            )
        )


def member_count(url: str, ensemble_id: int) -> int:
    from services.catalog.ensembles.models import TrajectoryMember

    with session_scope(url) as s:
        return int(
            s.scalar(
                select(func.count())
                .select_from(TrajectoryMember)
                .where(TrajectoryMember.ensemble_id == ensemble_id)
            )
        )


def member_results(url: str, ensemble_id: int) -> dict[str, np.ndarray]:
    """Distance, time, final speed and angular speed of every member, in index order."""
    from services.catalog.ensembles.models import TrajectoryMember as M

    with session_scope(url) as s:
        rows = s.execute(
            select(
                M.member_index,
                M.distance_m,
                M.time_s,
                M.final_speed_m_s,
                M.final_angular_speed_rad_s,
                M.steps,
            )
            .where(M.ensemble_id == ensemble_id)
            .order_by(M.member_index)
        ).all()
    cols = list(zip(*rows, strict=True)) if rows else [[]] * 6
    names = ("member_index", "distance_m", "time_s", "final_speed_m_s", "final_angular_speed_rad_s", "steps")
    return {k: np.asarray(v) for k, v in zip(names, cols, strict=True)}
