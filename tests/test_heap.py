"""The heap setting of the command line (train/heap.py) and its benchmark."""

from __future__ import annotations

import ctypes.util
import sys
from pathlib import Path

import pytest

from train import heap


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_keep_heap_takes_effect_once_per_process() -> None:
    assert ctypes.util.find_library("c") is not None
    assert heap.keep_heap() is True
    assert heap.keep_heap() is True  # idempotent


@pytest.mark.slow
def test_the_heap_benchmark_runs_both_settings(capsys) -> None:  # type: ignore[no-untyped-def]
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
    import bench_heap

    bench_heap.main(["--episodes", "2", "--env", "VisionGuidance/Rendezvous-v0", "--policy", "eo"])
    out = capsys.readouterr().out
    assert "| glibc defaults |" in out and "| keep_heap |" in out and "x faster (wall)" in out
