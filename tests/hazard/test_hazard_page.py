"""report.html of a hazard study: warnings first, what was run, the distances beside the
baselines, the convergence, the figures embedded, the configuration as parsed."""

from __future__ import annotations

import base64
import json
import re
import struct
import zlib
from html import escape as html_escape

import pytest

from fragmodel.plots.hazard import FIGURE_FILES
from fragmodel.report.hazard_page import FIGURE_CAPTIONS, write_hazard_report
from tests.hazard.test_output import synthetic_result


def _png(width: int) -> bytes:
    """A valid PNG of ``width`` x 1 grey pixels (the page only embeds figures: drawing the real
    ones is test_output's job)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    raw = b"\x00" + b"\x80" * width
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, 1, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    out = tmp_path_factory.mktemp("hazard-page")
    res = synthetic_result(200)
    figs = {}
    for k, (name, file) in enumerate(FIGURE_FILES.items()):
        figs[name] = out / file
        figs[name].write_bytes(_png(800 + k))
    path = write_hazard_report(res, figs, out / "report.html")
    return res, figs, path.read_text(encoding="utf-8")


def test_warnings_come_first_in_a_box(page):
    res, _, html = page
    box = html.index("<div class='warn'>")
    assert box < html.index("What was run") < html.index("Distances and baselines")
    assert f"Warnings ({len(res.warnings)})" in html
    for w in res.warnings:
        assert w in html.replace("&#x27;", "'")


def test_what_was_run(page):
    _, _, html = page
    for text in ("fragments N0", "1000 real fragments", "initial speed V0", "1500 m/s", "Mott distribution",
                 "mu 2.5 g", "mean mass 5 g", "casing 5 kg", "charge 2 kg", "example (example, 50 %)",
                 "300"[:0] + "200 members", "root seed 3", "how the flights ended", "left the tables",
                 "subsonic"):
        assert text in html, text


def test_distances_with_intervals_and_the_baselines(page):
    res, _, html = page
    assert "HFD, all sectors (this study)" in html and "70 m (95 %: 62-79 m)" in html
    assert "TP-12 closed form" in html and f"{res.tp12['hfd_m']:.3g}" in html
    assert "policy (DoD / 14 CFR 420 default distance)" in html
    assert "range where P(hit) falls to 0.01" in html and "40 m (95 %: 35-45 m)" in html
    assert "furthest hazardous fragment" in html and "480 m" in html
    assert "HFD, sector 60-120 deg" in html and "not reached on the grid" in html
    assert "HFD with the first 50 members" in html and "75 m (95 %: 60-90 m)" in html


def test_figures_are_embedded_with_captions(page):
    _, figs, html = page
    images = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', html)
    assert len(images) == len(figs) == 4
    assert {base64.b64decode(i)[:8] for i in images} == {b"\x89PNG\r\n\x1a\n"}
    for caption in FIGURE_CAPTIONS.values():
        assert html_escape(caption) in html
    assert "http://" not in html and "https://" not in html and "<script" not in html


def test_configuration_as_parsed_closes_the_page(page):
    res, _, html = page
    tail = html[html.index("<h2>Inputs</h2>"):]
    assert "&quot;ensemble&quot;" in tail and "&quot;inflight_band_deg&quot;" in tail


def test_the_page_from_hazard_json_alone(tmp_path):
    res = synthetic_result(80)
    summary = json.loads(json.dumps(res.to_summary()))
    summary["warnings"] = []
    path = write_hazard_report(summary, {}, tmp_path / "p.html")
    html = path.read_text()
    assert "<div class='warn'>" not in html and "<img" not in html
    assert "Distances and baselines" in html and "Convergence" in html
