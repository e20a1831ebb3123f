"""Output files written whole or not at all: each is written under a temporary name in its
folder and renamed over the target (``os.replace``, atomic on POSIX), so an interrupted
command never leaves a half-written CSV, JSON, figure or model behind; and one command at a
time writes an output folder (``output_lock``)."""

from __future__ import annotations

import os
import platform
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any


def _temporary(path: Path) -> Path:
    """A name beside ``path`` with its suffix (writers that choose the format by it)."""
    return path.with_name(f".{path.stem}.partial-{os.getpid()}{path.suffix}")


@contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: Any) -> Iterator[IO[Any]]:
    """``open(path, mode)`` whose content appears at ``path`` only when the block ends
    without an exception."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        with open(tmp, mode, **kwargs) as fh:
            yield fh
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | Path, text: str) -> None:
    """``Path.write_text``, whole or not at all."""
    with atomic_open(path, "w") as fh:
        fh.write(text)


def atomic_save(path: str | Path, save: Callable[[Path], Any]) -> None:
    """``save(tmp)`` (a writer that takes a path: ``model.save``, ``fig.savefig``), then the
    rename to ``path``."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        save(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_study(
    out: Path, name: str, rows: list[dict[str, Any]], meta: dict[str, Any], fig: Any
) -> None:
    """A study's outputs in ``out``: ``name.csv`` (one row per dict), ``name.json`` (``meta``
    with the rows) and ``name.png`` (the matplotlib figure ``fig``, drawn before any file is
    written), each whole or not at all."""
    import csv
    import json

    out.mkdir(parents=True, exist_ok=True)
    with atomic_open(out / f"{name}.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    atomic_write_text(out / f"{name}.json", json.dumps({**meta, "rows": rows}, indent=2) + "\n")
    atomic_save(out / f"{name}.png", lambda tmp: fig.savefig(tmp))


def machine() -> str:
    """The machine a result ran on: architecture, cores, Python."""
    return f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def result_stem(env_id: str, env_kwargs: dict[str, Any]) -> str:
    """The file stem of one env id and config's results (``evaluate``, ``sweep``)."""
    stem = env_id.split("/")[-1].lower() + "".join(
        f"_{k}-{str(v).replace(', ', '-')}" for k, v in sorted(env_kwargs.items())
    )
    return "".join(c if c.isalnum() or c in "-_." else "" for c in stem)


def results_meta(
    env_id: str, env_kwargs: dict[str, Any], policies: Any, episodes: int, seed: int,
    vectorized: bool, elapsed: float, **extra: Any,
) -> dict[str, Any]:  # fmt: skip
    """The record of one env id and config's results beside its table (``evaluate``,
    ``sweep``): what ran, on which seeds, on which machine, by which command and version."""
    from vision_guidance_env import __version__

    return {
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "policies": list(policies),
        "episodes": episodes,
        "seeds": [seed, seed + episodes - 1],
        "vectorized": vectorized,
        **extra,
        "machine": machine(),
        "wall_time_s": elapsed,
        "command": " ".join(sys.argv),
        "version": __version__,
    }


LOCK_NAME = ".lock"
"""The file ``output_lock`` holds in an output folder while a command writes it."""
_BREAK_NAME = ".lock.break"
_BREAK_STALE_S = 30.0  # a breaker older than this was left by a process that died mid-break


class OutputLocked(RuntimeError):
    """An output folder is being written by another live process (the message names it)."""


def _process_start(pid: int) -> str | None:
    """The start time of process ``pid`` in clock ticks since boot (``/proc/PID/stat`` field
    22; it tells a pid reused by a later process apart), or ``None`` where unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rpartition(")")[2].split()[19]  # fields after the command name: 3, 4, ...


def _alive(holder: dict[str, Any]) -> bool:
    """Whether the lock's holder still runs: its pid exists (``kill(pid, 0)``) and, where the
    start time is known, it is the same process (not a later one with the reused pid). A lock
    of another host counts as alive (its processes cannot be seen from here)."""
    if holder.get("host") != platform.node():
        return True
    pid = holder.get("pid")
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by another user
        pass
    started = holder.get("process_start")
    now = _process_start(pid)
    return started is None or now is None or started == now


def _read_holder(path: Path) -> dict[str, Any] | None:
    """The lock file's holder record, ``None`` if the file is gone; a record that does not
    parse is returned as ``{}`` (not a live holder)."""
    import json

    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    try:
        holder = json.loads(text)
    except ValueError:
        return {}
    return holder if isinstance(holder, dict) else {}


def _create_exclusive(path: Path, text: str) -> bool:
    """Create ``path`` holding ``text`` if it does not exist, atomically: the text is
    written to a file of a unique name (``O_CREAT | O_EXCL``) and hard-linked to ``path``
    (``link`` fails if ``path`` exists), so nobody reads a half-written lock. ``False`` if
    ``path`` exists."""
    tmp = path.with_name(f"{path.name}.new-{os.getpid()}-{os.urandom(4).hex()}")
    fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        try:
            os.link(tmp, path)
        except FileExistsError:
            return False
        return True
    finally:
        tmp.unlink(missing_ok=True)


def _break_stale(lock: Path, stale: dict[str, Any]) -> None:
    """Remove the lock file ``lock`` if it still holds the dead holder ``stale``. Only the
    process that creates the breaker file (``O_EXCL``) may remove a lock, and it checks the
    record again under it: two processes finding the same stale lock cannot both take it,
    and a live lock written meanwhile is never removed."""
    breaker = lock.with_name(_BREAK_NAME)
    try:
        fd = os.open(breaker, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        try:
            if time.time() - breaker.stat().st_mtime > _BREAK_STALE_S:
                breaker.unlink(missing_ok=True)
        except FileNotFoundError:
            pass
        time.sleep(0.01)
        return
    os.close(fd)
    try:
        if _read_holder(lock) == stale:
            lock.unlink(missing_ok=True)
    finally:
        breaker.unlink(missing_ok=True)


@contextmanager
def output_lock(folder: str | Path, command: str | None = None) -> Iterator[Path]:
    """Hold ``folder/.lock`` for the ``with`` block: the command writing the folder.

    The lock records the holder (pid, its start time, host, command line, start date). A
    second ``output_lock`` on the folder while the holder runs raises ``OutputLocked``
    naming the holder's pid and command line; the lock of a process that no longer runs
    (killed, crashed) is taken over. The folder is created if missing; the lock file goes
    when the block ends (also on an exception), and the folder too if this call made it and
    it is empty. Yields the lock file's path.

    Raises:
        OutputLocked: another live process holds the folder.
    """
    import json

    folder = Path(folder)
    made = not folder.is_dir()
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / LOCK_NAME
    pid = os.getpid()
    record = {
        "pid": pid,
        "process_start": _process_start(pid),
        "host": platform.node(),
        "command": command if command is not None else " ".join(sys.argv),
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
        "token": os.urandom(8).hex(),
    }
    text = json.dumps(record)
    while not _create_exclusive(lock, text):
        holder = _read_holder(lock)
        if holder is None:  # released meanwhile: try again
            continue
        if holder and _alive(holder):
            where = "" if holder.get("host") == platform.node() else f" on {holder.get('host')}"
            raise OutputLocked(
                f"{folder} is in use by pid {holder.get('pid')}{where} "
                f"({holder.get('command')!r}, since {holder.get('started')}); wait for it to "
                "end or choose another output folder"
            )
        _break_stale(lock, holder)
    try:
        yield lock
    finally:
        if _read_holder(lock) == record:  # ours still (never another's)
            lock.unlink(missing_ok=True)
        if made:  # a folder made for the lock and left empty goes with it
            try:
                folder.rmdir()
            except OSError:
                pass
