"""The cross-fragment figures of ``fragcat query`` / ``fetch`` label their points with the
fragments' names and give each shape family its own marker (issue 25, item 8: the points were
unlabelled, every shape the same blue circle). No server: the figure is drawn from rows."""

from __future__ import annotations

import io

import numpy as np

from services.api.query import FAMILY_MARKERS, MAX_POINT_LABELS, quantile_figure, shape_family


def _draw(n, names, families):
    x = np.linspace(1.0, 4.0, n)
    mid = 100 + 10 * x
    return quantile_figure(x, mid - 5, mid, mid + 5, "L, cm", "distance, m", "t", names=names,
                           families=families)


def test_shape_family_is_the_first_tag():
    assert shape_family({"tags": "plate;example"}) == "plate"
    assert shape_family({"tags": "rod,example"}) == "rod"
    assert shape_family({"tags": ""}) == "untagged" and shape_family({}) == "untagged"


def test_each_family_has_its_marker_and_each_point_its_name():
    names = ["chunky-15mm", "plate-30mm", "rod-20mm", "$x^$ odd name"]
    families = ["chunky", "plate", "rod", "chunky"]
    fig = _draw(4, names, families)
    ax = fig.axes[0]
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert [t for t in legend if t.startswith("6DOF")] == [
        "6DOF ensemble: median, p05-p95, chunky",
        "6DOF ensemble: median, p05-p95, plate",
        "6DOF ensemble: median, p05-p95, rod",
    ]
    markers = [c.lines[0].get_marker() for c in ax.containers]
    assert markers == list(FAMILY_MARKERS[:3])
    assert sorted(t.get_text() for t in ax.texts) == sorted(names)
    fig.savefig(io.BytesIO(), format="png")  # math markup in a name is drawn as text, not parsed


def test_many_points_label_the_extremes_only():
    n = 3 * MAX_POINT_LABELS
    fig = _draw(n, [f"f{i}" for i in range(n)], ["chunky"] * n)
    labels = {t.get_text() for t in fig.axes[0].texts}
    assert len(labels) == MAX_POINT_LABELS
    assert {"f0", f"f{n - 1}"} <= labels and f"f{n // 2}" not in labels


def test_control_characters_in_names_are_drawn_escaped():
    fig = _draw(2, ["a\x1b[31mred", "b"], ["chunky", "chunky"])
    assert sorted(t.get_text() for t in fig.axes[0].texts) == ["a\\x1b[31mred", "b"]
