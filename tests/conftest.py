"""Loads the Hypothesis profile (``tests/profiles.py``) before any test module, and leaves out
the test modules of an extra that is not installed (``tests/extras.py``)."""

import tests.profiles  # noqa: F401
from tests.extras import HAVE_TRAIN, TRAIN_MODULES

collect_ignore = [] if HAVE_TRAIN else list(TRAIN_MODULES)
