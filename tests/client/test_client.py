"""``services.client.CatalogueClient`` against the real servers (embedded SQLite ``fragcat serve``
and the app on PostgreSQL, both over HTTP): the whole workflow, typed results, deduplicated
resubmission, errors carrying the API's body, and the retry policy."""

from __future__ import annotations

import time

import httpx
import pytest

from services.api import query
from services.api.ensembles.schemas import EnsemblePublic
from services.api.fragments.schemas import FragmentPublic
from services.client import (
    AuthError,
    CatalogueClient,
    InvalidError,
    NotFoundError,
    UnavailableError,
)
from tests.client.embedded import REPO, EmbeddedServer, free_port

MESHES = REPO / "examples" / "manifest" / "meshes"
PNG = b"\x89PNG\r\n\x1a\n"


def test_workflow_typed_and_deduplicated(catalogue):
    tag = f"wf-{catalogue.kind}-{time.monotonic_ns()}"
    with CatalogueClient(catalogue.url, catalogue.key, progress=False, timeout_s=60) as cat:
        frag = cat.create_fragment_from_mesh(
            MESHES / "chunky-15mm.stl", length_unit="mm", density_kg_m3=7850, name="c15", tags=[tag]
        )
        assert isinstance(frag, FragmentPublic) and frag.source == "mesh" and tag in frag.tags
        again = cat.create_fragment_from_mesh(
            (MESHES / "chunky-15mm.stl").read_bytes(), filename="x.stl", length_unit="mm", density_kg_m3=7850
        )
        assert again.id == frag.id, "the same mesh, unit and density is the same fragment"
        light = cat.create_fragment(
            name="by-mass", mass_kg=0.01, inertia_kg_m2=[[1e-6, 0, 0], [0, 2e-6, 0], [0, 0, 3e-6]], tags=[tag]
        )
        assert light.source == "mass_properties" and light.mass_kg == pytest.approx(0.01, rel=1e-12)
        listed = cat.list_fragments(tag=tag, sort="-mass_kg")
        assert [f.id for f in listed.data] == sorted(
            [frag.id, light.id], key=lambda i: -cat.get_fragment(i).mass_kg
        )

        table = cat.create_aero_database(frag.id, mach=[3.0], step_deg=30)
        table = cat.wait_aero_database(table, timeout_s=120)
        assert table.status == "ready" and table.cd_mean > 0
        assert cat.create_aero_database(frag.id, mach=[3.0], step_deg=30).id == table.id
        coeff = cat.get_coefficients(frag.id, table.id)
        assert len(coeff.alpha_deg) == table.n_alpha and coeff.columns[0] == "Cx"
        csv = cat.get_coefficients_csv(frag.id, table.id)
        assert csv.startswith(b"# format = fragmodel coefficient table csv"), csv[:80]

        ens = cat.create_ensemble(
            frag.id,
            aero_database_id=table.id,
            n=8,
            seed=5,
            stop={"horizontal_speed_m_s": 1500.0},
            output={"drift_stations_m": [5.0], "history_every": 40},
        )
        assert isinstance(ens, EnsemblePublic) and ens.n_requested == 8
        assert ens.spec["output"] == {"drift_stations_m": [5.0], "history_every": 40}
        ens = cat.wait_ensemble(ens, timeout_s=180)
        assert ens.status == "done" and ens.n_done == 8
        stats = cat.statistics(ens.id)
        assert stats["n"] == 8 and stats["distance_m"]["p05"] <= stats["distance_m"]["median"]
        df = cat.members(ens.id)
        assert len(df) == 8 and list(df["member_index"]) == list(range(8))
        assert float(df["distance_m"].median()) == pytest.approx(stats["distance_m"]["median"], rel=1e-12)
        records = cat.members(ens.id, as_records=True)
        assert [r["member_index"] for r in records] == list(range(8))
        far = cat.members_page(ens.id, sort="-distance_m", limit=3)
        assert far.count == 8 and far.data[0].distance_m == max(r["distance_m"] for r in records)
        hist = cat.history(ens.id, 0)
        assert len(hist.time_s) >= 2 and hist.time_s[0] == 0.0
        # the server pages histories (7 samples here); the client joins the pages, whole and in order
        raw = httpx.get(f"{catalogue.url}/ensembles/{ens.id}/members/0/history").json()
        assert raw["limit"] == 7 and raw["count"] > 7 and raw["next_offset"] == 7, raw["count"]
        assert len(hist.time_s) == len(hist.position_m) == raw["count"] and hist.next_offset is None
        assert hist.time_s[:7] == raw["time_s"] and hist.time_s == sorted(set(hist.time_s))
        assert cat.member(ens.id, 3).member_index == 3
        assert cat.figure(ens.id, "distance_histogram").startswith(PNG)

        first = {r["member_index"]: r["distance_m"] for r in records}
        grown = cat.wait_ensemble(cat.extend_ensemble(ens.id, 4), timeout_s=180)
        assert grown.n_done == 12 and grown.n_requested == 12
        after = {r["member_index"]: r["distance_m"] for r in cat.members(ens.id, as_records=True)}
        assert {i: after[i] for i in first} == first, "extending leaves the first members untouched"
        repeat = {
            "fragment_id": frag.id,
            "aero_database_id": table.id,
            "n": 8,
            "seed": 5,
            "stop": {"horizontal_speed_m_s": 1500.0},
            "output": {"drift_stations_m": [5.0], "history_every": 40},
        }
        assert cat.create_ensemble(repeat).id == ens.id, "the same request is the same ensemble"
        v1 = {**{k: v for k, v in repeat.items() if k != "output"}, "options": repeat["output"]}
        assert cat.create_ensemble(v1).id == ens.id, "the deprecated v1 body is still the same request"

        rows = cat.query(tag=tag, sort="-mass_kg")
        assert [r["fragment_id"] for r in rows] == [f.id for f in listed.data]
        mine = [r for r in rows if r["fragment_id"] == frag.id][0]
        assert mine["ensemble_id"] == ens.id and mine["distance_p50_m"] == pytest.approx(grown.distance_p50_m)
        assert query.query(cat, tag=tag, length_min_m=0.001) == [mine], (
            "a length filter drops the mesh-less one"
        )


def test_errors_carry_the_api_body(catalogue):
    with CatalogueClient(catalogue.url, catalogue.key, progress=False) as cat:
        with pytest.raises(NotFoundError) as nf:
            cat.get_fragment(2**31 - 2)
        assert nf.value.status == 404 and nf.value.code == "not_found" and "not found" in nf.value.message
        with pytest.raises(InvalidError) as bad:
            cat.create_fragment_from_mesh(MESHES / "rod-15mm.stl", length_unit="furlong", density_kg_m3=7850)
        assert bad.value.status == 422 and bad.value.field == "length_unit", bad.value.body
        with pytest.raises(InvalidError) as bad_n:
            cat.create_ensemble(1, aero={"kind": "none"}, n=0, stop={"time_s": 1.0})
        assert bad_n.value.status == 422 and "n" in bad_n.value.message
    with CatalogueClient(catalogue.url, None, progress=False) as anon:
        with pytest.raises(AuthError) as auth:
            anon.create_fragment(name="x", mass_kg=1.0, inertia_kg_m2=[[1, 0, 0], [0, 1, 0], [0, 0, 1]])
        assert auth.value.status == 401 and "X-API-Key" in auth.value.message


def test_connection_errors_retried_for_reads_until_the_server_is_up(tmp_path):
    srv = EmbeddedServer(tmp_path)
    try:
        with CatalogueClient(srv.url, progress=False, retries=12, backoff_s=0.3, backoff_max_s=2.0) as cat:
            srv.start(wait=False)  # the server is still importing when the first request goes out
            assert cat.health()["status"] == "ok"
            assert cat.attempts > 1, "the first attempt should have met a closed port"
    finally:
        srv.stop()


def test_only_idempotent_requests_are_retried():
    dead = f"http://127.0.0.1:{free_port()}"
    with CatalogueClient(dead, "k", progress=False, retries=2, backoff_s=0.01) as cat:
        with pytest.raises(httpx.ConnectError):
            cat.get_ensemble(1)
        assert cat.attempts == 3, "a GET is retried"
        cat.attempts = 0
        with pytest.raises(httpx.ConnectError):
            cat.extend_ensemble(1, 5)
        assert cat.attempts == 1, "extend is not idempotent: sent once"
        cat.attempts = 0
        with pytest.raises(httpx.ConnectError):
            cat.create_ensemble(1, aero={"kind": "none"}, n=3, stop={"time_s": 1.0})
        assert cat.attempts == 3, "a create is deduplicated by input hash: retried"


def test_503_is_retried_with_retry_after_then_raised():
    """The backoff policy on 503 (a transport that answers like the server's database-down
    handler; the real servers cannot be made to lose their database here)."""
    calls = []
    body = {"error": {"code": "database_unavailable", "message": "the catalogue database is unavailable"}}

    def handler(request):
        calls.append(time.monotonic())
        if len(calls) < 3:
            return httpx.Response(503, json=body, headers={"Retry-After": "0.2"})
        return httpx.Response(200, json={"status": "ok"})

    with CatalogueClient(
        "http://t", progress=False, retries=4, backoff_s=0.01, transport=httpx.MockTransport(handler)
    ) as cat:
        assert cat.health() == {"status": "ok"} and len(calls) == 3
        assert calls[1] - calls[0] >= 0.19, "Retry-After is honoured"
    calls.clear()
    with CatalogueClient(
        "http://t",
        progress=False,
        retries=1,
        backoff_s=0.01,
        transport=httpx.MockTransport(lambda r: httpx.Response(503, json=body)),
    ) as cat:
        with pytest.raises(UnavailableError) as down:
            cat.health()
        assert down.value.code == "database_unavailable" and cat.attempts == 2


def test_one_dof_inputs_match_the_closed_form_flight(catalogue):
    """The cross-fragment figures' 1DOF model against an exact result: with a constant drag
    coefficient, no gravity and a speed stop, every member flies r = (m/b) ln(v0/v_stop)
    (report eq. C.8) whatever its attitude; ``query.one_dof_inputs`` must give that b/m."""
    import math

    m, cd, area, v0, vs = 0.03, 1.1, 3e-4, 2500.0, 1200.0
    rho = 101325.0 / (287.097 * 298.0)  # the default constant atmosphere
    with CatalogueClient(catalogue.url, catalogue.key, progress=False) as cat:
        frag = cat.create_fragment(
            name="1dof",
            mass_kg=m,
            inertia_kg_m2=[[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]],
            characteristic_length_m=0.02,
            tags=[f"onedof-{catalogue.kind}"],
        )
        ens = cat.wait_ensemble(
            cat.create_ensemble(
                frag.id,
                aero={"kind": "constant_drag", "cd": cd, "reference_area_m2": area},
                n=3,
                seed=1,
                stop={"horizontal_speed_m_s": vs},
            ),
            timeout_s=120,
        )
        row = query.query(cat, tag=f"onedof-{catalogue.kind}")[0]
        info = query.one_dof_inputs(cat, row)
    b_over_m = 0.5 * rho * cd * area / m
    assert info["b_over_m"] == pytest.approx(b_over_m, rel=1e-12) and info["v_stop_m_s"] == vs
    exact = math.log(v0 / vs) / b_over_m
    # RK4 at 1e-5 s with the stop located by the event search: far below 1e-6 relative
    assert ens.distance_p05_m == pytest.approx(exact, rel=1e-6), (ens.distance_p05_m, exact)
    assert ens.distance_max_m == pytest.approx(exact, rel=1e-6), "attitude cannot matter for constant drag"


def test_async_client_runs_ensembles_concurrently(embedded):
    import asyncio

    from services.client import AsyncCatalogueClient

    async def main():
        async with AsyncCatalogueClient(embedded.url, embedded.key) as cat:
            frag = await cat.create_fragment(
                name="async", mass_kg=0.025, inertia_kg_m2=[[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]]
            )
            aero = {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4}
            created = await asyncio.gather(
                *(
                    cat.create_ensemble(
                        fragment_id=frag.id, aero=aero, n=3, seed=s, stop={"horizontal_speed_m_s": 1800.0}
                    )
                    for s in range(3)
                )
            )
            again = await cat.create_ensemble(
                fragment_id=frag.id, aero=aero, n=3, seed=0, stop={"horizontal_speed_m_s": 1800.0}
            )
            done = await asyncio.gather(*(cat.wait_ensemble(e, timeout_s=120) for e in created))
            page = await cat.members_page(done[0].id, sort="-distance_m")
            png = await cat.figure(done[0].id)
            with pytest.raises(NotFoundError):
                await cat.get_fragment(2**31 - 3)
            return created, again, done, page, png

    created, again, done, page, png = asyncio.run(main())
    assert len({e.id for e in created}) == 3 and again.id == created[0].id
    assert all(e.status == "done" and e.n_done == 3 for e in done)
    assert page.count == 3 and page.data[0].distance_m >= page.data[-1].distance_m
    assert png.startswith(PNG)


def test_async_client_uploads_to_the_upload_operation_with_the_override(embedded):
    """The async client's upload goes to POST /fragments:upload, is refused for a unit slip (the
    mm example sent as metres) and passes with allow_implausible (issue 25, items 1 and 6)."""
    import asyncio

    from fragmodel.geometry import example_fragment_path
    from services.client import AsyncCatalogueClient

    async def main():
        async with AsyncCatalogueClient(embedded.url, embedded.key) as cat:
            with pytest.raises(InvalidError) as refused:
                await cat.create_fragment_from_mesh(
                    example_fragment_path(), length_unit="m", density_kg_m3=7800
                )
            big = await cat.create_fragment_from_mesh(
                example_fragment_path(), length_unit="m", density_kg_m3=7800, allow_implausible=True,
                name="async-44m",
            )
            return refused.value, big

    refused, big = asyncio.run(main())
    assert refused.status == 422 and "look like mm" in str(refused), str(refused)
    assert big.mass_kg == pytest.approx(4.5e7, rel=1e-3) and big.name == "async-44m"
