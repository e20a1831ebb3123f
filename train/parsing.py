"""Command-line parsing helpers shared by the CLI and the training configuration."""

from __future__ import annotations

import ast
from collections.abc import Sequence
from typing import Any


def parse_assignments(pairs: Sequence[str], what: str) -> dict[str, Any]:
    """``key=value`` strings to a dict; values are Python literals parsed with
    ``ast.literal_eval`` (never eval), else kept as plain strings.

    Raises:
        ValueError: an entry is not ``key=value`` (``what`` names the option in the message).
    """
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep or not key:
            raise ValueError(f"{what} {pair!r} is not key=value")
        try:
            out[key] = ast.literal_eval(raw)
        except (ValueError, SyntaxError):
            out[key] = raw
    return out
