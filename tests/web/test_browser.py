"""The catalogue browser (/ui) in a real headless Chromium (Debian's chromium + chromium-driver,
driven by selenium): load the list, filter and sort it, open a fragment, see its mass
properties, mesh image, coefficient maps, an ensemble's progress while it runs and its figures
once done; no console error anywhere. Screenshots (desktop and a 390 px wide phone) are written
to ``$FRAGCAT_SCREENSHOT_DIR`` (default: the test's temporary directory).

Skipped with the reason when /usr/bin/chromium or /usr/bin/chromedriver is missing, except on CI
(``CI=true``), where a missing browser fails the test: `.ci/run` installs them.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from tests.client.embedded import REPO, EmbeddedServer
from tests.conftest import on_ci

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--disable-dev-shm-usage",
)


def _need_browser():
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not Path(p).exists()]
    if missing:
        msg = f"{' and '.join(missing)} not installed (apt-get install chromium chromium-driver)"
        if on_ci():
            pytest.fail(f"CI=true: the browser test must run, but {msg}")
        pytest.skip(msg)
    try:
        import selenium  # noqa: F401
    except ImportError:
        if on_ci():
            pytest.fail("CI=true: selenium is not installed (pip install -e '.[dev]')")
        pytest.skip("selenium is not installed (pip install -e '.[dev]')")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    # batches of 5 members on one worker: the ensemble runs for several seconds, in steps the
    # page's progress bar can show
    srv = EmbeddedServer(tmp_path_factory.mktemp("ui"), FRAGCAT_ENSEMBLE_BATCH_SIZE="5").start()
    yield srv
    log = srv.stop()
    assert "Traceback" not in log, log[-3000:]


@pytest.fixture(scope="module")
def driver():
    _need_browser()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for f in FLAGS:
        opts.add_argument(f)
    opts.add_argument("--window-size=1280,1000")
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    d = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
    d.set_page_load_timeout(60)
    yield d
    d.quit()


def _console_errors(driver) -> list[str]:
    return [f"{e['level']}: {e['message']}" for e in driver.get_log("browser") if e["level"] == "SEVERE"]


def _wait(predicate, what: str, timeout_s: float = 60.0, every_s: float = 0.2):
    t0 = time.monotonic()
    while True:
        value = predicate()
        if value:
            return value
        assert time.monotonic() - t0 < timeout_s, f"{what} not seen within {timeout_s} s"
        time.sleep(every_s)


def _images_loaded(driver) -> list[str]:
    """The src of every <img> that has not loaded (complete with a natural width)."""
    return driver.execute_script(
        "return Array.from(document.images).filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src)"
    )


def _scroll_all_images_into_view(driver) -> None:
    driver.execute_script(
        "Array.from(document.images).forEach(i => { i.loading = 'eager'; i.scrollIntoView(); });"
        "window.scrollTo(0, 0);"
    )


def test_browse_filter_open_and_watch_progress(server, driver, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    from services.client import CatalogueClient

    shots = Path(os.environ.get("FRAGCAT_SCREENSHOT_DIR") or tmp_path)
    shots.mkdir(parents=True, exist_ok=True)
    meshes = REPO / "examples" / "manifest" / "meshes"
    with CatalogueClient(server.url, server.key, progress=False) as cat:
        rod = cat.create_fragment_from_mesh(
            meshes / "rod-20mm.stl", length_unit="mm", density_kg_m3=7850, name="rod-20mm", tags=["rod"]
        )
        plate = cat.create_fragment_from_mesh(
            meshes / "plate-30mm.stl", length_unit="mm", density_kg_m3=7850, name="plate-30mm", tags=["plate"]
        )
        cat.create_fragment(
            name="given-by-mass", mass_kg=0.02, inertia_kg_m2=[[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]]
        )
        table = cat.wait_aero_database(
            cat.create_aero_database(rod.id, mach=[3.0], step_deg=30), timeout_s=120
        )
        # the list: three fragments, headings and labelled filters
        driver.get(server.url + "/ui")
        assert driver.find_element(By.TAG_NAME, "h1").text == "Fragments"
        rows = driver.find_elements(By.CSS_SELECTOR, "table.list tbody tr")
        assert len(rows) == 3, [r.text for r in rows]
        for inp in driver.find_elements(By.CSS_SELECTOR, "form.filters input, form.filters select"):
            label = driver.find_elements(By.CSS_SELECTOR, f"label[for='{inp.get_attribute('id')}']")
            assert label, f"input {inp.get_attribute('name')} has no label"

        # filter by tag from the keyboard (type, Enter submits the form)
        box = driver.find_element(By.ID, "f-tag")
        box.send_keys("rod", Keys.ENTER)
        _wait(lambda: "tag=rod" in driver.current_url, "the filtered URL")
        rows = driver.find_elements(By.CSS_SELECTOR, "table.list tbody tr")
        assert [r.find_element(By.CSS_SELECTOR, "th a").text for r in rows] == ["rod-20mm"]

        # sort by mass, descending, through the column heading links (twice toggles)
        driver.get(server.url + "/ui")
        driver.find_element(By.LINK_TEXT, "Mass (g)").click()
        driver.find_element(By.PARTIAL_LINK_TEXT, "Mass (g)").click()
        _wait(lambda: "sort=-mass_kg" in driver.current_url, "the descending sort")
        names = [
            r.find_element(By.CSS_SELECTOR, "th a").text
            for r in driver.find_elements(By.CSS_SELECTOR, "table.list tbody tr")
        ]
        masses = {f.name: f.mass_kg for f in cat.iter_fragments()}
        assert names == sorted(masses, key=lambda n: -masses[n]), (names, masses)
        th = driver.find_element(By.CSS_SELECTOR, "th[aria-sort]")
        assert th.get_attribute("aria-sort") == "descending"
        driver.save_screenshot(str(shots / "list-desktop.png"))

        # open the fragment while its ensemble runs
        # 800 members in jobs of 5: several of the page's 1 s polls while it runs (200 finished
        # within one poll once a job's fixed cost shrank, issue 23)
        ens = cat.create_ensemble(
            rod.id,
            aero_database_id=table.id,
            n=800,
            seed=3,
            stop={"horizontal_speed_m_s": 1200.0},
            output={"drift_stations_m": [5.0, 10.0], "history_every": 50},
            label="orientation",
        )

        driver.find_element(By.LINK_TEXT, "rod-20mm").click()
        _wait(lambda: driver.find_element(By.TAG_NAME, "h1").text == "rod-20mm", "the fragment page")
        progress = driver.find_element(By.CSS_SELECTOR, f"[data-poll='/ensembles/{ens.id}']")
        first_status = progress.get_attribute("data-status")
        seen = set()

        def watch():
            try:
                el = driver.find_element(By.CSS_SELECTOR, f"[data-poll='/ensembles/{ens.id}']")
                seen.add(
                    (
                        el.get_attribute("data-status"),
                        el.find_element(By.TAG_NAME, "progress").get_attribute("value"),
                    )
                )
                return el.get_attribute("data-status") == "done"
            except Exception:  # the page is reloading
                return False

        _wait(watch, "the ensemble done on the page", timeout_s=180, every_s=0.25)
        assert first_status in ("queued", "running"), (
            f"the ensemble was already {first_status} when the page opened: nothing to watch"
        )
        partial = {v for s, v in seen if s in ("queued", "running")}
        assert any(0.0 < float(v) < 1.0 for v in partial if v), (
            f"no intermediate progress seen: {sorted(seen)}"
        )
        done = cat.get_ensemble(ens.id)
        assert done.status == "done" and done.n_done == 800, done

        # after the reload: statistics, figures and downloads of the done ensemble
        _wait(lambda: driver.find_elements(By.CSS_SELECTOR, "table.stats"), "the statistics table")
        _scroll_all_images_into_view(driver)
        _wait(lambda: not _images_loaded(driver), "every image loaded", timeout_s=120)
        figs = [i.get_attribute("src") for i in driver.find_elements(By.CSS_SELECTOR, ".figures img")]
        assert {Path(s).name for s in figs} == {
            "distance_histogram.png",
            "angular_speed_histogram.png",
            "drift_boxplots.png",
            "trajectories.png",
            "velocity_distance.png",
        }, figs
        assert driver.find_elements(By.CSS_SELECTOR, f"img[src='/ui/fragments/{rod.id}/mesh.png']")
        assert driver.find_elements(By.CSS_SELECTOR, "img[src*='maps.png']")
        links = {a.text for a in driver.find_elements(By.CSS_SELECTOR, ".downloads a")}
        assert {"Members (CSV)", "Members (Parquet)", "Download the table (CSV)"} <= links, links
        headings = [h.text for h in driver.find_elements(By.CSS_SELECTOR, "h2")]
        assert headings[:4] == ["Mass properties", "Mesh", "Coefficient tables (1)", "Ensembles (1)"], (
            headings
        )
        driver.save_screenshot(str(shots / "fragment-desktop.png"))
        driver.execute_script("document.getElementById('ensembles-heading').scrollIntoView()")
        driver.save_screenshot(str(shots / "fragment-ensemble-desktop.png"))

        # a narrow (phone) viewport: no horizontal scrolling of the page itself
        driver.set_window_size(390, 900)
        driver.refresh()
        _wait(lambda: driver.find_elements(By.CSS_SELECTOR, "table.stats"), "the narrow page")
        overflow = driver.execute_script("return document.documentElement.scrollWidth - window.innerWidth")
        assert overflow <= 1, f"the page scrolls sideways by {overflow} px at 390 px"
        driver.save_screenshot(str(shots / "fragment-narrow.png"))
        driver.set_window_size(1280, 1000)

        # a mass-properties fragment page and an unknown id: no broken images, a 404 page
        other = [f for f in cat.iter_fragments() if f.name == "given-by-mass"][0]
        plain = cat.wait_ensemble(
            cat.create_ensemble(
                other.id,
                aero={"kind": "constant_drag", "cd": 1.0, "reference_area_m2": 3e-4},
                n=3,
                stop={"horizontal_speed_m_s": 1500.0},
            ),
            timeout_s=120,
        )
        driver.get(server.url + f"/ui/fragments/{other.id}")
        assert "given by its mass properties" in driver.find_element(By.CSS_SELECTOR, ".lead").text
        assert not driver.find_elements(By.CSS_SELECTOR, "img[src$='mesh.png']"), "no mesh, no mesh image"
        # no histories: the API warns that tumbling is not classified; the page shows its warnings
        assert [w["kind"] for w in plain.warnings] == ["tumbling_not_classified"], plain.warnings
        block = driver.find_element(By.CSS_SELECTOR, ".warnings").text
        assert "tumbling_not_classified" in block and "history_every" in block, block
        figs = [
            Path(i.get_attribute("src")).name for i in driver.find_elements(By.CSS_SELECTOR, ".figures img")
        ]
        assert figs == ["distance_histogram.png", "angular_speed_histogram.png"], figs
        _scroll_all_images_into_view(driver)
        _wait(lambda: not _images_loaded(driver), "the histograms loaded", timeout_s=60)
        driver.get(server.url + "/ui/fragments/999999")
        assert driver.find_element(By.TAG_NAME, "h1").text == "Fragment not found"
        del plate
    errors = [e for e in _console_errors(driver) if "/ui/fragments/999999" not in e]
    assert not errors, errors


def test_hazard_study_page_shows_the_map(server, driver, tmp_path):
    """Issue 24: a hazard study submitted through the client, listed on the front page; its page
    shows the status while it runs, then the polar map (loaded), the distances with their
    intervals, the baselines and the downloads; no console error."""
    import copy

    from selenium.webdriver.common.by import By

    from services.client import CatalogueClient
    from tests.hazard.test_run import CYL

    shots = Path(os.environ.get("FRAGCAT_SCREENSHOT_DIR") or tmp_path)
    shots.mkdir(parents=True, exist_ok=True)
    tree = copy.deepcopy(CYL)
    tree["ensemble"] = {"n": 80, "seed": 3}
    driver.get_log("browser")  # start from an empty console
    with CatalogueClient(server.url, server.key, progress=False) as cat:
        study = cat.create_hazard_study(tree)
        driver.get(server.url + f"/ui/hazard-studies/{study.id}")
        status = driver.find_element(By.ID, "hazard-status").text
        assert status in ("queued", "running", "done"), status
        done = cat.wait_hazard_study(study, timeout_s=300)
        summary = cat.hazard_summary(done.id)
    driver.get(server.url + "/ui")
    link = driver.find_element(By.CSS_SELECTOR, f"#hazard-studies a[href='/ui/hazard-studies/{done.id}']")
    link.click()
    _wait(lambda: driver.find_elements(By.ID, "hazard-map"), "the hazard map on the study page")
    assert driver.find_element(By.ID, "hazard-status").text == "done"
    _scroll_all_images_into_view(driver)
    _wait(lambda: not _images_loaded(driver), "every figure to load")
    hazard_map = driver.find_element(By.ID, "hazard-map")
    assert driver.execute_script("return arguments[0].naturalWidth", hazard_map) > 300
    table = driver.find_element(By.ID, "hazard-distances").text
    assert "hazardous fragment distance" in table and "TP-12" in table and "policy" in table
    assert f"{summary['hfd_m']['value']:.4g}" in table, table
    links = driver.find_elements(By.CSS_SELECTOR, "#hazard-downloads a")
    downloads = [a.get_attribute("href") for a in links]
    assert any(h.endswith("/map.nc") for h in downloads) and any("format=csv" in h for h in downloads)
    driver.save_screenshot(str(shots / "hazard-study.png"))
    assert not _console_errors(driver), _console_errors(driver)


def _csp_violations(driver) -> list[str]:
    return [
        e["message"]
        for e in driver.get_log("browser")
        if "Content Security Policy" in e["message"] or "Refused to" in e["message"]
    ]


def _rect(driver, el) -> dict:
    return driver.execute_script(
        "const r = arguments[0].getBoundingClientRect();"
        "return {left: r.left, right: r.right, top: r.top, bottom: r.bottom, vw: window.innerWidth};",
        el,
    )


def test_phone_width_sorting_inputs_and_the_policy(server, driver, tmp_path):
    """Issue 25, items 8 and 10: at 390 px the statistics' median, p95 and max columns are on
    screen (the table fits the phone; its row headings wrap) and the list's p95 column is reached
    by scrolling its own frame, not the page; the list sorts by p95 distance; each ensemble shows
    its inputs; the page and /docs work under their Content-Security-Policy (no violation)."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    from services.client import CatalogueClient

    shots = Path(os.environ.get("FRAGCAT_SCREENSHOT_DIR") or tmp_path)
    shots.mkdir(parents=True, exist_ok=True)
    meshes = REPO / "examples" / "manifest" / "meshes"
    driver.set_window_size(1280, 1000)
    driver.get_log("browser")  # start from an empty console
    with CatalogueClient(server.url, server.key, progress=False) as cat:
        made, p95 = {}, {}
        for k, (name, cd) in enumerate((("phone-near", 3.0), ("phone-far", 0.3), ("phone-mid", 1.0))):
            made[name] = cat.create_fragment(  # masses differ: the same inputs would be one fragment
                name=name,
                mass_kg=0.0201 + 0.001 * k,
                inertia_kg_m2=[[2e-6, 0, 0], [0, 3e-6, 0], [0, 0, 4e-6]],
            )
            p95[name] = cat.wait_ensemble(
                cat.create_ensemble(
                    made[name].id,
                    aero={"kind": "constant_drag", "cd": cd, "reference_area_m2": 3e-4},
                    n=12,
                    seed=4,
                    stop={"horizontal_speed_m_s": 1200.0},
                    output={"drift_stations_m": [5.0, 10.0]},
                    label="phone",
                ),
                timeout_s=180,
            ).distance_p95_m
        rod = cat.create_fragment_from_mesh(
            meshes / "rod-20mm.stl", length_unit="mm", density_kg_m3=7850, name="rod-20mm", tags=["rod"]
        )

    # sort by p95 distance from the form, descending
    driver.get(server.url + "/ui?name=phone-")
    Select(driver.find_element(By.ID, "f-sort")).select_by_value("-distance_p95_m")
    driver.find_element(By.CSS_SELECTOR, "form.filters button[type=submit]").click()
    _wait(lambda: "sort=-distance_p95_m" in driver.current_url, "the p95 sort")
    assert not driver.find_elements(By.CSS_SELECTOR, ".errors"), driver.find_element(By.CSS_SELECTOR,
                                                                                     ".errors").text
    names = [
        r.find_element(By.CSS_SELECTOR, "th a").text
        for r in driver.find_elements(By.CSS_SELECTOR, "section[aria-labelledby=results-heading] tbody tr")
    ]
    assert names == ["phone-far", "phone-mid", "phone-near"], names  # least drag flies furthest
    assert sorted(p95, key=lambda n: -p95[n]) == names, p95
    th = driver.find_element(By.CSS_SELECTOR, "th[aria-sort]")
    assert th.text.startswith("Distance p95") and th.get_attribute("aria-sort") == "descending"

    # the ensemble's inputs on its fragment's page
    far = made["phone-far"]
    driver.get(server.url + f"/ui/fragments/{far.id}")
    inputs = driver.find_element(By.CSS_SELECTOR, "dl.inputs").text
    for expected in ("Members", "12 (seed 4)", "Launch speed", "2500 m/s", "Stop", "1200 m/s",
                     "Atmosphere", "101.33 kPa", "Gravity", "off", "constant drag, C_D 0.3"):
        assert expected in inputs, (expected, inputs)
    caption = driver.find_element(By.CSS_SELECTOR, ".figures figcaption").text
    assert "phone-far" in caption and "ensemble" in caption, caption

    # a phone: the statistics' median, p95 and max on screen without scrolling anything
    driver.set_window_size(390, 900)
    driver.refresh()
    _wait(lambda: driver.find_elements(By.CSS_SELECTOR, "table.stats"), "the narrow page")
    width = driver.execute_script("return window.innerWidth")
    assert width <= 400, f"the window is {width} px wide, not a phone"
    driver.execute_script("document.querySelector('table.stats').scrollIntoView()")
    driver.save_screenshot(str(shots / "fragment-stats-390.png"))
    heads = {h.text: h for h in driver.find_elements(By.CSS_SELECTOR, "table.stats thead th")}
    for col in ("median", "p95", "max"):
        r = _rect(driver, heads[col])
        assert 0 <= r["left"] and r["right"] <= r["vw"] + 0.5, f"{col} column off-screen at 390 px: {r}"
    for cell in driver.find_elements(By.CSS_SELECTOR, "table.stats tbody td:nth-child(7)"):  # p95
        r = _rect(driver, cell)
        assert r["right"] <= r["vw"] + 0.5, f"a p95 value is off-screen at 390 px: {r}"
    overflow = driver.execute_script("return document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 1, f"the page scrolls sideways by {overflow} px at 390 px"

    # the list at 390 px: the p95 column is reached by scrolling the table's own frame
    driver.get(server.url + "/ui?name=phone-&sort=-distance_p95_m")
    head = driver.find_element(By.CSS_SELECTOR, "th[aria-sort]")
    driver.execute_script("arguments[0].scrollIntoView({inline: 'end', block: 'nearest'})", head)
    r = _rect(driver, head)
    assert 0 <= r["left"] and r["right"] <= r["vw"] + 0.5, f"the list's p95 column is unreachable: {r}"
    overflow = driver.execute_script("return document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 1, f"the list page scrolls sideways by {overflow} px at 390 px"
    driver.save_screenshot(str(shots / "list-390.png"))
    driver.set_window_size(1280, 1000)

    # the mesh page and /docs under their policies: images load, Swagger UI draws, no violation
    driver.get(server.url + f"/ui/fragments/{rod.id}")
    _scroll_all_images_into_view(driver)
    _wait(lambda: not _images_loaded(driver), "the mesh image loaded")
    driver.get(server.url + "/docs")
    _wait(lambda: driver.find_elements(By.CSS_SELECTOR, ".swagger-ui .opblock"), "Swagger UI's operations")
    violations = _csp_violations(driver)
    assert not violations, violations
    driver.save_screenshot(str(shots / "docs.png"))
