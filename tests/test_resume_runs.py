"""Interrupted evaluations continue: ``evaluate --resume`` and ``sweep --resume`` after a kill -9
finish with the output of an uninterrupted run (the timing columns apart), running only the
chunks that were not finished; without ``--resume`` the interrupted run's chunks are not
silently ignored."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from tests.cli_runner import run_cli

TIMING = {"decision_us"}


def _csv(path: Path) -> list[dict[str, str]]:
    rows = list(csv.DictReader(path.open()))
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


def _summary(path: Path) -> list[dict[str, Any]]:
    meta = json.loads(path.read_text())
    return [{k: v for k, v in s.items() if k not in TIMING} for s in meta["summary"]]


def _kill_after_chunks(args: list[str], chunks: Path, n: int, cwd: Path) -> None:
    """Start ``vision-guidance ARGS``; SIGKILL it once ``n`` chunk files exist under ``chunks``."""
    proc = subprocess.Popen([sys.executable, "-m", "train", *args], cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list(chunks.rglob("*.json"))) >= n:
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.02)
    finally:
        proc.wait(timeout=60)
    assert proc.returncode == -signal.SIGKILL, "the run ended before it could be killed"


def test_evaluate_resumes_after_a_kill(tmp_path: Path) -> None:
    common = ["evaluate", "--policy", "eo", "osa", "--episodes", "40", "--chunk", "4",
              "--env-kwargs", "scenario=random"]  # fmt: skip
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    done = run_cli(*common, "--out", str(whole), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    _kill_after_chunks([*common, "--out", str(cut)], cut / ".chunks", 3, tmp_path)
    kept = len(list((cut / ".chunks").rglob("*.json")))
    assert 3 <= kept < 20
    again = run_cli(*common, "--out", str(cut), cwd=tmp_path)  # no --resume: refused
    assert again.returncode == 2
    assert "--resume" in again.stderr and "--overwrite" in again.stderr
    resumed = run_cli(*common, "--out", str(cut), "--resume", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming from {kept} finished chunks" in resumed.stderr
    for name in ("rendezvous-v0_scenario-random.csv",):
        assert _csv(cut / name) == _csv(whole / name)
    stem = "rendezvous-v0_scenario-random.json"
    assert _summary(cut / stem) == _summary(whole / stem)
    assert not (cut / ".chunks").exists()  # the chunks go once the output is written
    finished = run_cli(*common, "--out", str(cut), "--resume", cwd=tmp_path)
    assert finished.returncode == 2 and "nothing to resume" in finished.stderr


def test_sweep_resumes_after_a_kill(tmp_path: Path) -> None:
    common = ["sweep", "--policy", "eo", "osa", "--episodes", "12", "--chunk", "4",
              "--grid", "camera=['inertial','gimbal']"]  # fmt: skip
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert run_cli(*common, "--out", str(whole), cwd=tmp_path).returncode == 0
    _kill_after_chunks([*common, "--out", str(cut)], cut / ".chunks", 2, tmp_path)
    resumed = run_cli(*common, "--out", str(cut), "--resume", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming from" in resumed.stderr
    for path in sorted(whole.glob("*.csv")):
        if path.name != "sweep.csv":
            assert _csv(cut / path.name) == _csv(path), path.name
    assert (cut / "sweep.md").read_text() == (whole / "sweep.md").read_text()


def test_chunks_of_other_settings_are_not_used(tmp_path: Path) -> None:
    """Chunks left by a run of other settings (here another first seed) are not a resume of
    this run: it starts afresh, and --resume says it discarded them."""
    first = ["evaluate", "--policy", "eo", "--episodes", "40", "--chunk", "4"]
    out = tmp_path / "out"
    _kill_after_chunks([*first, "--seed", "1", "--out", str(out)], out / ".chunks", 2, tmp_path)
    other = run_cli(*first, "--seed", "2", "--out", str(out), "--resume", cwd=tmp_path)
    assert other.returncode == 0, other.stderr
    assert "of another run" in other.stderr and "discarded" in other.stderr
