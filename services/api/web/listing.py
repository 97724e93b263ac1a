"""The fragment list of the page: a filtered, sorted page of fragments, each with its latest
ensemble, in one query, sortable by the fragment's numbers and by the latest ensemble's ranked
numbers (distance p50, p95, max; angular speed p95).

``services.catalog.fragments.service.list_fragments`` sorts by fragment columns only, so the
page refused ``sort=-distance_p95_m``; here the latest ensemble (the newest by id, as the page
shows it) is joined and its columns are sort keys too, missing values last in both directions.
The filters are those of ``list_fragments`` (the same conditions; tests/web/test_page.py checks
that both answer the same fragments).
"""

from __future__ import annotations

from sqlalchemy import asc, desc, func, select
from sqlalchemy.orm import Session

from services.catalog.ensembles.models import Ensemble
from services.catalog.fragments.models import Fragment, FragmentTag

#: sort key -> (the column, its label in the page's "Sort by" list)
SORTS = {
    "id": (Fragment.id, "Id"),
    "name": (Fragment.name, "Name"),
    "mass_kg": (Fragment.mass_kg, "Mass"),
    "characteristic_length_m": (Fragment.characteristic_length_m, "Length L"),
    "aspect_ratio_length_width": (Fragment.aspect_ratio_length_width, "Aspect ratio L/W"),
    "aspect_ratio_length_thickness": (Fragment.aspect_ratio_length_thickness, "Aspect ratio L/T"),
    "density_kg_m3": (Fragment.density_kg_m3, "Density"),
    "created_at": (Fragment.created_at, "Created"),
    "distance_p50_m": (Ensemble.distance_p50_m, "Distance p50 (latest ensemble)"),
    "distance_p95_m": (Ensemble.distance_p95_m, "Distance p95 (latest ensemble)"),
    "distance_max_m": (Ensemble.distance_max_m, "Distance max (latest ensemble)"),
    "final_angular_speed_p95_rad_s": (
        Ensemble.final_angular_speed_p95_rad_s,
        "Final angular speed p95 (latest ensemble)",
    ),
}


def list_with_latest_ensemble(
    *,
    session: Session,
    sort: str = "id",
    offset: int = 0,
    limit: int = 25,
    name: str | None = None,
    tag: str | None = None,
    material: str | None = None,
    mass_min_kg: float | None = None,
    mass_max_kg: float | None = None,
    length_min_m: float | None = None,
    length_max_m: float | None = None,
) -> tuple[list[tuple[Fragment, Ensemble | None]], int]:
    """One page of ``(fragment, latest ensemble or None)`` and the number of fragments that
    match; ``sort`` is a key of :data:`SORTS`, ``-`` prefix for descending (``ValueError`` if
    unknown). Ties (and fragments without the sorted value, last) go by fragment id."""
    key = sort[1:] if sort.startswith("-") else sort
    if key not in SORTS:
        raise ValueError(f"cannot sort by {sort!r}; use one of {', '.join(SORTS)}")
    cond = []
    if mass_min_kg is not None:
        cond.append(Fragment.mass_kg >= mass_min_kg)
    if mass_max_kg is not None:
        cond.append(Fragment.mass_kg <= mass_max_kg)
    if length_min_m is not None:
        cond.append(Fragment.characteristic_length_m >= length_min_m)
    if length_max_m is not None:
        cond.append(Fragment.characteristic_length_m <= length_max_m)
    if material is not None:
        cond.append(func.lower(Fragment.material) == material.lower())
    if name:
        escaped = name.lower().replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
        cond.append(func.lower(Fragment.name).like(f"%{escaped}%", escape="\\"))
    if tag is not None:
        cond.append(Fragment.id.in_(select(FragmentTag.fragment_id).where(FragmentTag.tag == tag)))
    count = session.scalar(select(func.count()).select_from(Fragment).where(*cond))
    latest = (
        select(Ensemble.fragment_id, func.max(Ensemble.id).label("ensemble_id"))
        .group_by(Ensemble.fragment_id)
        .subquery()
    )
    column = SORTS[key][0]
    order = (desc(column) if sort.startswith("-") else asc(column)).nulls_last()
    rows = session.execute(
        select(Fragment, Ensemble)
        .outerjoin(latest, latest.c.fragment_id == Fragment.id)
        .outerjoin(Ensemble, Ensemble.id == latest.c.ensemble_id)
        .where(*cond)
        .order_by(order, Fragment.id)
        .offset(offset)
        .limit(limit)
    ).all()
    return [(r[0], r[1]) for r in rows], int(count or 0)
