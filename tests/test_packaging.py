"""Packaging facts that must agree across files."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_torch_is_pinned_the_same_in_pyproject_and_the_makefile() -> None:
    pins = re.findall(r'^\s*"(torch[^"]*)",', (ROOT / "pyproject.toml").read_text(), re.M)
    assert len(pins) == 1, pins
    pin = pins[0]
    make = re.search(r"^TORCH := (\S+)$", (ROOT / "Makefile").read_text(), re.M)
    assert make is not None
    assert pin == make.group(1) == "torch==2.13.0"


def test_readme_config_table_states_every_key_and_its_valid_range() -> None:
    """One row per configuration key of every mission, its valid range as the code has it."""
    import vision_guidance_env as vg

    rows = {}
    for line in (ROOT / "README.md").read_text().splitlines():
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
