"""What a user sees first: summary.json has every key of issue 5 with one set of quantile keys,
and report.html says what was run, shows every figure once with its numbers and the report's
statement, and puts the warnings first."""

import json
import math
from html.parser import HTMLParser
from pathlib import Path

import pytest

from fragmodel.cli import main
from fragmodel.ensemble.stats import QUANTILE_KEYS
from fragmodel.report.page import QUANTILE_COLUMNS, write_study_report

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "examples" / "quick-study.toml"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick_page")
    assert main(["study", str(QUICK), "--out", str(out), "--no-progress"]) == 0
    return out, json.loads((out / "summary.json").read_text())


# --------------------------------------------------------------------------- summary.json


def _quantile_blocks(obj, path="summary"):
    """Every dict holding a numeric 'median' (a quantile block), with where it is."""
    if isinstance(obj, dict):
        if isinstance(obj.get("median"), int | float):
            yield path, obj
        for k, v in obj.items():
            yield from _quantile_blocks(v, f"{path}.{k}")
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _quantile_blocks(v, f"{path}[{i}]")


def test_summary_has_every_key_of_issue_5(quick):
    _, s = quick
    assert {"mass_kg", "characteristic_length_m", "principal_moments_kg_m2"} <= set(s["fragment"])
    o = s["orientation_study"]
    assert {"n", "distance_m", "final_angular_speed_deg_s", "lateral_drift", "one_dof", "tumbling"} <= set(o)
    for r in o["lateral_drift"]:
        assert {"x_m", "mean_m", "max_m", "mean_ratio", "max_ratio"} <= set(r), r
    assert {"mean_cd", "min_cd", "max_cd", "distance_mean_cd_m", "distance_min_cd_m",
            "distance_max_cd_m"} <= set(o["one_dof"])
    assert {"fraction_max_axis", "fraction_min_axis", "fraction_other"} <= set(o["tumbling"])
    for r in s["spin_study"]:
        assert {"initial_angular_speed_deg_s", "distance_m", "final_angular_speed_deg_s"} <= set(r), r
    for r in s["size_study"]:  # the quick study stops the size cases at 10 m (the report: 25 m)
        assert {"length_m", "stop_distance_m", "n_reached", "one_dof_final_speed_m_s",
                "at_stop_distance"} <= set(r), sorted(r)
        assert {"final_speed_m_s", "final_drift_m", "final_angular_speed_deg_s"} <= set(r["at_stop_distance"])
    assert {"wall_s", "integration_wall_s", "trajectories", "steps"} <= set(s["runtime"])


def test_every_quantile_block_has_the_same_keys(quick):
    """Issue 5: 'quantile blocks use the same keys everywhere' (the nine statistics and n)."""
    _, s = quick
    blocks = list(_quantile_blocks(s))
    # orientation (distance, angular speed, speed, time, drift at 3 stations), 2 spin x 2, 2 sizes x 3
    assert len(blocks) >= 7 + 4 + 6, [p for p, _ in blocks]
    for where, q in blocks:
        assert set(q) == set(QUANTILE_KEYS) | {"n"}, f"{where}: keys {sorted(q)}"
        for k in QUANTILE_KEYS:
            assert isinstance(q[k], float) and math.isfinite(q[k]), f"{where}.{k} = {q[k]!r}"
    assert tuple(QUANTILE_COLUMNS) == tuple(QUANTILE_KEYS), "the page's table columns are the summary's keys"


# --------------------------------------------------------------------------- report.html


class _Page(HTMLParser):
    """Collects the h2 titles, the images, the table header rows and the text."""

    def __init__(self):
        super().__init__()
        self.h2, self.imgs, self.header_rows, self.text = [], [], [], []
        self._in_h2 = False
        self._row = None
        self._in_th = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "h2":
            self._in_h2 = True
            self.h2.append("")
        elif tag == "img":
            self.imgs.append(a.get("src", ""))
        elif tag == "tr":
            self._row = []
        elif tag == "th" and self._row is not None:
            self._in_th = True
            self._row.append("")
        elif tag in ("script", "link", "iframe"):
            raise AssertionError(f"page is not self-contained: <{tag}>")

    def handle_endtag(self, tag):
        if tag == "h2":
            self._in_h2 = False
        elif tag == "th":
            self._in_th = False
        elif tag == "tr" and self._row is not None:
            self.header_rows.append(self._row)
            self._row = None

    def handle_data(self, data):
        self.text.append(data)
        if self._in_h2:
            self.h2[-1] += data
        if self._in_th and self._row is not None:
            self._row[-1] += data


def _parse(path) -> _Page:
    p = _Page()
    p.feed(Path(path).read_text(encoding="utf-8"))
    p.all_text = " ".join(" ".join(p.text).split())
    return p


def test_page_says_what_was_run_and_shows_each_figure_once(quick):
    out, s = quick
    page = _parse(out / "report.html")
    figs = s["outputs"]["figures"]
    assert len(page.imgs) == len(figs), "one embedded image per figure"
    assert all(src.startswith("data:image/png;base64,") for src in page.imgs), "images embedded, not linked"
    for fig in ("5-2", "5-3", "5-4", "5-5", "5-6", "5-7", "5-9", "5-10", "5-11", "5-12", "5-13"):
        assert any(f"(Figure {fig})" in t for t in page.h2), f"no section for Figure {fig}: {page.h2}"
    t = page.all_text
    for needed in ("What was run", "stop condition", "horizontal velocity (along x) down to 1500 m/s",
                   f"root seed {s['seed']}", "orientation (12)", "spin 100000 deg/s (12)", "size 2 cm (12)",
                   "coefficient table (newtonian), Mach 2.5, 4, 7.5, 15 deg grid", "2500 m/s",
                   "uniform attitude"):
        assert needed in t, f"'{needed}' not on the page"
    # the report's statements next to this run's numbers, one block per figure with a statement
    assert t.count("Report:") == t.count("This run:") >= 11
    assert "most likely 90 m to 130 m" in t and "0.8 % at 20 m to 1.5 % at 100 m" in t


def test_quantile_tables_have_the_summary_columns(quick):
    out, s = quick
    page = _parse(out / "report.html")
    heads = [r for r in page.header_rows if "median" in r]
    assert heads, "no quantile table"
    for r in heads:
        cols = [c.replace(" (-)", "") for c in r[1:]]
        assert cols == list(QUANTILE_COLUMNS), r
    # the orientation distance median appears as written in the table cell (4 significant digits)
    med = s["orientation_study"]["distance_m"]["median"]
    assert f"{med:.4g}" in page.all_text


def _minimal_summary(warnings):
    q = {k: 1.0 for k in QUANTILE_KEYS} | {"n": 3}
    return {
        "source": "s.toml", "seed": 5,
        "fragment": {"name": "f", "mass_kg": 0.01, "characteristic_length_m": None,
                     "principal_moments_kg_m2": [3e-7, 2e-7, 1e-7]},
        "orientation_study": None, "spin_study": [],
        "size_study": [{"length_m": 0.02, "stop_distance_m": 20.0, "one_dof_final_speed_m_s": 1.5,
                        "at_stop_distance": {"final_speed_m_s": q, "final_drift_m": q,
                                             "final_angular_speed_deg_s": q}}],
        "runtime": {"wall_s": 1.0, "integration_wall_s": 0.5, "table_build_s": 0.0, "trajectories": 3,
                    "steps": 10},
        "warnings": warnings,
    }


def test_warnings_come_first_escaped(tmp_path):
    """A warning is shown above everything else, as text (no markup injected from a message)."""
    w = ["MachClampWarning: 1 of 3 trajectories <outside> the table", "3 members stopped with reason 'time'"]
    p = write_study_report(tmp_path / "r.html", _minimal_summary(w), {})
    raw = p.read_text()
    assert raw.index("Warnings (2)") < raw.index("What was run"), "warnings first"
    assert "&lt;outside&gt;" in raw and "<outside>" not in raw
    page = _parse(p)
    assert "Size sweep: speed after 20 m (Figure 5-11)" in page.h2
    assert not any("Figure 5-2" in h for h in page.h2), "no orientation section without an orientation study"
    assert "n/a" in page.all_text, "a missing characteristic length is shown as n/a, not an error"


def test_no_warning_box_without_warnings(tmp_path):
    p = write_study_report(tmp_path / "r.html", _minimal_summary([]), {})
    assert "Warnings (" not in p.read_text()
