"""``train.files.output_lock``: one writer per output folder, a dead holder's lock taken over."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import pytest

from train.files import LOCK_NAME, OutputLocked, _process_start, output_lock

HOLD = """
import sys, time
from pathlib import Path
from train.files import output_lock
with output_lock(sys.argv[1], "holder command --out " + sys.argv[1]):
    Path(sys.argv[2]).write_text("held")
    while Path(sys.argv[2]).exists():
        time.sleep(0.02)
"""


def _start_holder(folder: Path, flag: Path) -> subprocess.Popen[str]:
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(folder), str(flag)], text=True)
    deadline = time.monotonic() + 60
    while not flag.exists():
        assert proc.poll() is None, "the holder ended before it took the lock"
        assert time.monotonic() < deadline, "the holder did not take the lock"
        time.sleep(0.02)
    return proc


def test_a_second_writer_is_refused_naming_the_holder(tmp_path: Path) -> None:
    folder, flag = tmp_path / "out", tmp_path / "held"
    proc = _start_holder(folder, flag)
    try:
        with pytest.raises(OutputLocked) as err:
            with output_lock(folder, "second"):
                pytest.fail("entered a folder another live process holds")
        message = str(err.value)
        assert f"pid {proc.pid} " in message
        assert f"holder command --out {folder}" in message
        assert "\n" not in message
    finally:
        flag.unlink()
        assert proc.wait(timeout=60) == 0
    assert not (folder / LOCK_NAME).exists()  # released by its holder
    with output_lock(folder, "third"):  # free again
        pass


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _write_lock(folder: Path, **record: object) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    base = {"host": platform.node(), "command": "old", "started": "then", "token": "t"}
    (folder / LOCK_NAME).write_text(json.dumps({**base, **record}))


def test_the_stale_lock_of_a_dead_process_is_taken_over(tmp_path: Path) -> None:
    dead = _dead_pid()
    _write_lock(tmp_path, pid=dead, process_start=None)
    with output_lock(tmp_path, "new holder") as lock:
        record = json.loads(lock.read_text())
        assert record["pid"] == os.getpid() and record["command"] == "new holder"
    assert not lock.exists()


def test_a_reused_pid_is_not_mistaken_for_the_holder(tmp_path: Path) -> None:
    """A lock whose pid runs again, but as a process started at another time, is stale."""
    me = _process_start(os.getpid())
    assert me is not None  # Linux: /proc/PID/stat
    _write_lock(tmp_path, pid=os.getpid(), process_start=str(int(me) + 1))
    with output_lock(tmp_path, "new holder"):
        pass


def test_a_lock_of_another_host_is_respected(tmp_path: Path) -> None:
    _write_lock(tmp_path, pid=_dead_pid(), host="elsewhere.example", process_start=None)
    with pytest.raises(OutputLocked, match=r"on elsewhere\.example"):
        with output_lock(tmp_path):
            pass
    assert (tmp_path / LOCK_NAME).exists()  # not ours: left alone


CONTEND = """
import sys, time
from pathlib import Path
import train.files
from train.files import OutputLocked, output_lock
read = train.files._read_holder
def slow_read(path):  # widen the window between reading a lock and acting on it
    holder = read(path)
    time.sleep(0.05)
    return holder
train.files._read_holder = slow_read
folder, log, start = Path(sys.argv[1]), Path(sys.argv[2]), float(sys.argv[3])
while time.time() < start:
    pass
try:
    with output_lock(folder, "contender"):
        with open(log, "a") as fh:
            fh.write("enter\\n")
        time.sleep(0.3)
        with open(log, "a") as fh:
            fh.write("exit\\n")
except OutputLocked:
    with open(log, "a") as fh:
        fh.write("refused\\n")
"""


def test_processes_racing_for_a_stale_lock_hold_it_one_at_a_time(tmp_path: Path) -> None:
    """Six processes start together on a folder with a dead holder's lock, each pausing
    after it reads a lock (the race window widened): whoever enters holds it alone (no two
    enter/exit pairs overlap), and at least one enters."""
    _write_lock(tmp_path / "out", pid=_dead_pid(), process_start=None)
    log = tmp_path / "log.txt"
    start = time.time() + 3.0  # after every interpreter has started
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", CONTEND, str(tmp_path / "out"), str(log), str(start)]
        )  # fmt: skip
        for _ in range(6)
    ]
    for proc in procs:
        assert proc.wait(timeout=120) == 0
    lines = log.read_text().split()
    assert len(lines) == 6 + lines.count("enter")
    held = [x for x in lines if x != "refused"]
    assert held and held == ["enter", "exit"] * (len(held) // 2)
    assert not (tmp_path / "out" / LOCK_NAME).exists()


def test_a_command_on_a_folder_in_use_is_refused_before_any_work(tmp_path: Path) -> None:
    """``evaluate`` into a folder another process holds: exit 2, one line naming the holder's
    pid and command line, nothing written."""
    from tests.cli_runner import run_cli

    folder, flag = tmp_path / "results", tmp_path / "held"
    folder.mkdir()
    holder = _start_holder(folder, flag)
    try:
        proc = run_cli(
            "evaluate", "--policy", "eo", "--episodes", "2", "--out", str(folder), cwd=tmp_path
        )
    finally:
        flag.unlink()
        holder.wait(timeout=60)
    assert proc.returncode == 2
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith(f"error: {folder} is in use by pid {holder.pid} ")
    assert "holder command --out" in line
    assert sorted(p.name for p in folder.iterdir()) == []


@pytest.mark.slow
def test_two_trainings_of_one_run_folder_the_second_is_refused(tmp_path: Path) -> None:
    """Two ``train`` commands of the same run at once: the second is refused naming the
    first's pid and command line; the first finishes its run."""
    from tests.cli_runner import run_cli

    args = ["-m", "train", "train", "--smoke", "--no-progress", "--out", str(tmp_path)]
    first = subprocess.Popen([sys.executable, *args], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)  # fmt: skip
    lock = tmp_path / "Rendezvous-v0" / "ppo-plain_seed0" / LOCK_NAME
    deadline = time.monotonic() + 120
    while not lock.exists():
        assert first.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    second = run_cli(*args[2:], cwd=tmp_path)
    assert first.wait(timeout=600) == 0
    assert second.returncode == 2
    assert f"is in use by pid {first.pid} ('vision-guidance train --smoke" in second.stderr
    assert (tmp_path / "Rendezvous-v0" / "ppo-plain_seed0" / "meta.json").exists()
    assert not lock.exists()
