"""Suite-wide test configuration.

Hypothesis: on CI (``CI`` set to a true value, as CI services set ``CI=true``) the ``ci`` profile
is loaded: ``derandomize=True``, so every run tries the same examples (a red CI run is
reproducible and a green one does not depend on luck), no deadline (a loaded 2-core runner makes
timings meaningless) and the failing example's blob printed. Elsewhere the default profile keeps
exploring new examples. ``HYPOTHESIS_PROFILE=ci`` (or ``dev``) selects a profile explicitly.
"""

from __future__ import annotations

import os

from hypothesis import settings

CI_PROFILE = "ci"


def on_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes", "on")


settings.register_profile(CI_PROFILE, derandomize=True, deadline=None, print_blob=True)
settings.register_profile("dev", deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE") or (CI_PROFILE if on_ci() else "default"))


def pytest_report_header(config):
    name = settings.get_current_profile_name()
    return f"hypothesis profile: {name} (derandomize={settings.default.derandomize})"
