"""Hypothesis profiles of the test suite.

``ci`` (the default): derandomised (every run draws the same examples, so a CI run is
reproducible), no deadline (a shared machine's timing is not a test), no example database.
``long`` (``HYPOTHESIS_PROFILE=long make test``): random examples, each property test runs
``LONG_FACTOR`` times its examples, with the example database; for local runs.
"""

from __future__ import annotations

import os

from hypothesis import settings

LONG_FACTOR = 20

settings.register_profile("ci", derandomize=True, deadline=None, database=None)
settings.register_profile("long", derandomize=False, deadline=None)
PROFILE = os.environ.get("HYPOTHESIS_PROFILE", "ci")
if PROFILE not in ("ci", "long"):
    raise ValueError(f"HYPOTHESIS_PROFILE must be 'ci' or 'long', got {PROFILE!r}")
settings.load_profile(PROFILE)


def examples(n: int) -> int:
    """A property test's number of examples under the loaded profile (``n`` in ``ci``)."""
    return n * LONG_FACTOR if PROFILE == "long" else n
