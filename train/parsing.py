"""Command-line parsing helpers shared by the CLI and the training configuration."""

from __future__ import annotations

import ast
from collections.abc import Sequence
from pathlib import Path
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


def run_folder(out_dir: str | Path, env_id: str, agent: str, seed: int) -> Path:
    """The folder of one training run: ``OUT/<Env>/ppo-<agent>_seed<S>`` (``train.ppo.train``
    writes it; the report, the learning curves and the ablation read it back)."""
    return Path(out_dir) / env_id.split("/")[-1] / f"ppo-{agent}_seed{seed}"


def run_folder_parts(name: str) -> tuple[str, str]:
    """(agent, seed) of a run folder's name ``ppo-<agent>_seed<S>``; the seed is "" for a
    folder named otherwise."""
    agent, sep, seed = name.partition("_seed")
    return agent.removeprefix("ppo-"), seed if sep else ""
