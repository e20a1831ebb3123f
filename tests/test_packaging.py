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
