"""Loads the Hypothesis profile (``tests/profiles.py``) before any test module, leaves out the
test modules of an extra that is not installed (``tests/extras.py``) and keeps freed memory in
the heap as the command line does (``train/heap.py``)."""

import tests.profiles  # noqa: F401
from tests.extras import HAVE_TRAIN, TRAIN_MODULES
from train.heap import keep_heap

keep_heap()  # as the command line does (train/heap.py): the msa tests' temporaries reused

collect_ignore = [] if HAVE_TRAIN else list(TRAIN_MODULES)
