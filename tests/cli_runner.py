"""Run the ``vision-guidance`` command line as a user would: its ``main`` on the argument list,
in this process with the working directory, stdout and stderr of a subprocess (``run_cli``;
a new interpreter costs about 3 s of imports per call), or as a real subprocess
(``run_cli_process``, for what only a process shows: the entry point, a kill)."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import subprocess
import sys
import traceback
from pathlib import Path


def run_cli(*args: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python -m train ARGS`` in ``cwd``, run in this process: ``train.cli.main`` with
    stdout and stderr captured; the exit code is ``main``'s return value or its
    ``SystemExit`` code, and 1 with the traceback on stderr for an uncaught exception (as the
    interpreter does). ``timeout`` is the subprocess form's and is not enforced here."""
    from train.cli import main

    entry = importlib.util.find_spec("train.__main__")  # its path is sys.argv[0]; not run
    assert entry is not None and entry.origin is not None

    out, err = io.StringIO(), io.StringIO()
    here, argv = os.getcwd(), sys.argv
    code: int
    os.chdir(cwd)
    sys.argv = [entry.origin, *args]  # as ``python -m train`` sets it
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(args))
            except SystemExit as exc:
                if exc.code is None:
                    code = 0
                elif isinstance(exc.code, int):
                    code = exc.code
                else:  # SystemExit("message"): printed to stderr, exit 1
                    print(exc.code, file=sys.stderr)
                    code = 1
            except Exception:  # noqa: BLE001 - the interpreter's report of an uncaught error
                traceback.print_exc(file=sys.stderr)
                code = 1
    finally:
        os.chdir(here)
        sys.argv = argv
    return subprocess.CompletedProcess(
        [sys.executable, "-m", "train", *args], code, out.getvalue(), err.getvalue()
    )


def run_cli_process(*args: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    """``python -m train ARGS`` in ``cwd`` as a subprocess; the finished process (output
    captured)."""
    return subprocess.run(
        [sys.executable, "-m", "train", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
