"""Packaging facts that must agree across files."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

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


def torch_pin() -> str:
    """The torch version pyproject.toml's train extra pins (``torch==X``: its only torch
    requirement)."""
    pins = re.findall(r'^\s*"(torch[^"]*)",', (ROOT / "pyproject.toml").read_text(), re.M)
    assert len(pins) == 1 and pins[0].startswith("torch=="), pins
    return pins[0].removeprefix("torch==")


def test_torch_is_pinned_the_same_in_pyproject_and_every_lock() -> None:
    """Every lock that installs torch pins pyproject's version, as the CPU build; no lock
    holds a CUDA package; tools/lock.sh resolves the locks with pyproject's pin."""
    pin = torch_pin()
    assert re.fullmatch(r"\d+\.\d+\.\d+", pin), pin  # an exact release, not a range
    for name in LOCKS:
        assert _lock(name)["torch"] == f"{pin}+cpu", name  # the CPU build
    for path in (ROOT / "requirements").glob("*.txt"):  # no CUDA package in any lock
        assert not [p for p in _lock(path.stem) if p.startswith("nvidia")], path.name
    lock_script = (ROOT / "tools" / "lock.sh").read_text()
    assert re.findall(r'^torch="([^"]*)"', lock_script, re.M) == [f"torch=={pin}"]


def test_every_stated_torch_version_is_the_pin() -> None:
    """The Makefile, the README, the lock script and every install hint the code prints
    (``pip install "torch==X" ...``) name pyproject's torch version, and nothing else."""
    pin = torch_pin()
    sources = [ROOT / "Makefile", ROOT / "README.md", ROOT / "tools" / "lock.sh"]
    for package in ("vision_guidance_env", "policies", "train"):
        sources += sorted((ROOT / package).rglob("*.py"))
    stated: dict[str, set[str]] = {}
    for path in sources:
        for version in re.findall(r"torch(?:==| )(\d+\.\d+\.\d+)", path.read_text()):
            stated.setdefault(version, set()).add(path.name)
    assert set(stated) == {pin}, stated
    assert {"Makefile", "ppo.py", "zoo.py", "trained.py"} <= stated[pin]  # the hints kept


def test_the_installed_torch_is_the_locked_one() -> None:
    """Where torch is installed (the dev, demo and ray environments), it is the version their
    locks pin."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        installed = version("torch")
    except PackageNotFoundError:
        pytest.skip("torch is not installed here (the core environment)")
    assert {_lock(name)["torch"] for name in LOCKS} == {installed}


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
