"""The catalogue browser under ``/ui``: server-rendered Jinja2 pages on the catalogue's service
functions, with a small script (``static/app.js``) that polls the JSON API for job progress.

Pages: ``/ui`` (the fragment list: filters, sorting, pagination, each fragment's latest
ensemble), ``/ui/fragments/{id}`` (mass properties, rendered mesh, coefficient maps, every table
and ensemble with statistics, warnings, figures, progress and download links). Images:
``/ui/fragments/{id}/mesh.png``, ``/ui/fragments/{id}/aero-databases/{aid}/maps.png`` and
``/ui/ensembles/{id}/figures/{name}.png`` (the API's figure, or an image with the reason when it
cannot be drawn yet, so the page never shows a broken image). Not in the OpenAPI document.

Reads follow the API's rule: with ``FRAGCAT_REQUIRE_API_KEY_FOR_READS`` the pages need the key
too (a browser cannot send the header, so the page then answers 401 with the reason).
"""

from __future__ import annotations

import math
import threading
from pathlib import Path
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Query, Request
from fastapi.responses import HTMLResponse, Response

from services.api.aero.schemas import AeroDatabasePublic
from services.api.common import Id
from services.api.deps import BlobsDep, ReadAccess, SessionDep
from services.api.ensembles.schemas import EnsemblePublic
from services.api.fragments.schemas import FragmentPublic
from services.api.web import listing, render
from services.api.web.inputs import ensemble_inputs
from services.catalog import scenarios
from services.catalog.aero import service as aero
from services.catalog.blobs.store import BlobNotFound
from services.catalog.ensembles import creation as ensembles
from services.catalog.ensembles.figures import figure_png
from services.catalog.errors import CatalogError, Conflict
from services.catalog.fragments import service as fragments

HERE = Path(__file__).resolve().parent
router = APIRouter(prefix="/ui", include_in_schema=False)
PAGE = 25
#: columns of the list page: (sort key or None, heading)
LIST_COLUMNS = (
    ("id", "Id"),
    ("name", "Name"),
    (None, "Tags"),
    ("mass_kg", "Mass (g)"),
    ("characteristic_length_m", "Length L (mm)"),
    ("aspect_ratio_length_width", "L/W"),
    ("aspect_ratio_length_thickness", "L/T"),
    (None, "Latest ensemble"),
    ("distance_p50_m", "Distance p50 (m)"),
    ("distance_p95_m", "Distance p95 (m)"),
    ("distance_max_m", "Distance max (m)"),
    (None, "Scenario"),
)


def _templates():
    from jinja2 import Environment, FileSystemLoader, select_autoescape

    env = Environment(
        loader=FileSystemLoader(str(HERE / "templates")),
        autoescape=select_autoescape(["html"]),
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["sig"] = _sig
    return env


_ENV = None


def _render(name: str, status: int = 200, **context) -> HTMLResponse:
    global _ENV
    if _ENV is None:
        _ENV = _templates()
    return HTMLResponse(_ENV.get_template(name).render(**context), status_code=status)


def _sig(x, digits: int = 4, scale: float = 1.0) -> str:
    """A number to ``digits`` significant digits ('-' for None/NaN)."""
    if x is None:
        return "-"
    try:
        v = float(x) * scale
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return "-"
    return f"{v:.{digits}g}"


def _float_or_none(raw: str | None, name: str, errors: list[str]) -> float | None:
    if raw is None or not raw.strip():
        return None
    try:
        v = float(raw)
    except ValueError:
        errors.append(f"{name}: not a number ({raw[:30]!r})")
        return None
    if not math.isfinite(v) or v < 0:
        errors.append(f"{name}: must be a finite number of at least 0")
        return None
    return v


def _warnings(public, row) -> list:
    w = getattr(public, "warnings", None)
    if w is None:
        w = getattr(row, "warnings", None)
    return list(w or [])


@router.get("", response_class=HTMLResponse)
def fragment_list(
    request: Request,
    session: SessionDep,
    _read: ReadAccess,
    name: Annotated[str | None, Query(max_length=200)] = None,
    tag: Annotated[str | None, Query(max_length=64)] = None,
    material: Annotated[str | None, Query(max_length=100)] = None,
    mass_min_g: Annotated[str | None, Query(max_length=30)] = None,
    mass_max_g: Annotated[str | None, Query(max_length=30)] = None,
    length_min_mm: Annotated[str | None, Query(max_length=30)] = None,
    length_max_mm: Annotated[str | None, Query(max_length=30)] = None,
    sort: Annotated[str, Query(max_length=40)] = "id",
    page: Annotated[int, Query(ge=1, le=100_000)] = 1,
) -> HTMLResponse:
    errors: list[str] = []
    bounds = {
        k: _float_or_none(v, label, errors)
        for k, v, label in (
            ("mass_min_g", mass_min_g, "minimum mass"),
            ("mass_max_g", mass_max_g, "maximum mass"),
            ("length_min_mm", length_min_mm, "minimum length"),
            ("length_max_mm", length_max_mm, "maximum length"),
        )
    }
    if sort.lstrip("-") not in listing.SORTS:
        errors.append(f"sort: unknown column {sort!r}")
        sort = "id"
    filters: dict[str, Any] = {
        "name": name or None,
        "tag": tag or None,
        "material": material or None,
        "mass_min_kg": None if bounds["mass_min_g"] is None else bounds["mass_min_g"] / 1000.0,
        "mass_max_kg": None if bounds["mass_max_g"] is None else bounds["mass_max_g"] / 1000.0,
        "length_min_m": None if bounds["length_min_mm"] is None else bounds["length_min_mm"] / 1000.0,
        "length_max_m": None if bounds["length_max_mm"] is None else bounds["length_max_mm"] / 1000.0,
    }
    rows, count = listing.list_with_latest_ensemble(
        session=session, sort=sort, offset=(page - 1) * PAGE, limit=PAGE, **filters
    )
    items: list[dict[str, Any]] = [
        {
            "f": FragmentPublic.of(r),
            "e": EnsemblePublic.of(e) if e else None,
            "scenario": scenarios.describe(e.spec) if e else None,
        }
        for r, e in rows
    ]
    # the ranked numbers compare like with like only within one scenario (issue 25, item 3)
    page_scenarios = sorted({str(it["scenario"]["key"]) for it in items if it["scenario"]})
    query = {
        k: v
        for k, v in {
            "name": name,
            "tag": tag,
            "material": material,
            "mass_min_g": mass_min_g,
            "mass_max_g": mass_max_g,
            "length_min_mm": length_min_mm,
            "length_max_mm": length_max_mm,
        }.items()
        if v
    }

    def link(**over) -> str:
        q = {**query, "sort": sort, "page": page, **over}
        return "/ui?" + urlencode({k: v for k, v in q.items() if v not in (None, "")})

    headers = []
    for key, label in LIST_COLUMNS:
        if key is None:
            headers.append({"label": label, "href": None, "aria_sort": None})
            continue
        current = sort.lstrip("-") == key
        descending = current and sort.startswith("-")
        headers.append(
            {
                "label": label,
                "href": link(sort=("" if descending else "-") + key if current else key, page=1),
                "aria_sort": ("descending" if descending else "ascending") if current else None,
            }
        )
    pages = max(1, math.ceil(count / PAGE))
    from services.api.hazard.schemas import HazardStudyPublic
    from services.catalog.hazard import service as hazard

    studies, n_studies = hazard.list_studies(
        session=session, status=None, offset=0, limit=20, newest_first=True
    )
    return _render(
        "list.html",
        hazard_studies=[HazardStudyPublic.of(h) for h in studies],
        n_hazard_studies=n_studies,
        items=items,
        page_scenarios=page_scenarios,
        count=count,
        errors=errors,
        query=query,
        sort=sort,
        sortable=[(k, label) for k, (_, label) in listing.SORTS.items()],
        headers=headers,
        page=page,
        pages=pages,
        prev_href=link(page=page - 1) if page > 1 else None,
        next_href=link(page=page + 1) if page < pages else None,
    )


@router.get("/hazard-studies/{study_id}", response_class=HTMLResponse)
def hazard_page(study_id: Id, session: SessionDep, _read: ReadAccess) -> HTMLResponse:
    """A hazard study: status, the polar map and the other figures, the distances with their
    intervals beside TP-12's and the policy distance, the warnings, the downloads."""
    from services.api.hazard.schemas import HazardStudyPublic
    from services.catalog.hazard import service as hazard

    try:
        row = hazard.get_study(session=session, study_id=study_id)
    except CatalogError as exc:
        return _render("error.html", status=404, title="Hazard study not found", message=exc.message)
    pub = HazardStudyPublic.of(row)
    summary = row.summary or None
    rows: list[tuple] = []
    baselines: list[tuple] = []
    by_sector: list = []
    if summary:
        fh = summary.get("furthest_hazardous_m") or {}
        rows = [
            ("hazardous fragment distance (HFD, in flight)", summary.get("hfd_m")),
            (f"range where P(hit) falls to {summary['config']['criteria']['p_hit']:g}",
             summary.get("p_hit_range_m")),
            ("furthest hazardous fragment (crossing)", fh.get("crossing_m")),
            ("furthest hazardous fragment (landing)", fh.get("landing_m")),
        ]
        tp12, policy = summary.get("tp12") or {}, summary.get("policy") or {}
        baselines = [
            ("TP-12 closed form (Zaker 1975)", tp12.get("hfd_m"), tp12.get("note") or tp12.get("branch")),
            ("policy: DoD / 14 CFR 420 default", policy.get("hfd_m"),
             policy.get("note") or policy.get("formula")),
        ]
        by_sector = (summary.get("hfd_m") or {}).get("by_sector") or []
    return _render(
        "hazard.html",
        s=pub,
        summary=summary,
        src=(summary or {}).get("source") or {},
        rows=rows,
        baselines=baselines,
        by_sector=by_sector,
    )


@router.get("/fragments/{fragment_id}", response_class=HTMLResponse)
def fragment_page(fragment_id: Id, session: SessionDep, _read: ReadAccess) -> HTMLResponse:
    try:
        row = fragments.get_fragment(session=session, fragment_id=fragment_id)
    except CatalogError as exc:
        return _render("error.html", status=404, title="Fragment not found", message=exc.message)
    frag = FragmentPublic.of(row)
    tables, _ = aero.list_databases(session=session, fragment_id=fragment_id, offset=0, limit=200)
    ens_rows, _ = ensembles.list_ensembles(
        session=session, fragment_id=fragment_id, status=None, offset=0, limit=200
    )
    table_items = []
    for t in tables:
        table_pub = AeroDatabasePublic.of(t)
        table_items.append({"t": table_pub, "warnings": _warnings(table_pub, t)})
    ens_items = []
    for e in ens_rows:
        pub = EnsemblePublic.of(e)
        output = (pub.spec or {}).get("output") or {}  # the v2 ensemble tree's output section
        figures = ["distance_histogram", "angular_speed_histogram"]
        if output.get("drift_stations_m"):
            figures.append("drift_boxplots")
        if output.get("history_every"):
            figures += ["trajectories", "velocity_distance"]
        ens_items.append(
            {
                "e": pub,
                "inputs": ensemble_inputs(
                    pub.spec, n_requested=pub.n_requested, aero_database_id=pub.aero_database_id
                ),
                "warnings": _warnings(pub, e),
                "figures": figures if pub.n_done else [],
                "drift": (pub.summary or {}).get("lateral_drift") or [],
                "tumbling": (pub.summary or {}).get("tumbling"),
                "stop_reasons": (pub.summary or {}).get("stop_reasons") or {},
            }
        )
    return _render("fragment.html", f=frag, tables=table_items, ensembles=ens_items)


def _png(data: bytes, etag: str | None = None) -> Response:
    headers = {"Cache-Control": "no-cache"}
    if etag:
        headers["ETag"] = f'"{etag}"'
    return Response(data, media_type="image/png", headers=headers)


#: One mesh drawing at a time in this process: a page of several big meshes, or many requests
#: for one uncached image, queue here instead of each holding its own copy of the mesh.
_MESH_RENDER = threading.Lock()


def _cached(blobs, key: str) -> bytes | None:
    try:
        return blobs.backend.get(key) if blobs.backend.exists(key) else None
    except BlobNotFound:  # removed between the two calls
        return None


@router.get("/fragments/{fragment_id}/mesh.png")
def mesh_image(
    fragment_id: Id, request: Request, session: SessionDep, blobs: BlobsDep, _read: ReadAccess
) -> Response:
    """The three views of the fragment's mesh, drawn once and kept in the blob store under a key
    derived from what the image shows (:func:`render.mesh_cache_key`; no ``blobs`` row: it is a
    cache, not catalogue data); later requests read it back (or answer 304 to its ETag)."""
    row = fragments.get_fragment(session=session, fragment_id=fragment_id)
    if not row.mesh_sha256:
        return _png(render.unavailable_png("this fragment was given by its mass properties (no mesh)"))
    if row.mesh_length_unit is None:
        return _png(render.unavailable_png("this fragment's mesh has no recorded length unit"))
    filename = row.mesh_filename or "mesh.stl"
    key = render.mesh_cache_key(
        mesh_sha256=row.mesh_sha256, title=row.name, length_unit=row.mesh_length_unit, filename=filename
    )
    if request.headers.get("if-none-match") == f'"{key}"':
        return Response(status_code=304, headers={"ETag": f'"{key}"', "Cache-Control": "no-cache"})
    png = _cached(blobs, key)
    if png is None:
        with _MESH_RENDER:
            png = _cached(blobs, key)  # drawn by the request this one waited for
            if png is None:
                png = _draw_mesh(blobs, row.mesh_sha256, filename, row.mesh_length_unit, row.name)
                blobs.backend.put(key, png)
    return _png(png, key)


def _draw_mesh(blobs, mesh_sha256: str, filename: str, length_unit: str, name: str) -> bytes:
    mesh = fragments.load_mesh_bytes(blobs.get(mesh_sha256), filename, length_unit).mesh
    n, most = len(mesh.faces), render.MAX_DRAWN_FACES
    drawn = "" if n <= most else f", drawn with at most {most}"
    return render.mesh_png(mesh.vertices, mesh.faces, f"{name} ({n} faces{drawn})")


@router.get("/fragments/{fragment_id}/aero-databases/{aero_database_id}/maps.png")
def coefficient_maps(
    fragment_id: Id,
    aero_database_id: Id,
    session: SessionDep,
    blobs: BlobsDep,
    _read: ReadAccess,
    mach_index: Annotated[int, Query(ge=0, le=49)] = 0,
) -> Response:
    from fragmodel.aero import COEFFICIENT_NAMES

    row = aero.get_database(session=session, fragment_id=fragment_id, aero_database_id=aero_database_id)
    try:
        table = aero.load_table(blobs=blobs, row=row)
    except Conflict as exc:
        return _png(render.unavailable_png(exc.message))
    if mach_index >= table.mach.size:
        return _png(render.unavailable_png(f"the table has {table.mach.size} Mach numbers"))
    png = render.coefficient_maps_png(
        table.alpha_deg,
        table.beta_deg,
        table.coefficients[mach_index],
        list(COEFFICIENT_NAMES),
        float(table.mach[mach_index]),
        f"table {row.id}: body-axis coefficients at Mach {float(table.mach[mach_index]):g}",
    )
    return _png(png)


@router.get("/ensembles/{ensemble_id}/figures/{name}.png")
def ensemble_figure(
    ensemble_id: Id, name: str, session: SessionDep, blobs: BlobsDep, _read: ReadAccess
) -> Response:
    row = ensembles.get_ensemble(session=session, ensemble_id=ensemble_id)
    try:
        png = figure_png(session=session, blobs=blobs, ensemble=row, name=name)
    except Conflict as exc:
        return _png(render.unavailable_png(exc.message))
    return _png(png)
