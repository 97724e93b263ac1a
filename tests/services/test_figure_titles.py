"""An ensemble's figures are titled with the fragment's name (issue 25, item 8: they said only
"ensemble 9"); a name with matplotlib math markup is drawn as text."""

from __future__ import annotations

import pytest

from tests.services.conftest import wait_for

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("name, mass_kg", [("rod-15mm", 0.0123), ("odd $x^$ name", 0.0124)])
def test_figures_are_titled_with_the_fragment_name(client, settings, name, mass_kg):
    from services.catalog.db import session_scope
    from services.catalog.ensembles.figures import figure_title
    from services.catalog.ensembles.models import Ensemble

    r = client.post("/fragments", json={
        "name": name, "mass_kg": mass_kg, "inertia_kg_m2": [[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]],
    })
    assert r.status_code in (200, 201), r.text
    r = client.post("/ensembles", json={
        "fragment_id": r.json()["id"],
        "aero": {"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
        "n": 3, "seed": 11, "stop": {"horizontal_speed_m_s": 2000.0},
    })
    ens = wait_for(client, r.json()["url"])
    assert ens["status"] == "done", ens
    with session_scope(settings.database_url_value) as session:
        title = figure_title(session=session, ensemble=session.get(Ensemble, ens["id"]), members=3)
    assert title == f"{name.replace('$', chr(92) + '$')}, ensemble {ens['id']} (3 members)"
    for fig in ("distance_histogram", "angular_speed_histogram"):
        png = client.get(f"/ensembles/{ens['id']}/figures/{fig}.png")
        assert png.status_code == 200 and png.content.startswith(PNG), (fig, png.text[:200])
