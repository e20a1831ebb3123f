"""Keep freed memory in the process heap (glibc): a speed setting of the command line.

numpy allocates every array above glibc's mmap threshold (128 KiB, growing with use) with its
own ``mmap`` and returns it with ``munmap`` when freed, so a loop that makes large temporaries,
as msa's batched objective does at every Newton iteration, pays a page fault for every page of
every temporary: on the moving target half of msa's time was system time. ``keep_heap`` raises
the mmap and trim thresholds (``mallopt``), so freed blocks are reused from the heap instead:
``benchmarks/bench_heap.py`` measures the same evaluation with and without it in one run. The
cost is that memory freed by the process is not returned to the system until it exits.

Only the command line calls it (``train.cli.main``), and the test suite: a library that changes
its host process's allocator would surprise it. A script of your own can call it first.
"""

from __future__ import annotations

import ctypes
import ctypes.util

M_TRIM_THRESHOLD = -1
M_TOP_PAD = -2
M_MMAP_THRESHOLD = -3
"""glibc's ``mallopt`` parameters (malloc.h)."""

MMAP_THRESHOLD = 1 << 30
"""Allocations above this [bytes] still get their own mapping (1 GiB)."""

TRIM_THRESHOLD = 1 << 30
"""Free memory at the heap's top kept before it is returned to the system [bytes]."""

TOP_PAD = 64 << 20
"""Extra memory [bytes] each heap growth asks for."""

_done = False


def keep_heap() -> bool:
    """Set the thresholds once per process; ``True`` where glibc's ``mallopt`` took them
    (``False`` elsewhere, e.g. another C library: nothing changes)."""
    global _done
    if _done:
        return True
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    ok = all(
        mallopt(param, value) == 1
        for param, value in (
            (M_MMAP_THRESHOLD, MMAP_THRESHOLD),
            (M_TRIM_THRESHOLD, TRIM_THRESHOLD),
            (M_TOP_PAD, TOP_PAD),
        )
    )
    _done = ok
    return ok
