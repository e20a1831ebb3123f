"""Loads the Hypothesis profile (``tests/profiles.py``) before any test module."""

import tests.profiles  # noqa: F401
