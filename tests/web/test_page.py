"""The fragment list and fragment page through the app (no browser; issue 25, item 8): the list
sorts by the latest ensemble's ranked numbers (p95 distance was refused), with the same filters
as ``GET /fragments``; an ensemble's block shows its inputs."""

from __future__ import annotations

import re

import pytest

from tests.services.conftest import wait_for

DRAG = {"kind": "constant_drag", "reference_area_m2": 3e-4}


@pytest.fixture(scope="module")
def ranked(client):
    """Three fragments tagged ``rank25`` whose latest ensembles fly different distances, one
    without any ensemble."""
    made = {}
    cases = (("rank-near", 3.0), ("rank-far", 0.3), ("rank-mid", 1.0), ("rank-none", None))
    for k, (name, cd) in enumerate(cases):
        r = client.post("/fragments", json={
            "name": name, "mass_kg": 0.0301 + 0.001 * k, "tags": ["rank25"],
            "inertia_kg_m2": [[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]],
        })
        assert r.status_code in (200, 201), r.text
        made[name] = {"fragment": r.json()}
        if cd is None:
            continue
        r = client.post("/ensembles", json={
            "fragment_id": r.json()["id"], "aero": {**DRAG, "cd": cd}, "n": 6, "seed": 2,
            "stop": {"horizontal_speed_m_s": 1200.0}, "speed_sigma_m_s": 25.0,
            "environment": {"gravity": True, "atmosphere": "standard", "start_altitude_m": 1000.0},
        })
        assert r.status_code in (200, 202), r.text
        made[name]["ensemble"] = wait_for(client, r.json()["url"])
        assert made[name]["ensemble"]["status"] == "done"
    return made


def _names(html: str) -> list[str]:
    results = html.split('id="results-heading"', 1)[1].split("</table>", 1)[0]
    return re.findall(r'<th scope="row"><a href="/ui/fragments/\d+">([^<]+)</a></th>', results)


@pytest.mark.parametrize("key", ["distance_p95_m", "distance_p50_m", "distance_max_m"])
def test_the_list_sorts_by_the_latest_ensembles_distances(anon, ranked, key):
    by = {n: v["ensemble"][key] for n, v in ranked.items() if "ensemble" in v}
    assert len(set(by.values())) == 3, by
    for sort, reverse in ((f"-{key}", True), (key, False)):
        r = anon.get("/ui", params={"tag": "rank25", "sort": sort})
        assert r.status_code == 200, r.text[:300]
        assert "unknown column" not in r.text, f"the page refused sort={sort}"
        expected = sorted(by, key=lambda n: by[n], reverse=reverse) + ["rank-none"]  # missing: last
        assert _names(r.text) == expected, (sort, _names(r.text), by)
        assert re.search(rf'<option value="{re.escape(sort)}" selected>', r.text), "the choice is kept"


def test_the_p95_column_heading_sorts_and_says_so(anon, ranked):
    html = anon.get("/ui", params={"tag": "rank25", "sort": "-distance_p95_m"}).text
    heading = re.search(r'<th scope="col" aria-sort="descending">\s*<a href="([^"]+)">Distance p95', html)
    assert heading, "the p95 heading is the sorted one"
    assert "sort=distance_p95_m" in heading.group(1).replace("&amp;", "&"), "its link reverses the order"


def test_the_page_filters_are_those_of_the_api(anon, ranked):
    """The page's own query keeps the API's filters (name, tag, mass range)."""
    for params in ({"tag": "rank25"}, {"name": "RANK-"}, {"tag": "rank25", "mass_min_g": "31.5"},
                   {"name": "rank_"}, {"tag": "rank25", "mass_max_g": "32.5"}):
        api = {k.replace("_g", "_kg"): float(v) / 1000 if k.endswith("_g") else v for k, v in params.items()}
        want = sorted(f["name"] for f in anon.get("/fragments", params={**api, "limit": 200}).json()["data"])
        got = sorted(_names(anon.get("/ui", params=params).text))
        assert got == want, (params, got, want)
        assert want or params == {"name": "rank_"}, f"{params} should match some fragments"


def test_an_ensemble_shows_its_inputs(anon, ranked):
    f = ranked["rank-far"]["fragment"]
    html = anon.get(f"/ui/fragments/{f['id']}").text
    block = html.split('class="props inputs"', 1)[1].split("</dl>", 1)[0]
    text = re.sub(r"<[^>]+>", " ", block)
    for expected in ("Members", "6 (seed 2)", "Launch speed", "2500 m/s along +x, sigma 25 m/s",
                     "Stop", "velocity along x below 1200 m/s", "Atmosphere",
                     "U.S. Standard Atmosphere 1976 from 1000 m altitude", "Gravity", "9.80665 m/s^2",
                     "Aerodynamics", "constant drag, C_D 0.3 on 0.0003 m^2", "Integrator", "RK4"):
        assert expected in text, (expected, text)
    assert "ensemble" in html.split('class="figures"', 1)[1] and f["name"] in html.split(
        'class="figures"', 1)[1].split("</div>", 1)[0], "the figures are captioned with the fragment's name"


def test_ranked_rows_show_their_scenario_and_a_mix_is_flagged(anon, client, ranked):
    """Issue 25, item 3: the list ranked each fragment by its latest ensemble whatever its launch,
    stop or environment. Each row now names its scenario (key, launch, stop, environment, n), and
    a page whose rows mix scenarios says so."""
    from services.catalog.scenarios import scenario_key

    html = anon.get("/ui", params={"tag": "rank25", "sort": "-distance_p95_m"}).text
    keys = {scenario_key(v["ensemble"]["spec"]) for v in ranked.values() if "ensemble" in v}
    assert len(keys) == 1, "the three drag coefficients fly one scenario (cd describes the fragment)"
    (key,) = keys
    results = html.split('id="results-heading"', 1)[1].split("</table>", 1)[0]
    assert results.count(key) == 3 and "stop horizontal_speed_m_s=1200" in results and "; n 6" in results
    assert "Mixed scenarios" not in html

    r = client.post("/fragments", json={
        "name": "rank-other-stop", "mass_kg": 0.0333, "tags": ["rank25mix"],
        "inertia_kg_m2": [[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]],
    })
    assert r.status_code in (200, 201), r.text
    r = client.post("/ensembles", json={
        "fragment_id": r.json()["id"], "aero": {**DRAG, "cd": 1.0}, "n": 6, "seed": 2,
        "stop": {"horizontal_speed_m_s": 800.0}, "speed_sigma_m_s": 25.0,
        "environment": {"gravity": True, "atmosphere": "standard", "start_altitude_m": 1000.0},
    })
    other = wait_for(client, r.json()["url"])
    assert other["status"] == "done"
    mixed = anon.get("/ui", params={"tag": "rank25", "sort": "-distance_p95_m"}).text
    assert "Mixed scenarios" not in mixed, "the tag filter keeps one scenario"
    both = anon.get("/ui", params={"name": "rank-", "sort": "-distance_p95_m"}).text  # both scenarios
    assert "Mixed scenarios" in both and scenario_key(other["spec"]) in both and key in both
