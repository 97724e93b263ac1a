"""The suite's own configuration: Hypothesis derandomized on CI, a per-test timeout."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

from hypothesis import settings

from tests.conftest import CI_PROFILE, on_ci

REPO = Path(__file__).resolve().parents[1]


def test_hypothesis_examples_are_derandomized_on_ci():
    assert settings.get_profile(CI_PROFILE).derandomize is True, "the ci profile derandomizes"
    if on_ci() and not os.environ.get("HYPOTHESIS_PROFILE"):
        assert settings.get_current_profile_name() == CI_PROFILE
        assert settings.default.derandomize is True, "CI=true must load the derandomized profile"


def test_ci_true_selects_the_ci_profile_in_a_fresh_run(tmp_path):
    """What a CI job sees: a fresh interpreter with CI=true loads the profile (this run may not be
    on CI, so check it in a child)."""
    code = (f"import sys; sys.path.insert(0, {str(REPO)!r}); import tests.conftest; "
            "from hypothesis import settings; "
            "print(settings.get_current_profile_name(), settings.default.derandomize)")
    env = {k: v for k, v in os.environ.items() if k != "HYPOTHESIS_PROFILE"}
    out = subprocess.run([sys.executable, "-c", code], env=env | {"CI": "true"}, capture_output=True,
                         text=True, timeout=60)
    assert out.stdout.split() == ["ci", "True"], out.stdout + out.stderr
    out = subprocess.run([sys.executable, "-c", code], env=env | {"CI": ""}, capture_output=True, text=True,
                         timeout=60)
    assert out.stdout.split() == ["default", "False"], out.stdout + out.stderr


def test_every_test_has_a_timeout():
    """A hung shutdown or a lost job must fail its test, not hang the CI job (pytest-timeout)."""
    opts = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert 0 < float(opts["timeout"]) <= 600, opts.get("timeout")
