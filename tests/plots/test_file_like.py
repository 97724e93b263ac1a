"""Figures go to a file name or to a binary file-like object, with the same bytes either way, and
the physics packages do not import matplotlib (presentation stays in fragmodel.plots/report)."""

import io
import subprocess
import sys

import numpy as np
import pytest

from fragmodel.plots import ensemble as P

PNG = b"\x89PNG\r\n\x1a\n"


def _both(tmp_path, name, fn, *args, **kw):
    """Draw once into a file and once into a BytesIO; return (file bytes, memory bytes)."""
    path = tmp_path / f"{name}.png"
    assert fn(path, *args, **kw) == path
    buf = io.BytesIO()
    assert fn(buf, *args, **kw) is buf, "a file-like target is returned as given"
    return path.read_bytes(), buf.getvalue()


def test_every_study_figure_writes_the_same_png_to_memory(tmp_path):
    rng = np.random.default_rng(3)
    pos = [np.stack([np.linspace(0, 50, 30), rng.normal(size=30) * 0.1, rng.normal(size=30) * 0.1], 1)
           for _ in range(4)]
    d = rng.normal(100, 10, 60)
    conv = {n: {"p05": (80, 75, 85), "median": (100, 95, 105), "p95": (120, 115, 125)} for n in (10, 60)}
    cases = {
        "trajectories": (P.plot_trajectories, (pos,)),
        "velocity": (P.plot_velocity_distance, ([p[:, 0] for p in pos], [2500 - p[:, 0] for p in pos])),
        "distance": (P.plot_distance_histogram, (d,)),
        "drift": (P.plot_drift_boxplots, (np.abs(rng.normal(size=(60, 2))), [10.0, 20.0])),
        "angular": (P.plot_angular_speed_histogram, (np.abs(rng.normal(2000, 300, 60)),)),
        "omega": (P.plot_omega_body, ([rng.normal(size=(40, 3)) for _ in range(3)], np.eye(3))),
        "sweep": (P.plot_sweep_boxplots, ([d, d * 2], ["a", "b"], "x", "y")),
        "size": (P.plot_size_speed, ([0.01, 0.02], [d, d * 1.5])),
        "convergence": (P.plot_convergence, (d, conv, "m")),
    }
    for name, (fn, args) in cases.items():
        on_disk, in_memory = _both(tmp_path, name, fn, *args)
        assert in_memory.startswith(PNG), name
        assert in_memory == on_disk, f"{name}: the in-memory PNG differs from the file"


def test_coefficient_maps_write_to_memory(tmp_path):
    from fragmodel.aero.build import build_table
    from fragmodel.geometry import example_fragment
    from fragmodel.plots.aero import plot_coefficient_maps

    table = build_table(example_fragment(), [2.5], 30.0)
    buf = io.BytesIO()
    fig = plot_coefficient_maps(table, 0, "body", buf)
    assert buf.getvalue().startswith(PNG)
    assert len(fig.axes) == 12, "six maps and their six colour bars"
    path = tmp_path / "maps.png"
    plot_coefficient_maps(table, 0, "body", path)
    assert path.read_bytes() == buf.getvalue()


def test_writing_to_a_closed_buffer_fails_loudly():
    buf = io.BytesIO()
    buf.close()
    with pytest.raises(ValueError):
        P.plot_distance_histogram(buf, np.arange(10.0))


@pytest.mark.parametrize("module", ["fragmodel", "fragmodel.flight", "fragmodel.ensemble",
                                    "fragmodel.ensemble.study"])
def test_physics_imports_do_not_load_matplotlib(module):
    code = f"import sys, {module}; print(sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         timeout=120)
    assert out.stdout.strip() == "[]", f"importing {module} loaded {out.stdout.strip()}"


def test_presentation_uses_no_pyplot():
    code = ("import sys, fragmodel.plots.ensemble, fragmodel.plots.aero, fragmodel.report.figures; "
            "print('matplotlib.pyplot' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         timeout=120)
    assert out.stdout.strip() == "False", "a presentation module imported matplotlib.pyplot"
