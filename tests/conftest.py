"""Loads the Hypothesis profile (``tests/profiles.py``) before any test module, leaves out the
test modules of an extra that is not installed (``tests/extras.py``), keeps freed memory in
the heap as the command line does (``train/heap.py``), and with ``VG_TEST_SHARD=i/K`` runs
only the i-th of K shards of the collected tests (``make test-pythons``' shards: each test on
one of K Pythons, by a hash of its id, so every file's tests are spread over them)."""

import os
import zlib

import pytest

import tests.profiles  # noqa: F401
from tests.extras import HAVE_TRAIN, TRAIN_MODULES
from train.heap import keep_heap

keep_heap()  # as the command line does (train/heap.py): the msa tests' temporaries reused

collect_ignore = [] if HAVE_TRAIN else list(TRAIN_MODULES)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    shard = os.environ.get("VG_TEST_SHARD")
    if not shard:
        return
    index, count = (int(v) for v in shard.split("/"))
    if not 0 <= index < count:
        raise pytest.UsageError(f"VG_TEST_SHARD must be i/K with 0 <= i < K, got {shard!r}")
    keep, drop = [], []
    for item in items:
        (keep if zlib.crc32(item.nodeid.encode()) % count == index else drop).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
