"""``CatalogueClient``: a typed Python client of the catalogue's REST API (httpx, sync).

Results are the API's own Pydantic models (``FragmentPublic``, ``AeroDatabasePublic``,
``EnsemblePublic``, ...), so a field added to the API reaches Python with its type and a field
removed fails loudly. Works against the embedded server (``fragcat serve`` with SQLite) and a
PostgreSQL deployment alike: it only speaks HTTP.

Retries: a request that is safe to repeat (GET, and the POSTs the server deduplicates by input
hash: creating a fragment, a coefficient table or an ensemble) is retried on connection errors,
timeouts, 503 and the 409 "a concurrent change won; retry" (which carries ``Retry-After``),
with exponential backoff and full jitter, honouring ``Retry-After``. Other requests (extend,
patch, delete, import) are sent once: repeating them could do the work twice or answer an
error for work that was done.

Example::

    from services.client import CatalogueClient

    with CatalogueClient("http://127.0.0.1:8000", api_key=KEY) as cat:
        frag = cat.create_fragment_from_mesh("frag.stl", length_unit="mm", density_kg_m3=7800)
        table = cat.wait_aero_database(cat.create_aero_database(frag.id, mach=[3, 5], step_deg=10))
        ens = cat.wait_ensemble(cat.create_ensemble(frag.id, aero_database_id=table.id, n=100,
                                                    stop={"horizontal_speed_m_s": 1000}))
        members = cat.members(ens.id)                # pandas DataFrame (records without pandas)
        png = cat.figure(ens.id, "distance_histogram")
"""

from __future__ import annotations

import io
import logging
import random
import sys
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import httpx

from services.api.aero.schemas import AeroDatabasePublic, AeroDatabasesPublic, CoefficientsPublic
from services.api.ensembles.schemas import (
    CataloguePublic,
    EnsembleCreate,
    EnsemblePublic,
    EnsemblesPublic,
    HistoryPublic,
    MemberPublic,
    MembersPublic,
)
from services.api.fragments.schemas import FragmentCreate, FragmentPublic, FragmentsPublic
from services.api.hazard.schemas import HazardStudiesPublic, HazardStudyPublic
from services.client.errors import ApiError, JobFailed, WaitTimeout

log = logging.getLogger("fragcat.client")

#: Statuses worth retrying for a repeatable request (503: database down; 502/504: a proxy's).
RETRY_STATUSES = (502, 503, 504)
#: Transport failures worth retrying for a repeatable request.
RETRY_EXCEPTIONS = (httpx.TransportError,)
FIGURE_NAMES = (
    "distance_histogram",
    "angular_speed_histogram",
    "drift_boxplots",
    "trajectories",
    "velocity_distance",
)


def ensemble_body(fragment_id: int | EnsembleCreate | dict, **fields: Any) -> dict:
    """The JSON body of ``POST /ensembles``: an :class:`EnsembleCreate` as its fields given, a
    dict as it is, or ``fragment_id`` and the tree's fields (None = not given: the default)."""
    if isinstance(fragment_id, EnsembleCreate):
        return fragment_id.model_dump(mode="json", exclude_unset=True)
    if isinstance(fragment_id, dict):
        return dict(fragment_id)
    return {"fragment_id": fragment_id, **_drop_none(fields)}


def _drop_none(d: dict) -> dict:
    return {k: v for k, v in d.items() if v is not None}


class CatalogueClient:
    """A client of one catalogue server.

    Parameters
    ----------
    base_url : the server, e.g. ``http://127.0.0.1:8000``
    api_key : sent as ``X-API-Key`` (writes need it; reads when the server requires it)
    timeout_s : per-request timeout, s (connect, read, write and pool)
    retries : how many times a repeatable request is retried (0 disables retries)
    backoff_s : first backoff, s; attempt k waits ``uniform(0, min(backoff_max_s, backoff_s * 2**k))``
      (full jitter), or ``Retry-After`` when the server sends a longer one
    backoff_max_s : cap of one backoff, s
    progress : show tqdm progress bars while waiting (default: when stderr is a terminal)
    transport : an httpx transport (tests, or ``httpx.HTTPTransport(uds=...)``)
    """

    def __init__(
        self,
        base_url: str,
        api_key: str | None = None,
        *,
        timeout_s: float = 60.0,
        retries: int = 4,
        backoff_s: float = 0.5,
        backoff_max_s: float = 10.0,
        progress: bool | None = None,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        headers = {"User-Agent": "fragcat-client/1", "Accept": "application/json"}
        if api_key:
            headers["X-API-Key"] = api_key
        self.base_url = base_url.rstrip("/")
        self.retries = int(retries)
        self.backoff_s = float(backoff_s)
        self.backoff_max_s = float(backoff_max_s)
        self.progress = sys.stderr.isatty() if progress is None else bool(progress)
        self._http = httpx.Client(
            base_url=self.base_url, headers=headers, timeout=timeout_s, transport=transport
        )
        self.attempts = 0  # requests sent, retries included (for diagnostics and tests)

    # ------------------------------------------------------------------ plumbing

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> CatalogueClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def request(self, method: str, path: str, *, idempotent: bool | None = None, **kw) -> httpx.Response:
        """Send a request; raise :class:`ApiError` (with the API's body) on an error status.

        ``idempotent`` (default: GET/HEAD only) allows retries; pass True for a POST the server
        deduplicates by input hash.
        """
        repeatable = method.upper() in ("GET", "HEAD") if idempotent is None else idempotent
        attempt = 0
        while True:
            self.attempts += 1
            try:
                response = self._http.request(method, path, **kw)
            except RETRY_EXCEPTIONS as exc:
                delay = retry_delay(self, method, path, attempt, repeatable, exc=exc)
                if delay is None:
                    raise
            else:
                delay = retry_delay(self, method, path, attempt, repeatable, response=response)
                if delay is None:
                    return checked(response)
            _rewind(kw)
            time.sleep(delay)
            attempt += 1

    def _get(self, path: str, **params) -> Any:
        return self.request("GET", path, params=_drop_none(params)).json()

    # ------------------------------------------------------------------ system

    def health(self) -> dict:
        """``GET /health`` (raises :class:`UnavailableError` when degraded, after the retries)."""
        return self._get("/health")

    def version(self) -> dict:
        return self._get("/version")

    # ------------------------------------------------------------------ fragments

    def create_fragment_from_mesh(
        self,
        mesh: str | Path | bytes,
        *,
        length_unit: str,
        density_kg_m3: float,
        name: str | None = None,
        material: str | None = None,
        tags: Sequence[str] = (),
        notes: str | None = None,
        filename: str | None = None,
        allow_implausible: bool = False,
    ) -> FragmentPublic:
        """Upload a mesh (STL/OBJ/PLY path or bytes; ``filename`` gives the format for bytes) to
        ``POST /fragments:upload``.

        The server computes the mass properties; the same mesh, unit and density again returns
        the existing fragment, so this request is retried safely. A fragment outside the plausible
        mass, size and density (a mm mesh sent as ``length_unit="m"``, a density in g/cm^3) is
        refused (:class:`ApiError` 422 naming the field) unless ``allow_implausible``.
        """
        if isinstance(mesh, bytes):
            data, fname = mesh, filename or "mesh.stl"
        else:
            path = Path(mesh)
            data, fname = path.read_bytes(), filename or path.name
        form = _drop_none(
            {
                "length_unit": length_unit,
                "density_kg_m3": repr(float(density_kg_m3)),
                "name": name,
                "material": material,
                "tags": ",".join(tags) if tags else None,
                "notes": notes,
                "allow_implausible": "true" if allow_implausible else None,
            }
        )
        r = self.request(
            "POST",
            "/fragments:upload",
            idempotent=True,
            data=form,
            files={"mesh": (fname, data, "application/octet-stream")},
        )
        return FragmentPublic.model_validate(r.json())

    def create_fragment(self, fragment: FragmentCreate | dict | None = None, **fields) -> FragmentPublic:
        """A fragment from its mass properties (SI): ``name``, ``mass_kg``, ``inertia_kg_m2`` (3x3
        about the centre of mass), optional ``center_of_mass_m``, ``characteristic_length_m``, ...;
        ``allow_implausible=True`` overrides the server's plausibility check (422 otherwise)."""
        body = (
            fragment
            if isinstance(fragment, FragmentCreate)
            else FragmentCreate(**{**(fragment or {}), **fields})
        )
        payload = body.model_dump(mode="json", exclude_none=True)
        if not payload.get("allow_implausible"):
            payload.pop("allow_implausible", None)  # the default: the body older servers know
        r = self.request("POST", "/fragments", idempotent=True, json=payload)
        return FragmentPublic.model_validate(r.json())

    create_fragment_from_mass_properties = create_fragment

    def get_fragment(self, fragment_id: int) -> FragmentPublic:
        return FragmentPublic.model_validate(self._get(f"/fragments/{int(fragment_id)}"))

    def list_fragments(self, *, offset: int = 0, limit: int = 50, **filters) -> FragmentsPublic:
        """One page of ``GET /fragments``: filters ``mass_min_kg``, ``mass_max_kg``, ``length_min_m``,
        ``length_max_m``, ``tag``, ``material``, ``name``; ``sort`` (``-`` prefix: descending)."""
        return FragmentsPublic.model_validate(self._get("/fragments", offset=offset, limit=limit, **filters))

    def iter_fragments(self, *, page_size: int = 500, **filters) -> Iterator[FragmentPublic]:
        yield from _pages(lambda o, n: self.list_fragments(offset=o, limit=n, **filters), page_size)

    def update_fragment(self, fragment_id: int, **fields) -> FragmentPublic:
        """Change ``name``, ``material``, ``tags`` or ``notes``."""
        r = self.request("PATCH", f"/fragments/{int(fragment_id)}", json=fields)
        return FragmentPublic.model_validate(r.json())

    def delete_fragment(self, fragment_id: int, *, force: bool = False) -> None:
        self.request("DELETE", f"/fragments/{int(fragment_id)}", params={"force": str(force).lower()})

    def get_mesh(self, fragment_id: int) -> bytes:
        return self.request("GET", f"/fragments/{int(fragment_id)}/mesh").content

    # ------------------------------------------------------------------ coefficient tables

    def create_aero_database(
        self,
        fragment_id: int,
        *,
        mach: Sequence[float],
        step_deg: float = 5.0,
        method: str = "newtonian",
        symmetry: str | Sequence[str] = "auto",
        options: dict | None = None,
        reference_area_m2: float | None = None,
        reference_length_m: float | None = None,
    ) -> AeroDatabasePublic:
        """Request a coefficient table (202; 200 with the existing one for a repeat)."""
        body = _drop_none(
            {
                "method": method,
                "mach": [float(m) for m in mach],
                "step_deg": float(step_deg),
                "symmetry": symmetry if isinstance(symmetry, str) else list(symmetry),
                "options": options or {},
                "reference_area_m2": reference_area_m2,
                "reference_length_m": reference_length_m,
            }
        )
        r = self.request("POST", f"/fragments/{int(fragment_id)}/aero-databases", idempotent=True, json=body)
        return AeroDatabasePublic.model_validate(r.json())

    def import_aero_database(
        self,
        fragment_id: int,
        csv: str | Path | bytes,
        *,
        mach: float | None = None,
        reference_area_m2: float | None = None,
        reference_length_m: float | None = None,
    ) -> AeroDatabasePublic:
        """Import a coefficient table CSV (the format of ``GET .../coefficients?format=csv``)."""
        data = csv if isinstance(csv, bytes) else Path(csv).read_bytes()
        form = {
            k: repr(float(v))
            for k, v in (
                ("mach", mach),
                ("reference_area_m2", reference_area_m2),
                ("reference_length_m", reference_length_m),
            )
            if v is not None
        }
        r = self.request(
            "POST",
            f"/fragments/{int(fragment_id)}/aero-databases:import",
            data=form,
            files={"file": ("table.csv", data, "text/csv")},
        )
        return AeroDatabasePublic.model_validate(r.json())

    def get_aero_database(self, fragment_id: int, aero_database_id: int) -> AeroDatabasePublic:
        return AeroDatabasePublic.model_validate(
            self._get(f"/fragments/{int(fragment_id)}/aero-databases/{int(aero_database_id)}")
        )

    def list_aero_databases(
        self, fragment_id: int, *, offset: int = 0, limit: int = 50
    ) -> AeroDatabasesPublic:
        return AeroDatabasesPublic.model_validate(
            self._get(f"/fragments/{int(fragment_id)}/aero-databases", offset=offset, limit=limit)
        )

    def get_coefficients(self, fragment_id: int, aero_database_id: int) -> CoefficientsPublic:
        """The table's arrays (409 :class:`ConflictError` until it is ready)."""
        return CoefficientsPublic.model_validate(
            self._get(f"/fragments/{int(fragment_id)}/aero-databases/{int(aero_database_id)}/coefficients")
        )

    def get_coefficients_csv(self, fragment_id: int, aero_database_id: int) -> bytes:
        path = f"/fragments/{int(fragment_id)}/aero-databases/{int(aero_database_id)}/coefficients"
        return self.request("GET", path, params={"format": "csv"}).content

    def wait_aero_database(
        self,
        table: AeroDatabasePublic,
        *,
        timeout_s: float = 600.0,
        poll_s: float = 0.5,
        progress: bool | None = None,
    ) -> AeroDatabasePublic:
        """Poll until the table is ``ready`` (returned) or ``failed`` (:class:`JobFailed`)."""
        return self._wait(
            lambda: self.get_aero_database(table.fragment_id, table.id),
            what=f"aero database {table.id} of fragment {table.fragment_id}",
            ok="ready",
            fraction=lambda t: t.progress,
            timeout_s=timeout_s,
            poll_s=poll_s,
            progress=progress,
        )

    # ------------------------------------------------------------------ ensembles

    def create_ensemble(
        self,
        fragment_id: int | EnsembleCreate | dict,
        *,
        n: int | None = None,
        stop: dict | None = None,
        aero_database_id: int | None = None,
        aero: dict | None = None,
        seed: int | None = None,
        label: str | None = None,
        **tree: Any,
    ) -> EnsemblePublic:
        """Request a Monte Carlo ensemble (202; 200 with the existing one for a repeat).

        Either give the fields, or a whole body (an :class:`EnsembleCreate` or its dict) as the
        first argument. The fields are those of the ensemble tree (``fragmodel.schema``, the names
        of a study TOML's ``[ensemble]``): ``n``, ``stop`` (e.g. ``{"horizontal_speed_m_s":
        1000}``), ``seed``, ``label``, and as keywords ``initial``, ``environment``,
        ``integrator``, ``output`` (e.g. ``{"drift_stations_m": [10, 20], "history_every": 20}``),
        ``attitude``, ``angular_speed_deg_s``, ``speed_sigma_m_s``, ``direction_cone_deg``,
        ``scale``; ``aero_database_id`` a ready table of the fragment (``aero={"kind": "table",
        "rate_damping": True}`` to damp with it), or ``aero`` an analytic model (``{"kind":
        "constant_drag", "cd": 1.2, "reference_area_m2": 3e-4}``). The server validates (a bad
        field is an :class:`InvalidError` naming its path, e.g. ``stop.speed_m_s``).
        """
        r = self.request("POST", "/ensembles", idempotent=True,
                         json=ensemble_body(fragment_id, n=n, stop=stop, aero_database_id=aero_database_id,
                                            aero=aero, seed=seed, label=label, **tree))
        return EnsemblePublic.model_validate(r.json())

    def get_ensemble(self, ensemble_id: int) -> EnsemblePublic:
        return EnsemblePublic.model_validate(self._get(f"/ensembles/{int(ensemble_id)}"))

    def list_ensembles(
        self, *, fragment_id: int | None = None, status: str | None = None, offset: int = 0, limit: int = 50
    ) -> EnsemblesPublic:
        return EnsemblesPublic.model_validate(
            self._get("/ensembles", fragment_id=fragment_id, status=status, offset=offset, limit=limit)
        )

    def iter_ensembles(self, *, page_size: int = 500, **filters) -> Iterator[EnsemblePublic]:
        yield from _pages(lambda o, n: self.list_ensembles(offset=o, limit=n, **filters), page_size)

    def extend_ensemble(self, ensemble_id: int, additional: int) -> EnsemblePublic:
        """Add members N..N+K-1 (same root seed). Not retried: a repeat would add K more."""
        r = self.request(
            "POST", f"/ensembles/{int(ensemble_id)}/extend", json={"additional": int(additional)}
        )
        return EnsemblePublic.model_validate(r.json())

    def delete_ensemble(self, ensemble_id: int) -> None:
        self.request("DELETE", f"/ensembles/{int(ensemble_id)}")

    def wait_ensemble(
        self,
        ensemble: EnsemblePublic | int,
        *,
        timeout_s: float = 3600.0,
        poll_s: float = 0.5,
        progress: bool | None = None,
    ) -> EnsemblePublic:
        """Poll until the ensemble is ``done`` (returned) or ``failed`` (:class:`JobFailed`)."""
        eid = ensemble if isinstance(ensemble, int) else ensemble.id
        return self._wait(
            lambda: self.get_ensemble(eid),
            what=f"ensemble {eid}",
            ok="done",
            fraction=lambda e: e.progress,
            timeout_s=timeout_s,
            poll_s=poll_s,
            progress=progress,
        )

    def statistics(self, ensemble_id: int) -> dict:
        """The ensemble's summary statistics (quantiles of distance, final angular speed and speed,
        stop reasons, tumbling fractions, drift per station)."""
        return self.get_ensemble(ensemble_id).summary or {}

    def members_page(self, ensemble_id: int, *, offset: int = 0, limit: int = 50, **filters) -> MembersPublic:
        """One page of members as :class:`MembersPublic` (filters ``stop_reason``, ``tumbling``,
        ``distance_min_m``, ``distance_max_m``, ``index_min``, ``index_max``, ``sort``)."""
        return MembersPublic.model_validate(
            self._get(f"/ensembles/{int(ensemble_id)}/members", offset=offset, limit=limit, **filters)
        )

    def members(self, ensemble_id: int, *, as_records: bool = False, **filters):
        """Every matching member: a pandas DataFrame (from the Parquet export) when pandas and
        pyarrow are installed, else a list of dicts (one per member, the CSV export's columns)."""
        path = f"/ensembles/{int(ensemble_id)}/members"
        if not as_records:
            try:
                import pandas  # noqa: F401
                import pyarrow.parquet as pq
            except ImportError:
                pass
            else:
                r = self.request("GET", path, params=_drop_none({**filters, "format": "parquet"}))
                return pq.read_table(io.BytesIO(r.content)).to_pandas()
        try:
            import pyarrow.parquet as pq
        except ImportError:
            import csv

            r = self.request("GET", path, params=_drop_none({**filters, "format": "csv"}))
            return [_numbers(row) for row in csv.DictReader(io.StringIO(r.text))]
        r = self.request("GET", path, params=_drop_none({**filters, "format": "parquet"}))
        return pq.read_table(io.BytesIO(r.content)).to_pylist()

    def members_file(self, ensemble_id: int, fmt: str = "parquet", **filters) -> bytes:
        """The members export as bytes (``csv`` or ``parquet``)."""
        r = self.request(
            "GET", f"/ensembles/{int(ensemble_id)}/members", params=_drop_none({**filters, "format": fmt})
        )
        return r.content

    def member(self, ensemble_id: int, member_index: int) -> MemberPublic:
        return MemberPublic.model_validate(
            self._get(f"/ensembles/{int(ensemble_id)}/members/{int(member_index)}")
        )

    def history(self, ensemble_id: int, member_index: int) -> HistoryPublic:
        """The decimated time history of one member (when ``output.history_every > 0``), whole:
        the endpoint answers pages of at most ``FRAGCAT_HISTORY_PAGE_SAMPLES`` samples, which are
        followed (``next_offset``) and joined here."""
        url = f"/ensembles/{int(ensemble_id)}/members/{int(member_index)}/history"
        page = HistoryPublic.model_validate(self._get(url))
        whole = page.model_copy(deep=True)
        while page.next_offset is not None:
            page = HistoryPublic.model_validate(self._get(url, offset=page.next_offset))
            for key in ("time_s", "position_m", "velocity_m_s", "quaternion", "omega_body_rad_s"):
                getattr(whole, key).extend(getattr(page, key))
        whole.offset, whole.next_offset = 0, None
        whole.limit = len(whole.time_s)
        return whole

    def figure(self, ensemble_id: int, name: str = "distance_histogram") -> bytes:
        """A study figure as PNG bytes (``FIGURE_NAMES``)."""
        r = self.request(
            "GET", f"/ensembles/{int(ensemble_id)}/figures/{name}.png", headers={"Accept": "image/png"}
        )
        return r.content

    # ------------------------------------------------------------------ catalogue

    def catalogue(self, *, offset: int = 0, limit: int = 50, **filters) -> CataloguePublic:
        """One page of ``GET /catalogue/summary``: each fragment with its latest ensemble's
        statistics (server-side filters ``mass_min_kg``, ``mass_max_kg``, ``distance_p95_min_m``,
        ``distance_p95_max_m``, ``tag``, ``material``; :mod:`services.api.query` adds the rest)."""
        return CataloguePublic.model_validate(
            self._get("/catalogue/summary", offset=offset, limit=limit, **filters)
        )

    def iter_catalogue(self, *, page_size: int = 1000, **filters):
        yield from _pages(lambda o, n: self.catalogue(offset=o, limit=n, **filters), page_size)

    def query(self, *, sort: str = "fragment_id", **filters) -> list[dict]:
        """The whole catalogue as flat rows (:func:`services.api.query.flatten`), filtered on any
        column of :data:`services.api.query.COLUMNS` (``length_min_m``, ``distance_p50_max_m``,
        ``tumbling_max_axis_min``, ... see ``LOCAL_FILTERS``; mass, p95 distance, tag and
        material run on the server) and sorted (``-`` prefix: descending)."""
        from services.api import query

        return query.query(self, sort=sort, **filters)

    def catalogue_figures(self, rows: list[dict], out_dir, *, range_m: float | None = None) -> dict:
        """Cross-fragment figures of :meth:`query` rows into ``out_dir`` (distance and speed at
        range against size and mass with the 1DOF trend); returns name -> path (and ``skipped``)."""
        from services.api import query

        return query.catalogue_figures(self, rows, out_dir, range_m=range_m)

    # ------------------------------------------------------------------ waiting

    # ------------------------------------------------------------------ hazard studies

    def hazard_tree(
        self, config: str | Path | dict, *, n: int | None = None, seed: int | None = None
    ) -> dict:
        """The ``POST /hazard-studies`` body of a hazard TOML file (or its dict): ``n`` and
        ``seed`` override ``[ensemble]``; a ``kind = "mesh"`` shape is uploaded as a catalogue
        fragment (its unit and density as the file says) and flown as ``kind = "catalogue"``."""
        import copy

        if isinstance(config, str | Path):
            from fragmodel.tomlfile import read_toml_file

            path = Path(config)
            tree = read_toml_file(path, "hazard study")
            base = path.parent
        else:
            tree, base = copy.deepcopy(dict(config)), Path(".")
        if n is not None or seed is not None:
            ens = dict(tree.get("ensemble") or {})
            ens.update(_drop_none({"n": n, "seed": seed}))
            tree["ensemble"] = ens
        shapes: list = tree["shapes"] if isinstance(tree.get("shapes"), list) else []
        for i, sh in enumerate(shapes):
            if isinstance(sh, dict) and sh.get("kind") == "mesh" and isinstance(sh.get("mesh"), str):
                mesh = Path(sh["mesh"]).expanduser()
                mesh = mesh if mesh.is_absolute() else base / mesh
                frag = self.create_fragment_from_mesh(
                    mesh, length_unit=str(sh.get("length_unit") or ""),
                    density_kg_m3=float(sh.get("density_kg_m3", 7800.0)), name=sh.get("name") or mesh.stem,
                )
                keep = {k: sh[k] for k in ("fraction", "name") if k in sh}
                shapes[i] = {"kind": "catalogue", "fragment_id": frag.id, "name": mesh.stem, **keep}
        return tree

    def create_hazard_study(
        self, config: str | Path | dict, *, n: int | None = None, seed: int | None = None
    ) -> HazardStudyPublic:
        """Request a hazard study (202; 200 with the existing one for a repeat): a hazard TOML
        file's path or its tree (:meth:`hazard_tree`). The server decodes it with the library's
        codec; a bad key is an :class:`InvalidError` naming its path (``source.wall_thickness_m``)."""
        tree = self.hazard_tree(config, n=n, seed=seed)
        r = self.request("POST", "/hazard-studies", idempotent=True, json=tree)
        return HazardStudyPublic.model_validate(r.json())

    def get_hazard_study(self, study_id: int) -> HazardStudyPublic:
        return HazardStudyPublic.model_validate(self._get(f"/hazard-studies/{int(study_id)}"))

    def list_hazard_studies(
        self, *, status: str | None = None, offset: int = 0, limit: int = 50
    ) -> HazardStudiesPublic:
        return HazardStudiesPublic.model_validate(
            self._get("/hazard-studies", status=status, offset=offset, limit=limit)
        )

    def extend_hazard_study(self, study_id: int, additional: int) -> HazardStudyPublic:
        """Fly members N..N+K-1 more. Not retried: a repeat would add K more."""
        r = self.request(
            "POST", f"/hazard-studies/{int(study_id)}/extend", json={"additional": int(additional)}
        )
        return HazardStudyPublic.model_validate(r.json())

    def delete_hazard_study(self, study_id: int) -> None:
        self.request("DELETE", f"/hazard-studies/{int(study_id)}")

    def wait_hazard_study(
        self,
        study: HazardStudyPublic | int,
        *,
        timeout_s: float = 3600.0,
        poll_s: float = 1.0,
        progress: bool | None = None,
    ) -> HazardStudyPublic:
        """Poll until the study is ``done`` (returned) or ``failed`` (:class:`JobFailed`)."""
        sid = study if isinstance(study, int) else study.id
        return self._wait(
            lambda: self.get_hazard_study(sid),
            what=f"hazard study {sid}",
            ok="done",
            fraction=lambda s: s.progress,
            timeout_s=timeout_s,
            poll_s=poll_s,
            progress=progress,
        )

    def hazard_summary(self, study_id: int) -> dict:
        """hazard.json of the study (``hfd_m.value``, ``hfd_m.ci95``, ``tp12.hfd_m``, ...)."""
        return self._get(f"/hazard-studies/{int(study_id)}/summary")

    def hazard_file(self, study_id: int, name: str) -> bytes:
        """One of the study's files by name (``hazard.json``, ``hazard.nc``, ``members.parquet``,
        ``crossings.parquet``, ``report.html``, ``fig_*.png``)."""
        return self.request("GET", f"/hazard-studies/{int(study_id)}/files/{name}").content

    def hazard_map(self, study_id: int):
        """hazard.nc: an ``xarray.Dataset`` (loaded into memory) when xarray is installed, else
        the netCDF bytes."""
        data = self.request("GET", f"/hazard-studies/{int(study_id)}/map.nc").content
        try:
            import xarray as xr
        except ImportError:
            return data
        with xr.open_dataset(io.BytesIO(data), engine="h5netcdf") as ds:
            return ds.load()

    def fetch_hazard_study(self, study_id: int, out_dir: str | Path) -> dict[str, Path]:
        """Write every file of the study into ``out_dir`` (the files of ``fragmodel hazard``);
        returns name -> path."""
        study = self.get_hazard_study(study_id)
        if not study.files:
            self.hazard_summary(study.id)  # the server's 409 says why (members flown so far)
            raise ApiError(409, "conflict", f"hazard study {study.id} has no files yet")
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {}
        for name in study.files:
            paths[name] = out / name
            paths[name].write_bytes(self.hazard_file(study.id, name))
        return paths

    def _wait(self, fetch, *, what, ok, fraction, timeout_s, poll_s, progress):
        show = self.progress if progress is None else progress
        bar = None
        if show:
            from tqdm import tqdm

            bar = tqdm(total=100, desc=what, unit="%", leave=False, file=sys.stderr)
        t0 = time.monotonic()
        try:
            while True:
                state = fetch()
                if bar is not None:
                    bar.n = round(100 * float(fraction(state) or 0.0))
                    bar.set_postfix_str(state.status)
                    bar.refresh()
                if state.status == ok:
                    return state
                if state.status == "failed":
                    raise JobFailed(what, state.error, state)
                if time.monotonic() - t0 > timeout_s:
                    raise WaitTimeout(what, timeout_s, state)
                time.sleep(poll_s)
        finally:
            if bar is not None:
                bar.close()


def _pages(fetch, page_size: int):
    offset = 0
    while True:
        page = fetch(offset, page_size)
        yield from page.data
        offset += len(page.data)
        if not page.data or offset >= page.count:
            return


def retry_delay(client, method: str, path: str, attempt: int, repeatable: bool, *,
                response: httpx.Response | None = None, exc: BaseException | None = None) -> float | None:
    """The wait before trying again, or None to stop: shared by the sync and async clients.

    A connection error, a 502/503/504, or a 409 with ``Retry-After`` is retried while the request
    is repeatable and ``client.retries`` allow, after ``backoff_s * 2**attempt`` (capped at
    ``backoff_max_s``) with full jitter, or the server's ``Retry-After`` if longer.
    """
    if response is not None:
        retry = response.status_code in RETRY_STATUSES or (
            response.status_code == 409 and "Retry-After" in response.headers
        )
        if not retry:
            return None
    if not repeatable or attempt >= client.retries:
        return None
    delay = random.uniform(0.0, min(client.backoff_max_s, client.backoff_s * 2**attempt))
    if response is not None:
        try:
            delay = max(delay, min(client.backoff_max_s, float(response.headers.get("Retry-After", 0))))
        except ValueError:
            pass
    why = type(exc).__name__ if exc is not None or response is None else str(response.status_code)
    log.warning("%s %s: %s; retry %d in %.2f s", method, path, why, attempt + 1, delay)
    return delay


def checked(response: httpx.Response) -> httpx.Response:
    """``response``, or :class:`ApiError` (with the API's body) for an error status."""
    if response.status_code >= 400:
        raise ApiError.from_response(response)
    return response


def _rewind(kw: dict) -> None:
    """Rewind file objects of a multipart body before a retry (bytes need nothing)."""
    for value in (kw.get("files") or {}).values():
        f = value[1] if isinstance(value, tuple) else value
        if hasattr(f, "seek"):
            f.seek(0)


def _numbers(row: dict) -> dict:
    out: dict[str, int | float | str] = {}
    for k, v in row.items():
        try:
            out[k] = int(v)
        except (TypeError, ValueError):
            try:
                out[k] = float(v)
            except (TypeError, ValueError):
                out[k] = v
    return out
