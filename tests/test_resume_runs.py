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


def _chunks(folder: Path) -> list[Path]:
    """The finished chunk files under ``folder`` (not a write in progress, a dot file)."""
    return [p for p in folder.rglob("*.json") if not p.name.startswith(".")]


def _kill_after_chunks(args: list[str], chunks: Path, n: int, cwd: Path) -> None:
    """Start ``vision-guidance ARGS``; SIGKILL it once ``n`` chunk files exist under ``chunks``."""
    proc = subprocess.Popen([sys.executable, "-m", "train", *args], cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if len(_chunks(chunks)) >= n:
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
    kept = len(_chunks(cut / ".chunks"))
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
    kept = len(_chunks(cut / ".chunks"))
    assert 2 <= kept < 12
    reordered = [*common[:-1], "camera=['gimbal','inertial']"]  # other cells in that order
    other = run_cli(*reordered, "--out", str(cut), "--resume", cwd=tmp_path)
    assert other.returncode == 2 and "other settings" in other.stderr
    resumed = run_cli(*common, "--out", str(cut), "--resume", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert f"resuming from {kept} finished chunks" in resumed.stderr
    for path in sorted(whole.glob("*.csv")):
        if path.name != "sweep.csv":
            assert _csv(cut / path.name) == _csv(path), path.name
    assert (cut / "sweep.md").read_text() == (whole / "sweep.md").read_text()


def test_chunks_of_other_settings_are_not_used(tmp_path: Path) -> None:
    """Chunks left by a run of other settings (here another first seed) are not a resume of
    this run: --resume is refused (they are not deleted unasked); a plain rerun discards them
    and gives the numbers of a fresh run."""
    first = ["evaluate", "--policy", "eo", "--episodes", "40", "--chunk", "4"]
    out, fresh = tmp_path / "out", tmp_path / "fresh"
    _kill_after_chunks([*first, "--seed", "1", "--out", str(out)], out / ".chunks", 2, tmp_path)
    refused = run_cli(*first, "--seed", "2", "--out", str(out), "--resume", cwd=tmp_path)
    assert refused.returncode == 2 and "other settings" in refused.stderr
    assert _chunks(out / ".chunks")  # still there
    other = run_cli(*first, "--seed", "2", "--out", str(out), cwd=tmp_path)
    assert other.returncode == 0, other.stderr
    assert "of another run" in other.stderr and "discarded" in other.stderr
    assert run_cli(*first, "--seed", "2", "--out", str(fresh), cwd=tmp_path).returncode == 0
    assert _csv(out / "rendezvous-v0.csv") == _csv(fresh / "rendezvous-v0.csv")


def test_resume_and_overwrite_are_refused_together(tmp_path: Path) -> None:
    done = run_cli("evaluate", "--episodes", "2", "--resume", "--overwrite", "--out",
                   str(tmp_path / "o"), cwd=tmp_path)  # fmt: skip
    assert done.returncode == 2 and "pass one" in done.stderr


def test_a_resumed_run_keeps_the_envs_it_finished(tmp_path: Path) -> None:
    """With several --env, a resume keeps the outputs the interrupted run already wrote (the
    same settings) and runs the rest."""
    out = tmp_path / "out"
    args = ["evaluate", "--policy", "eo", "--episodes", "3", "--out", str(out)]
    assert run_cli(*args, "--env", "VisionGuidance/Rendezvous-v0", cwd=tmp_path).returncode == 0
    first = (out / "rendezvous-v0.csv").read_bytes()
    both = ["--env", "VisionGuidance/Rendezvous-v0", "VisionGuidance/MovingTarget-v0"]
    resumed = run_cli(*args, *both, "--resume", cwd=tmp_path)
    assert resumed.returncode == 0, resumed.stderr
    assert "VisionGuidance/Rendezvous-v0: written by the run being resumed; kept" in resumed.stderr
    assert (out / "rendezvous-v0.csv").read_bytes() == first
    assert (out / "movingtarget-v0.csv").exists()
    other = run_cli(*args[:-2], "--episodes", "4", "--out", str(out), *both, "--resume",
                    cwd=tmp_path)  # fmt: skip
    assert other.returncode == 2 and "exist" in other.stderr  # another run's outputs: refused
