"""Packaging facts that must agree across files."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


LOCKS = ("dev", "demo", "ray")
"""The lock files of the environments that install torch (requirements/)."""


def _lock(name: str) -> dict[str, str]:
    """``{package (lower case): version}`` of ``requirements/<name>.txt``."""
    pins = {}
    for line in (ROOT / "requirements" / f"{name}.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            package, _, version = line.partition("==")
            assert version, f"{name}.txt: {line!r} is not pinned with =="
            pins[package.lower().replace("_", "-")] = version
    return pins


def test_torch_is_pinned_the_same_in_pyproject_and_every_lock() -> None:
    pins = re.findall(r'^\s*"(torch[^"]*)",', (ROOT / "pyproject.toml").read_text(), re.M)
    assert pins == ["torch==2.13.0"]
    for name in LOCKS:
        assert _lock(name)["torch"] == "2.13.0+cpu", name  # the CPU build
    for path in (ROOT / "requirements").glob("*.txt"):  # no CUDA package in any lock
        assert not [p for p in _lock(path.stem) if p.startswith("nvidia")], path.name
    lock_script = (ROOT / "tools" / "lock.sh").read_text()
    assert 'torch="torch==2.13.0"' in lock_script


def test_every_makefile_install_comes_from_a_lock() -> None:
    """Each ``pip install`` of the Makefile and the matrix script names a lock (or the
    package itself without its dependencies), and each lock pins every line with ==."""
    scripts = (ROOT / "Makefile").read_text() + (ROOT / "tools" / "test_pythons.sh").read_text()
    installs = re.findall(r"pip install (.*)", scripts)
    assert installs
    for args in installs:
        assert "requirements/" in args or "$(NO_DEPS)" in args or "--no-deps" in args, args
    assert "NO_DEPS := --no-deps --no-build-isolation -e ." in scripts
    for path in (ROOT / "requirements").glob("*.txt"):
        _lock(path.stem)
    assert (ROOT / "requirements" / "pip.txt").read_text().startswith("pip==")
    dev, demo = _lock("dev"), _lock("demo")
    assert {p: v for p, v in dev.items() if p in demo} == demo  # the demo's are dev's


def test_readme_config_table_states_every_key_and_its_valid_range() -> None:
    """One row per configuration key of every mission in the docs' usage page, its valid range
    as the code has it."""
    import vision_guidance_env as vg

    rows = {}
    for line in (ROOT / "docs" / "usage.md").read_text().splitlines():
        m = re.match(r"^\| `(\w+)` \| [^|]* \| ([^|]*) \|", line)
        if m:
            rows[m.group(1)] = m.group(2)
    for mission in (vg.Rendezvous, vg.ObstacleAvoidance, vg.MovingTarget):
        for key in mission.default_config():
            assert key in rows, key
        for key, valid in mission.config_ranges().items():
            stated = rows[key].removeprefix("3 numbers in ")
            assert stated.startswith(str(valid)), (key, rows[key])


def test_the_python_classifiers_are_the_versions_the_matrix_tests() -> None:
    """pyproject's Python version classifiers = the versions tools/test_pythons.sh runs the
    core suite on by default, and requires-python admits the lowest."""
    root = Path(__file__).resolve().parents[1]
    text = (root / "pyproject.toml").read_text()
    classified = set(re.findall(r'"Programming Language :: Python :: (3\.\d+)"', text))
    script = (root / "tools" / "test_pythons.sh").read_text()
    default = re.search(r'PYTHON_VERSIONS:-"([^"]+)"', script)
    assert default is not None
    matrix = set(default.group(1).split())
    assert classified == matrix == {"3.10", "3.11", "3.12", "3.13"}
    assert 'requires-python = ">=3.10"' in text
    assert "test-pythons" in (root / ".ci" / "run").read_text()
