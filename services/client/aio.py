"""``AsyncCatalogueClient``: the asyncio twin of :class:`services.client.CatalogueClient` for the
calls a script runs many of at once (create, poll, read), on ``httpx.AsyncClient``.

Same results (the API's Pydantic models), same errors (:class:`ApiError` with the API's body) and
the same retry policy (only GETs and the POSTs the server deduplicates by input hash; backoff with
full jitter, at least ``Retry-After``). It covers fragments, tables, ensembles, members pages,
figures and the catalogue; exports, imports, histories and extension are in the sync client.

    async with AsyncCatalogueClient(URL, KEY) as cat:
        ensembles = await asyncio.gather(*(cat.create_ensemble(body) for body in bodies))
        done = await asyncio.gather(*(cat.wait_ensemble(e) for e in ensembles))
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Sequence
from pathlib import Path

import httpx

from services.api.aero.schemas import AeroDatabasePublic
from services.api.ensembles.schemas import CataloguePublic, EnsembleCreate, EnsemblePublic, MembersPublic
from services.api.fragments.schemas import FragmentCreate, FragmentPublic, FragmentsPublic
from services.client.client import RETRY_EXCEPTIONS, _drop_none, _rewind, checked, ensemble_body, retry_delay
from services.client.errors import JobFailed, WaitTimeout

log = logging.getLogger("fragcat.client")


class AsyncCatalogueClient:
    """Parameters as :class:`services.client.CatalogueClient` (no progress bars)."""

    def __init__(
        self,
        base_url: str,
        api_key: str | None = None,
        *,
        timeout_s: float = 60.0,
        retries: int = 4,
        backoff_s: float = 0.5,
        backoff_max_s: float = 10.0,
        transport: httpx.AsyncBaseTransport | None = None,
    ) -> None:
        headers = {"User-Agent": "fragcat-client/1", "Accept": "application/json"}
        if api_key:
            headers["X-API-Key"] = api_key
        self.base_url = base_url.rstrip("/")
        self.retries, self.backoff_s, self.backoff_max_s = (
            int(retries),
            float(backoff_s),
            float(backoff_max_s),
        )
        self._http = httpx.AsyncClient(
            base_url=self.base_url, headers=headers, timeout=timeout_s, transport=transport
        )
        self.attempts = 0

    async def aclose(self) -> None:
        await self._http.aclose()

    async def __aenter__(self) -> AsyncCatalogueClient:
        return self

    async def __aexit__(self, *exc) -> None:
        await self.aclose()

    async def request(
        self, method: str, path: str, *, idempotent: bool | None = None, **kw
    ) -> httpx.Response:
        repeatable = method.upper() in ("GET", "HEAD") if idempotent is None else idempotent
        attempt = 0
        while True:
            self.attempts += 1
            try:
                response = await self._http.request(method, path, **kw)
            except RETRY_EXCEPTIONS as exc:
                delay = retry_delay(self, method, path, attempt, repeatable, exc=exc)
                if delay is None:
                    raise
            else:
                delay = retry_delay(self, method, path, attempt, repeatable, response=response)
                if delay is None:
                    return checked(response)
            _rewind(kw)
            await asyncio.sleep(delay)
            attempt += 1

    async def _get(self, path: str, **params):
        return (await self.request("GET", path, params=_drop_none(params))).json()

    async def health(self) -> dict:
        return await self._get("/health")

    async def create_fragment(
        self, fragment: FragmentCreate | dict | None = None, **fields
    ) -> FragmentPublic:
        body = (
            fragment
            if isinstance(fragment, FragmentCreate)
            else FragmentCreate(**{**(fragment or {}), **fields})
        )
        r = await self.request(
            "POST", "/fragments", idempotent=True, json=body.model_dump(mode="json", exclude_none=True)
        )
        return FragmentPublic.model_validate(r.json())

    async def create_fragment_from_mesh(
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
        """As :meth:`services.client.CatalogueClient.create_fragment_from_mesh`: ``POST
        /fragments:upload``; an implausible fragment is refused (422) unless ``allow_implausible``."""
        data = mesh if isinstance(mesh, bytes) else Path(mesh).read_bytes()
        fname = filename or ("mesh.stl" if isinstance(mesh, bytes) else Path(mesh).name)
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
        r = await self.request(
            "POST",
            "/fragments:upload",
            idempotent=True,
            data=form,
            files={"mesh": (fname, data, "application/octet-stream")},
        )
        return FragmentPublic.model_validate(r.json())

    async def get_fragment(self, fragment_id: int) -> FragmentPublic:
        return FragmentPublic.model_validate(await self._get(f"/fragments/{int(fragment_id)}"))

    async def list_fragments(self, *, offset: int = 0, limit: int = 50, **filters) -> FragmentsPublic:
        return FragmentsPublic.model_validate(
            await self._get("/fragments", offset=offset, limit=limit, **filters)
        )

    async def create_aero_database(
        self,
        fragment_id: int,
        *,
        mach: Sequence[float],
        step_deg: float = 5.0,
        method: str = "newtonian",
        **more,
    ) -> AeroDatabasePublic:
        body = _drop_none(
            {"method": method, "mach": [float(m) for m in mach], "step_deg": float(step_deg), **more}
        )
        r = await self.request(
            "POST", f"/fragments/{int(fragment_id)}/aero-databases", idempotent=True, json=body
        )
        return AeroDatabasePublic.model_validate(r.json())

    async def get_aero_database(self, fragment_id: int, aero_database_id: int) -> AeroDatabasePublic:
        return AeroDatabasePublic.model_validate(
            await self._get(f"/fragments/{int(fragment_id)}/aero-databases/{int(aero_database_id)}")
        )

    async def wait_aero_database(self, table: AeroDatabasePublic, *, timeout_s=600.0, poll_s=0.5):
        return await self._wait(
            lambda: self.get_aero_database(table.fragment_id, table.id),
            f"aero database {table.id}",
            "ready",
            timeout_s,
            poll_s,
        )

    async def create_ensemble(self, body: EnsembleCreate | dict | None = None, **fields) -> EnsemblePublic:
        """From an :class:`EnsembleCreate`, its dict, or its fields as keywords (the ensemble
        tree's names, as :meth:`CatalogueClient.create_ensemble`; keywords override the dict)."""
        if isinstance(body, EnsembleCreate):
            json_body = ensemble_body(body)
        else:
            json_body = {**(body or {}), **_drop_none(fields)}
        r = await self.request("POST", "/ensembles", idempotent=True, json=json_body)
        return EnsemblePublic.model_validate(r.json())

    async def get_ensemble(self, ensemble_id: int) -> EnsemblePublic:
        return EnsemblePublic.model_validate(await self._get(f"/ensembles/{int(ensemble_id)}"))

    async def wait_ensemble(self, ensemble: EnsemblePublic | int, *, timeout_s=3600.0, poll_s=0.5):
        eid = ensemble if isinstance(ensemble, int) else ensemble.id
        return await self._wait(lambda: self.get_ensemble(eid), f"ensemble {eid}", "done", timeout_s, poll_s)

    async def members_page(
        self, ensemble_id: int, *, offset: int = 0, limit: int = 50, **filters
    ) -> MembersPublic:
        return MembersPublic.model_validate(
            await self._get(f"/ensembles/{int(ensemble_id)}/members", offset=offset, limit=limit, **filters)
        )

    async def figure(self, ensemble_id: int, name: str = "distance_histogram") -> bytes:
        r = await self.request("GET", f"/ensembles/{int(ensemble_id)}/figures/{name}.png")
        return r.content

    async def catalogue(self, *, offset: int = 0, limit: int = 50, **filters) -> CataloguePublic:
        return CataloguePublic.model_validate(
            await self._get("/catalogue/summary", offset=offset, limit=limit, **filters)
        )

    async def _wait(self, fetch, what: str, ok: str, timeout_s: float, poll_s: float):
        t0 = time.monotonic()
        while True:
            state = await fetch()
            if state.status == ok:
                return state
            if state.status == "failed":
                raise JobFailed(what, state.error, state)
            if time.monotonic() - t0 > timeout_s:
                raise WaitTimeout(what, timeout_s, state)
            await asyncio.sleep(poll_s)
