"""The catalogue's hazard ranking: one row per fragment and ready coefficient table with what a
hazard study needs and an analyst ranks by (:mod:`fragmodel.hazard.ranking`):

* the terminal speed and energy from the table's orientation-mean drag coefficient at its lowest
  Mach number (``cd_mean`` on ``reference_area_m2``; a table without subsonic Mach numbers says so
  in ``terminal_note``), and whether that energy is above the criterion;
* the range at which the fragment falls below the criterion's energy, from the members of the
  latest finished ensemble flown with that table, where one exists (median and 95th percentile
  over its members, and how many were still above the energy where their flight stopped).
"""

from __future__ import annotations

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from services.catalog.aero.models import AeroDatabase
from services.catalog.ensembles.models import Ensemble, TrajectoryMember
from services.catalog.errors import Invalid
from services.catalog.fragments.models import Fragment

#: columns a ranking can be sorted by (``-`` in front: descending)
SORTABLE = ("fragment_id", "mass_kg", "terminal_energy_j", "terminal_speed_m_s", "range_p50_m", "range_p95_m")


def _range_block(session: Session, fragment: Fragment, ensemble: Ensemble, energy_j: float) -> dict:
    from fragmodel.hazard.ranking import range_to_energy_m

    rows = session.execute(
        select(
            TrajectoryMember.scale,
            TrajectoryMember.initial_speed_m_s,
            TrajectoryMember.final_speed_m_s,
            TrajectoryMember.distance_m,
        ).where(TrajectoryMember.ensemble_id == ensemble.id)
    ).all()
    if not rows:
        return {"ensemble_id": ensemble.id, "n_members": 0}
    a = np.array(rows, dtype=float)
    r, censored = range_to_energy_m(fragment.mass_kg * a[:, 0] ** 3, a[:, 1], a[:, 2], a[:, 3], energy_j)
    return {
        "ensemble_id": ensemble.id,
        "n_members": int(len(r)),
        "range_p50_m": float(np.median(r)),
        "range_p95_m": float(np.quantile(r, 0.95)),
        "n_censored": int(np.count_nonzero(censored)),
    }


def hazard_ranking(
    *, session: Session, energy_j: float, sort: str, offset: int, limit: int
) -> tuple[list[dict], int]:
    """The ranking rows (see the module docstring), sorted by ``sort``; ``(page, count)``."""
    from fragmodel.hazard.ranking import terminal_energy_j, terminal_speed_m_s

    key = sort.lstrip("-")
    if key not in SORTABLE:
        raise Invalid(f"sort: unknown column {key!r}; one of {', '.join(SORTABLE)}", field="sort")
    pairs = session.execute(
        select(Fragment, AeroDatabase)
        .join(AeroDatabase, AeroDatabase.fragment_id == Fragment.id)
        .where(AeroDatabase.status == "ready")
        .order_by(Fragment.id, AeroDatabase.id)
    ).all()
    out = []
    for frag, db in pairs:
        row: dict = {
            "fragment_id": frag.id,
            "name": frag.name,
            "mass_kg": frag.mass_kg,
            "aero_database_id": db.id,
            "method": db.method,
            "energy_j": energy_j,
            "terminal_speed_m_s": None,
            "terminal_energy_j": None,
            "terminal_hazardous": None,
            "terminal_note": None,
            "range_p50_m": None,
            "range_p95_m": None,
            "range": None,
        }
        mach = sorted(float(m) for m in db.mach_list or [])
        if db.cd_mean and db.reference_area_m2:
            cda = float(db.cd_mean) * float(db.reference_area_m2)
            row["terminal_speed_m_s"] = float(terminal_speed_m_s(frag.mass_kg, cda))
            row["terminal_energy_j"] = float(terminal_energy_j(frag.mass_kg, cda))
            row["terminal_hazardous"] = row["terminal_energy_j"] >= energy_j
            if mach and mach[0] >= 0.8:
                row["terminal_note"] = (
                    f"drag at Mach {mach[0]:g}, the table's lowest: the subsonic drag of a "
                    "falling fragment is not in it"
                )
        ens = session.scalars(
            select(Ensemble)
            .where(Ensemble.aero_database_id == db.id, Ensemble.status == "done")
            .order_by(Ensemble.id.desc())
            .limit(1)
        ).first()
        if ens is not None:
            block = _range_block(session, frag, ens, energy_j)
            row["range"] = block
            row["range_p50_m"], row["range_p95_m"] = block.get("range_p50_m"), block.get("range_p95_m")
        out.append(row)
    missing = [r for r in out if r[key] is None]
    present = sorted(
        (r for r in out if r[key] is not None), key=lambda r: r[key], reverse=sort.startswith("-")
    )
    ranked = present + missing  # rows without the value last, whichever the direction
    return ranked[offset : offset + limit], len(ranked)
